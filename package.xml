<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mc_ros</name>
  <version>0.3.0</version>
  <description>Monte Carlo simulation and stability analysis of a stochastic model, with a thin ROS 2 node, MCAP recording and offline analysis tools.</description>
  <maintainer email="mc_ros@example.com">mc_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS: sim_node and mc_replay (mc_ros.ros); ament_index_python finds the presets. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>

  <!-- Python packages with rosdep keys (rosdistro rosdep/python.yaml). -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>  <!-- pip; brings mcap, lz4, zstandard -->
  <exec_depend>python3-bokeh-pip</exec_depend>  <!-- mc_sweep's Dask dashboard -->
  <!-- No rosdep key: llvmlite (comes with numba), mcap, lz4, zstandard; dask, distributed,
       xarray, zarr (mc_sweep); foxglove-sdk (sim_node / mc_replay with Foxglove). These, and
       the exact versions of everything above, come from requirements.txt (pip). -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-rosbags-pip</test_depend>
  <!-- No rosdep key: colcon-common-extensions, ruff, mypy (requirements-dev.txt). -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
