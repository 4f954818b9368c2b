# Fig. 8 (stochastic vs ODE with clutch turnover): omega~ = 1, f_s~ = 6.58815, N_m = 100,
# kappa_m~ = 2.191, kappa_c~ = 0.2296 from the caption, same INFERRED scales as fig7_koff0.yaml.
# The caption gives no N_c, v_u, f_d, k_on, k_off: Table 1's f_d, k_on, k_off and a CHOSEN N_c = 10,
# v_u = 1 um/s are used.
/**:
  ros__parameters:
    N_m: 100
    N_c: 10  # chosen
    v_u: 1.000000e-06  # chosen
    v_b: 2.256000e-07
    omega_a: 5.000000e+00  # omega~ = 1
    omega_d0: 5.000000e+00  # INFERRED: v0 = sigma omega_d0 so that v_u~ = 100 is 2.75 um/s (caption range)
    k_on: 1.000000e+00
    k_off: 1.000000e-01
    f_s: 4.960000e-12
    f_d: 2.400000e-12
    F_b: 6.250000e-12
    kappa_m: 3.000000e-04
    kappa_c: 3.144000e-05
    Gamma: 2.737698e-05  # INFERRED: l0 = sigma, i.e. Gamma = kBT/(omega_d0 sigma^2)
    kBT: 4.140768e-21  # INFERRED: f = kBT/sigma with f_s~ = 6.58815
    sigma: 5.500000e-09
    k_s: 1.000000e-03
