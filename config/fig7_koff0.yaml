# Fig. 7 (k_off = 0, permanently bound clutches), inset point v_u~ = 100, f_d~ = 3, with omega~ = 5,
# f_s~ = 6.58815, N_m = 100, N_c = 10, kappa_m~ = 2.191, kappa_c~ = 0.2296 from the caption.
# These dimensionless values use l0 = sigma and f = kBT/sigma, not Appendix A's scales; the SI values
# below are INFERRED to reproduce them (see docs/paper_deviations.md). The plane is v_u in [0, 2.75 um/s],
# f_d in [0, 3.75 pN].
/**:
  ros__parameters:
    N_m: 100
    N_c: 10
    v_u: 2.750000e-06  # v_u~ = 100
    v_b: 2.256000e-07
    omega_a: 2.500000e+01  # omega~ = 5
    omega_d0: 5.000000e+00  # INFERRED: v0 = sigma omega_d0 so that v_u~ = 100 is 2.75 um/s (caption range)
    k_on: 1.000000e+00
    k_off: 0.000000e+00
    f_s: 4.960000e-12
    f_d: 2.258601e-12  # f_d~ = 3
    F_b: 6.250000e-12
    kappa_m: 3.000000e-04
    kappa_c: 3.144000e-05
    Gamma: 2.737698e-05  # INFERRED: l0 = sigma, i.e. Gamma = kBT/(omega_d0 sigma^2)
    kBT: 4.140768e-21  # INFERRED: f = kBT/sigma with f_s~ = 6.58815
    sigma: 5.500000e-09
    k_s: 1.000000e-03
