# Case 1 of Nguyen & Hong 2019, section 4: gamma_2 = 0.1 at 14 s, nominal inertia.
# Hover at 1 m, track the eq. 34 filtered roll profile; pitch and yaw references are 0.
name: case1
description: 'gamma_2 = 0.1 at 14 s, nominal inertia'
duration_s: 30.0
inertia_scale: 1.0          # plant Ix, Iy, Iz multiplied by this
reference:
  kind: roll_profile
  position_m: [0.0, 0.0, 1.0]  # altitude held; x and y are not regulated
  roll_steps_deg:              # [t_s, phi_r in degrees], each held until the next
    - [0.0, 0.0]
    - [5.0, 5.0]
    - [10.0, 0.0]
    - [15.0, -5.0]
    - [20.0, 0.0]
initial_state:
  position_m: [0.0, 0.0, 1.0]  # hovering at the reference altitude, at rest
faults:
  - {rotor: 2, loss: 0.1, onset_s: 14.0}
