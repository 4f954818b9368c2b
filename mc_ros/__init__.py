"""mc_ros: Monte Carlo simulation and stability analysis, with a thin ROS 2 node.

Layering (see docs/architecture.md): params/model (numpy/scipy) -> stochastic
kernel (numba) -> recorder/reader (mcap) -> node (rclpy glue). Nothing but the
console entry point imports the node.
"""

__version__ = '0.1.0'
