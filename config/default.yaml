# mc_ros built-in defaults (SI units): Table 1 of Ghosh, Ghosh & Chaudhuri (arXiv:2011.13767)
# with Gamma and kBT implied by the printed scales of Appendix A (l0 = 1.76392 nm, f = 2.33854 pN),
# N_c = 4 and v_u = 2 v0 (the Fig. 3a inset point, a 7 Hz mean-field limit cycle).
# k_s = 1 pN/nm is an assumption (the paper gives none). See docs/paper_deviations.md.
/**:
  ros__parameters:
    N_m: 100
    N_c: 4
    v_u: 1.234750e-06
    v_b: 2.256000e-07
    omega_a: 4.000000e+01
    omega_d0: 3.500000e+02
    k_on: 1.000000e+00
    k_off: 1.000000e-01
    f_s: 4.960000e-12
    f_d: 2.400000e-12
    F_b: 6.250000e-12
    kappa_m: 3.000000e-04
    kappa_c: 3.144000e-05
    Gamma: 3.787900e-06  # implied by the printed l0 (Table 1 literal: 3.683625e-06)
    kBT: 4.125000e-21  # implied by the printed f
    sigma: 5.500000e-09
    k_s: 1.000000e-03  # assumption
