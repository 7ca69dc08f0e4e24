# NASMC, the paper's baseline attitude law (eq. 12-17, 23), with the paper's gains.
# Use: ros2 run quad_ftc attitude_controller --ros-args --params-file config/nasmc.yaml
/**:
  ros__parameters:
    controller: nasmc
    surface_slope_c: [5.0, 5.0, 5.0]                # c_i [1/s], roll pitch yaw
    reaching_gain_beta: [50.0, 50.0, 50.0]          # beta_i [1/s]
    switching_adaptation_alpha2: [150.0, 150.0, 150.0]   # alpha_i2
    switching_gain_initial: [0.0, 0.0, 0.0]         # Gamma_hat_i(0)
