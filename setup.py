from glob import glob

from setuptools import find_packages, setup

package_name = "mc_ros"

setup(
    name=package_name,
    version="0.3.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
    ],
    # Python packages imported by mc_ros at run time, unpinned (exact pins: requirements.txt).
    # Never rclpy or ROS message packages: those come from ROS (package.xml) or the ros-jazzy-*
    # wheels. llvmlite comes with numba; bokeh (mc_sweep's Dask dashboard) is optional for
    # distributed and pinned in requirements.txt; rosbags, pytest, ... are test tools
    # (requirements-dev.txt).
    install_requires=[
        "setuptools",
        "numpy",
        "scipy",
        "numba",
        "mcap",
        "mcap-ros2-support",
        "lz4",
        "zstandard",
        "PyYAML",
        "matplotlib",
        # mc_sweep (mc_ros.offline.sweep)
        "dask",
        "distributed",
        "xarray",
        "zarr",
        # sim_node / mc_replay --foxglove (mc_ros.bag.foxglove)
        "foxglove-sdk",
    ],
    python_requires=">=3.11",
    zip_safe=True,
    maintainer="mc_ros maintainers",
    maintainer_email="mc_ros@example.com",
    description="Monte Carlo simulation and stability analysis with a thin ROS 2 node.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "sim_node = mc_ros.ros.node:main",
            "mc_stability = mc_ros.offline.mc_stability:main",
            "mc_phase_diagram = mc_ros.offline.mc_phase_diagram:main",
            "mc_simulate = mc_ros.offline.mc_simulate:main",
            "mc_analyze = mc_ros.offline.mc_analyze:main",
            "mc_replay = mc_ros.ros.replay.mc_replay:main",
            "mc_sweep = mc_ros.offline.sweep.mc_sweep:main",
            "mc_repair = mc_ros.offline.mc_repair:main",
        ]
    },
)
