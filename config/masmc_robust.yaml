# MASMC with bounded adaptation (docs/model.md, "Bounded adaptation", R1-R5): the paper's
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
    # Bounded adaptation (docs/model.md R1-R5), roll pitch yaw:
    adaptation_dead_zone_rad_s: [0.01, 0.01, 0.01]  # R1 delta [rad/s]
    switching_leakage_sigma: [0.004, 0.004, 0.004]  # R2 sigma [s]
    switching_gain_max: [15.0, 15.0, 15.0]          # R3 Gamma_max [rad/s^2]
    boundary_layer_rad_s: [1.0, 1.0, 1.0]           # phi: the paper's sat(s)
    network_leakage_sigma: [0.001, 0.001, 0.001]    # R4 sigma_W [s]
    network_weight_max: [20.0, 20.0, 20.0]          # R5 W_max [rad/s^2]
