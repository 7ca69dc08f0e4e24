# MASMC, the paper's proposed attitude law (eq. 24-28): NASMC plus an RBF network.
# Use: ros2 run quad_ftc attitude_controller --ros-args --params-file config/masmc.yaml
/**:
  ros__parameters:
    controller: masmc
    surface_slope_c: [5.0, 5.0, 5.0]                # c_i [1/s], roll pitch yaw
    reaching_gain_beta: [50.0, 50.0, 50.0]          # beta_i [1/s]
    switching_adaptation_alpha2: [150.0, 150.0, 150.0]   # alpha_i2
    switching_gain_initial: [0.0, 0.0, 0.0]         # Gamma_hat_i(0)
    network_adaptation_alpha1: [50.0, 50.0, 50.0]   # alpha_i1
    # Not in the paper: 7 Gaussian centres on both inputs (e, e_dot) and their widths b_k.
    # Width 2 (the literature uses 1-2): config/campaigns/rbf.yaml found it 32-35 % better
    # than 1 in post-fault roll RMSE on cases 1-2 (README, "The RBF width").
    rbf_centres: [-1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5]
    rbf_widths: [2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0]
