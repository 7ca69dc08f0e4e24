# A hard day: twice the noise, slow rotors, a long delay, PX4's windy world and strong gusts.
# Every value is stated here (no inheritance from px4_sitl.yaml), each with its source.
name: harsh
description: 'twice the noise, 50 ms rotors, 20 ms delay, 4 m/s wind with 2 m/s Dryden gusts'
noise_scale: 2.0                  # "twice the noise" (issue 22) on every density below
rotors:
  dynamics: first_order_speed
  time_constant_up_s: 0.05        # PX4 SIH SIH_T_TAU default (sih_params.yaml); Flightmare quadrotor_dynamics.cpp:15
  time_constant_down_s: 0.05      # the same: both simulators have one time constant
imu:                              # the px4_sitl set (iris until 2025-03), scaled by noise_scale
  gyro_noise_density_rad_s_rthz: 1.8665e-4
  gyro_random_walk_rad_s2_rthz: 3.8785e-5
  gyro_bias_correlation_time_s: 1000.0
  gyro_turn_on_bias_sigma_rad_s: 0.0087
  accel_noise_density_m_s2_rthz: 1.86e-3
  accel_random_walk_m_s3_rthz: 6.0e-3
  accel_bias_correlation_time_s: 300.0
  accel_turn_on_bias_sigma_m_s2: 0.196
odometry:                         # RotorPy motion capture at 100 Hz (as px4_sitl), scaled by noise_scale
  pose_rate_hz: 100.0
  position_noise_density_m_rthz: 5.0e-4
  velocity_noise_density_m_s_rthz: 1.0e-3
  attitude_noise_density_rad_rthz: 5.0e-4
  body_rates: gyro
  delay_s: 0.02                   # the top of the issue's 5-20 ms (agilib's claimed 20 ms, unverified)
command_delay_ticks: 1            # project choice: one tick (2 ms) of transport to the motors
wind:
  steady_m_s: [0.0, 4.0, 0.0]     # PX4 worlds/windy.world:15-31: 4 m/s mean along ENU +y, no gust
  dryden_sigma_m_s: [2.0, 2.0, 2.0]  # issue 22: Dryden sigma 2 m/s (true rms)
  dryden_altitude_m: 2.0          # as px4_sitl (RotorPy's default altitude)
  dryden_airspeed_m_s: 4.0        # project choice: the frozen turbulence is carried past by the 4 m/s mean wind
