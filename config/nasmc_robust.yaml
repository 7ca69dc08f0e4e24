# NASMC with bounded adaptation (docs/model.md §15, R1-R3): the paper's
# eq. 12-17, 23 with a dead zone, sigma-modification and projection on Gamma_hat. The
# paper's gains as config/nasmc.yaml; the added terms chosen in px4_sitl (docs/results.md,
# "Robust laws"). Use: ros2 run quad_ftc attitude_controller --ros-args --params-file
# config/nasmc_robust.yaml, or quad-ftc sim --controller nasmc_robust.
/**:
  ros__parameters:
    controller: nasmc_robust
    surface_slope_c: [5.0, 5.0, 5.0]                # c_i [1/s], roll pitch yaw
    reaching_gain_beta: [50.0, 50.0, 50.0]          # beta_i [1/s]
    switching_adaptation_alpha2: [150.0, 150.0, 150.0]   # alpha_i2
    switching_gain_initial: [0.0, 0.0, 0.0]         # Gamma_hat_i(0)
    # Bounded adaptation (docs/model.md §15, R1-R3), roll pitch yaw; values measured in
    # px4_sitl (docs/results.md, "Robust laws"):
    # R1 dead zone delta [rad/s] (Peterson & Narendra 1982): 40 % of the hover's mean |s|.
    adaptation_dead_zone_rad_s: [0.01, 0.01, 0.01]
    # R2 sigma-modification sigma [s] (Ioannou & Kokotovic 1983): plateau (|s| - delta) / sigma.
    switching_leakage_sigma: [0.002, 0.002, 0.002]
    # R3 projection Gamma_max [rad/s^2] (Ioannou & Sun 1996 §4.4): a fixed Gamma_hat of 90
    # crashes the px4_sitl hover, 80 holds: beta + 30 is a gain margin of 1.7.
    switching_gain_max: [30.0, 30.0, 30.0]
    # Boundary layer phi [rad/s] of sat(s / phi) (Slotine 1984): the paper's 1.
    boundary_layer_rad_s: [1.0, 1.0, 1.0]
