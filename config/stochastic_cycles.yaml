# Default parameters of sim_node's stochastic model: a regime where the per-molecule traction
# visibly cycles (load and fail, ~0.4 Hz sawtooth between ~0 and ~-50 pN).
# Table 1 of the paper except slow motor kinetics (omega_a = omega_d0 = 5 /s), v_u = 0.5 um/s
# and N_c = 4. SI units. See docs/kernel.md ("Where the stochastic traction cycles") and
# docs/figures/kernel_cycles.png.
/**:
  ros__parameters:
    N_m: 100
    N_c: 4
    v_u: 5.0e-7
    v_b: 2.256e-7
    omega_a: 5.0
    omega_d0: 5.0
    k_on: 1.0
    k_off: 0.1
    f_s: 4.96e-12
    f_d: 2.4e-12
    F_b: 6.25e-12
    kappa_m: 3.0e-4
    kappa_c: 3.144e-5
    Gamma: 3.7879e-6
    kBT: 4.125e-21
    sigma: 5.5e-9
    k_s: 1.0e-3
