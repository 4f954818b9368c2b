# The paper's 7 Hz limit cycle (Fig. 3a inset, Appendix A scales): the mean-field model at
# N_c = 4 clutches and v_u = 2 v0 = 1.23475e-6 m/s, every other parameter at Table 1 (the
# Params() defaults). ROS 2 parameter file:
#   ros2 run mc_ros sim_node --ros-args --params-file config/meanfield_limit_cycle.yaml
# Integers (N_c) without a decimal point, doubles with one (rcl types them by their text).
/**:
  ros__parameters:
    model: meanfield
    N_c: 4
    v_u: 1.23475e-6
