# MASMC with bounded adaptation (docs/model.md §15, R1-R5): the paper's
# eq. 24-28 with a dead zone, sigma-modification and projection on Gamma_hat and the RBF
# weights. The paper's gains as config/masmc.yaml; the added terms chosen in px4_sitl
# (docs/results.md, "Robust laws"). Use: ros2 run quad_ftc attitude_controller --ros-args
# --params-file config/masmc_robust.yaml, or quad-ftc sim --controller masmc_robust.
/**:
  ros__parameters:
    controller: masmc_robust
    surface_slope_c: [5.0, 5.0, 5.0]                # c_i [1/s], roll pitch yaw
    reaching_gain_beta: [50.0, 50.0, 50.0]          # beta_i [1/s]
    switching_adaptation_alpha2: [150.0, 150.0, 150.0]   # alpha_i2
    switching_gain_initial: [0.0, 0.0, 0.0]         # Gamma_hat_i(0)
    network_adaptation_alpha1: [50.0, 50.0, 50.0]   # alpha_i1
    rbf_centres: [-1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5]
    rbf_widths: [2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0]
    # Bounded adaptation (docs/model.md §15, R1-R5), roll pitch yaw; values measured in
    # px4_sitl (docs/results.md, "Robust laws"):
    # R1 dead zone delta [rad/s] (Peterson & Narendra 1982): 40 % of the hover's mean |s|.
    adaptation_dead_zone_rad_s: [0.01, 0.01, 0.01]
    # R2 sigma-modification sigma [s] (Ioannou & Kokotovic 1983): plateau (|s| - delta) / sigma.
    switching_leakage_sigma: [0.004, 0.004, 0.004]
    # R3 projection Gamma_max [rad/s^2] (Ioannou & Sun 1996 §4.4): the network's integral
    # action holds a limit cycle at a fixed Gamma_hat of 30 in px4_sitl; half of that.
    switching_gain_max: [15.0, 15.0, 15.0]
    # Boundary layer phi [rad/s] of sat(s / phi) (Slotine 1984): the paper's 1.
    boundary_layer_rad_s: [1.0, 1.0, 1.0]
    # R4 sigma-modification of the weights sigma_W [s]: 20 s leakage (1 / (alpha1 sigma_W)).
    network_leakage_sigma: [0.001, 0.001, 0.001]
    # R5 projection of each weight, |W_ik| <= W_max [rad/s^2] (Lavretsky & Wise 2013 §11.4):
    # twice the about 10 a weight case 2 needs.
    network_weight_max: [20.0, 20.0, 20.0]
