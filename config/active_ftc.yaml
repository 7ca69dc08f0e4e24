# active_ftc: active fault-tolerant control beside the paper's passive one. MASMC (eq. 24-28,
# the gains of config/masmc.yaml, with masmc_robust's bounded adaptation) flies while the
# fault_detector estimates each rotor's effectiveness from the IMU, the state and the rotor
# commands; once it isolates a rotor at or near total loss, attitude_controller switches for
# good to the reduced-attitude law: it gives up yaw, spins, and points the thrust axis where
# the position loop asks.
# Use: quad-ftc sim --case case5 --controller active_ftc
#      ros2 run quad_ftc attitude_controller --ros-args --params-file config/active_ftc.yaml
#      (and the fault_detector node with the same file)
/**:
  ros__parameters:
    controller: active_ftc
    # MASMC, the nominal law (the paper's gains, as config/masmc.yaml).
    surface_slope_c: [5.0, 5.0, 5.0]                # c_i [1/s], roll pitch yaw
    reaching_gain_beta: [50.0, 50.0, 50.0]          # beta_i [1/s]
    # alpha_i2 = 0: Gamma_hat stays 0 (the switching term off). With masmc_robust's 150 and
    # Gamma_max 15, case 6's waypoint flight in px4_sitl was lost at 27-36 s in 100 of 100
    # seeds (before and after the loss); with 0, 100 of 100 fly (docs/results.md). MASMC's
    # network, bounded (R1, R4, R5 below), carries a partial fault.
    switching_adaptation_alpha2: [0.0, 0.0, 0.0]
    switching_gain_initial: [0.0, 0.0, 0.0]         # Gamma_hat_i(0)
    network_adaptation_alpha1: [50.0, 50.0, 50.0]   # alpha_i1
    rbf_centres: [-1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5]
    rbf_widths: [2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0]
    # Its bounded adaptation: masmc_robust's (config/masmc_robust.yaml has each value's
    # source; docs/model.md §15). The paper's MASMC loses a healthy px4_sitl hover at 30-43 s.
    adaptation_dead_zone_rad_s: [0.01, 0.01, 0.01]   # R1 delta [rad/s]
    switching_leakage_sigma: [0.004, 0.004, 0.004]   # R2 sigma [s]
    switching_gain_max: [15.0, 15.0, 15.0]           # R3 Gamma_max [rad/s^2]
    boundary_layer_rad_s: [1.0, 1.0, 1.0]            # phi [rad/s], the paper's
    network_leakage_sigma: [0.001, 0.001, 0.001]     # R4 sigma_W [s]
    network_weight_max: [20.0, 20.0, 20.0]           # R5 W_max [rad/s^2]
    # Fault detection and isolation (quad_ftc/core/control/detection.py): the IMU's gyro and
    # accelerometer against the commands through the world's rotor lag and delays.
    detector_time_constant_s: 0.01       # memory tau_e of the least-squares effectiveness fit
                                         # [s]: with the filter, a total loss is isolated
                                         # in about 30 ms (px4_sitl)
    detector_filter_cutoff_hz: 25.0      # second-order Butterworth on the measured and
                                         # modelled rotor thrusts [Hz]: the gyro's
                                         # differentiated noise grows with frequency; 25 Hz
                                         # is above the rotors' lag (1/(2 pi 12.5 ms) = 13 Hz)
    detector_threshold_sigmas: 8.0       # the alarm threshold is at least 8 sigma of the
                                         # IMU noise's effect on the estimate (per rotor,
                                         # scaled by hover / its rms command): 0.07 in px4_sitl
    detector_alarm_loss: 0.05            # the threshold's floor (the ideal world's)
    detector_total_loss_effectiveness: 0.35   # effectiveness below this (held): near total
                                              # loss, the switch (MASMC cannot balance yaw
                                              # below 0.27 with 6 N rotors)
    detector_persistence_s: 0.01         # how long a condition must hold [s]
    detector_accel_bias_time_constant_s: 1.0   # memory of the accelerometer's thrust-bias
                                               # estimate [s] (turn-on bias: 0.196 m/s^2
                                               # sigma, 0.13 N), frozen while in alarm
    # The reduced-attitude law (quad_ftc/core/control/reduced_attitude.py).
    reduced_spin_rate_rad_s: 25.0        # yaw rate of the relaxed hover the axis is designed
                                         # for (tilts the primary axis 12 deg on this vehicle)
    reduced_natural_frequency_rad_s: 12.0   # of the axis error y'' = -k_p y - k_d y'
    reduced_damping: 0.9
    reduced_min_axis_cos: 0.5            # thrust / cos(tilt) is capped at 2x
    reduced_demand_time_constant_s: 0.05   # low-pass of the position loop's direction [s]
    reduced_max_tilt_rad: 0.25           # the demanded direction stays within 14 deg of up:
                                         # 0.35 (20 deg) dropped 0.43-0.63 m after case 6's
                                         # loss in px4_sitl (lag and delay), 0.25 0.17-0.29 m
    reduced_max_tilt_rate_rad_s: 3.0     # and turns at most this fast
    reduced_spin_up_share: 0.2           # below 0.2 x the spin rate: the two rotors beside
                                         # the lost one only (no tilting torque), spinning up
    reduced_tilt_full_share: 0.5         # the primary axis reaches its design tilt at 0.5 x
