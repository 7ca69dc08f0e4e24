# What a lab starts from: PX4's Gazebo SITL (iris) and its peers. Sources beside each value
# (snapshots read: PX4/PX4-SITL_gazebo-classic 807b67bb, its iris model at 75781141;
# spencerfolk/rotorpy 9b760b89). docs/design/realistic_world.md has the research.
name: px4_sitl
description: 'PX4 Gazebo SITL iris rotors and IMU, RotorPy motion capture and Dryden wind, 10 ms delay'
noise_scale: 1.0                  # multiplies every noise density, random walk and turn-on sigma
rotors:
  dynamics: first_order_speed     # Gazebo motor model: first order on rotor speed (common.h:121-160)
  time_constant_up_s: 0.0125      # iris.sdf.jinja:358 timeConstantUp
  time_constant_down_s: 0.025     # iris.sdf.jinja:359 timeConstantDown
imu:
  # Sampled every attitude tick (500 Hz; PX4 SITL runs it at 250 Hz, empty.world:33).
  # The iris model's set until 2025-03 (iris.sdf.jinja@75781141:571-578; removed by PX4 PR
  # #1065): white noise, bias random walk and turn-on bias, the set SITL papers of 2016-2025
  # flew. Today's SITL default is white noise only, gyro 8.7266e-4 rad/s/rtHz and accel
  # 6.37e-3 m/s^2/rtHz (gazebo_imu_plugin.h:39-54): config/worlds/harsh.yaml is closer to it.
  gyro_noise_density_rad_s_rthz: 1.8665e-4   # per-sample sigma N / sqrt(dt) (gazebo_imu_plugin.cpp:198)
  gyro_random_walk_rad_s2_rthz: 3.8785e-5
  gyro_bias_correlation_time_s: 1000.0
  gyro_turn_on_bias_sigma_rad_s: 0.0087
  accel_noise_density_m_s2_rthz: 1.86e-3
  accel_random_walk_m_s3_rthz: 6.0e-3
  accel_bias_correlation_time_s: 300.0
  accel_turn_on_bias_sigma_m_s2: 0.196
odometry:
  # The state the controllers read: RotorPy's motion-capture model (external_mocap.py:44,
  # 87-102) with its Sandbox densities (environments.py:68-71), sampled at 100 Hz as its
  # sim_rate (environments.py:30): sigma = N sqrt(rate / 2) = 3.54 mm, 7.07 mm/s, 3.54 mrad.
  pose_rate_hz: 100.0
  position_noise_density_m_rthz: 5.0e-4
  velocity_noise_density_m_s_rthz: 1.0e-3
  attitude_noise_density_rad_rthz: 5.0e-4
  body_rates: gyro                # the IMU's gyro sample, as a rate loop reads it
  delay_s: 0.01                   # project choice in the 5-20 ms an estimator adds (agilib's 20 ms could not be verified: its source is not public)
command_delay_ticks: 0            # PX4 lockstep: the command of step k acts over step k+1, our zero-order hold already
wind:
  steady_m_s: [0.0, 0.0, 0.0]     # world ENU
  dryden_sigma_m_s: [1.0, 1.0, 1.0]  # RotorPy dryden_winds.py:29 "sig", here the true rms (RotorPy's own filter gives 0.0146 m/s rms: docs/design/realistic_world.md 2.1)
  dryden_altitude_m: 2.0          # dryden_winds.py:30 -> L_w 2.0 m, L_u = L_v 15.41 m (MIL-F-8785C)
  dryden_airspeed_m_s: 1.0        # dryden_utils.py:135-137 (goromal/wind-dynamics fixes V = 1 m/s)
