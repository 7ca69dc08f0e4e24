# Loop rates and position-loop gains shared by every node (ROS 2 parameter file).
# The paper gives no rates, only "attitude faster than position"; these are the project's.
/**:
  ros__parameters:
    physics_rate_hz: 1000.0    # RK4 step of the plant; a whole multiple of the attitude rate
    attitude_rate_hz: 500.0    # NASMC / MASMC; the lockstep period of the node graph
    position_rate_hz: 100.0    # PID position loop (eq. 32-33)
    position_kp: [6.0, 6.0, 6.0]   # 1/s^2, x y z (paper section 4)
    position_kd: [2.0, 2.0, 2.0]   # 1/s
    position_ki: [1.0, 1.0, 1.0]   # 1/s^3
