# Beyond the paper: case 3's waypoint flight with the complete loss of rotor 1 at 30 s
# (issue "Survive the complete loss of a rotor"), after the x and y steps, before the last
# waypoint (0.5, 2, 1) at 60 s.
name: case6
description: "case 3's waypoint flight, total loss of rotor 1 at 30 s"
duration_s: 100.0
inertia_scale: 1.0
# Spinning flight (tens of rad/s of yaw) is outside eq. 1's validity: the rigid body.
plant_model: rigid_body
reference:
  kind: waypoints
  waypoints:                   # [t_s, x_m, y_m, z_m], each held from t_s (as case 3)
    - [0.0, 0.0, 0.0, 1.0]
    - [10.0, 2.0, 0.0, 1.0]
    - [25.0, 2.0, 2.0, 1.0]
    - [60.0, 0.5, 2.0, 1.0]
initial_state:
  position_m: [0.0, 0.0, 0.0]  # at rest at the origin, on the ground
faults:
  - {rotor: 1, loss: 1.0, onset_s: 30.0}
