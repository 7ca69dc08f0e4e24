# Beyond the paper: the complete loss of a rotor in hover (issue "Survive the complete loss
# of a rotor"). Rotor 2 loses all of its thrust at 5 s; NASMC and MASMC tumble, active_ftc
# gives up yaw and spins (reduced attitude) to hold position.
name: case5
description: 'hover at 1 m, total loss of rotor 2 at 5 s'
duration_s: 30.0
inertia_scale: 1.0
# Spinning flight (tens of rad/s of yaw) is outside eq. 1's validity: the rigid body.
plant_model: rigid_body
reference:
  kind: waypoints
  waypoints:                   # [t_s, x_m, y_m, z_m]: hold (0, 0, 1)
    - [0.0, 0.0, 0.0, 1.0]
initial_state:
  position_m: [0.0, 0.0, 1.0]  # hovering at the reference, at rest
faults:
  - {rotor: 2, loss: 1.0, onset_s: 5.0}
