# Vehicle parameters (docs/model.md §9). The paper takes its vehicle from Nadda & Swarup
# (J. Vib. Control 2018), which prints no table; these are the OS4 quadrotor's
# (Bouabdallah), the set most of this literature uses. ASSUMED, not the paper's own.
mass_kg: 0.65
gravity_m_s2: 9.81
arm_length_m: 0.23
inertia_kg_m2: [7.5e-3, 7.5e-3, 1.3e-2]      # Ix, Iy, Iz
rotor_inertia_kg_m2: 6.0e-5                 # Jr
thrust_coefficient_n_s2: 3.13e-5            # b: F_i = b * Omega_i^2
drag_torque_coefficient_n_m_s2: 7.5e-7      # d: tau_i = d * Omega_i^2
translational_drag_n_s_m: [5.567e-4, 5.567e-4, 6.354e-4]    # Kx, Ky, Kz
rotational_drag_n_m_s: [5.567e-4, 5.567e-4, 6.354e-4]       # K_phi, K_theta, K_psi
# Not in the paper (it models no motor limits). Each rotor's thrust is clamped to
# [0, max]; 6 N is 3.8x the hover thrust per rotor, so none of the four cases reaches it
# (case 3 after 70 s needs mg/2 = 3.19 N on rotors 2 and 3).
rotor_thrust_max_n: 6.0
