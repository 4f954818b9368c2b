# Fig. 5: turnover slice Omega = omega_a / (omega_a + omega_d0) = 0.2, i.e. omega_a = 87.5 /s.
# The slice is the N_c-v_u plane (v_u in [0, 6 um/s]); N_c and v_u here are the defaults.
/**:
  ros__parameters:
    N_m: 100
    N_c: 4
    v_u: 1.234750e-06
    v_b: 2.256000e-07
    omega_a: 8.750000e+01  # Omega = 0.2
    omega_d0: 3.500000e+02
    k_on: 1.000000e+00
    k_off: 1.000000e-01
    f_s: 4.960000e-12
    f_d: 2.400000e-12
    F_b: 6.250000e-12
    kappa_m: 3.000000e-04
    kappa_c: 3.144000e-05
    Gamma: 3.787900e-06
    kBT: 4.125000e-21
    sigma: 5.500000e-09
    k_s: 1.000000e-03
