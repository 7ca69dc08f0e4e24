# Case 3 of Nguyen & Hong 2019, section 4: gamma_2 = 0.5 at 50 s, then gamma_3 = 0.5 at 70 s.
# 3-D position tracking through the PID loop. The paper gives no trajectory: these
# waypoints (docs/model.md §7) match its figure axes (y = 2 m when the first fault hits,
# x = 0.5 m at the second); each axis goes through the eq. 34 filter.
name: case3
description: 'gamma_2 = 0.5 at 50 s, then gamma_3 = 0.5 at 70 s'
duration_s: 100.0
inertia_scale: 1.0
reference:
  kind: waypoints
  waypoints:                   # [t_s, x_m, y_m, z_m], each held from t_s
    - [0.0, 0.0, 0.0, 1.0]
    - [10.0, 2.0, 0.0, 1.0]
    - [25.0, 2.0, 2.0, 1.0]
    - [60.0, 0.5, 2.0, 1.0]
initial_state:
  position_m: [0.0, 0.0, 0.0]  # at rest at the origin, on the ground
faults:
  - {rotor: 2, loss: 0.5, onset_s: 50.0}
  - {rotor: 3, loss: 0.5, onset_s: 70.0}
