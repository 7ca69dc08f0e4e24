"""The vehicle and the world it flies in.

Parameters, the paper's plant (eq. 1), the rigid body, the mixer, actuator faults (eq. 5),
the Odometry frames, and the two things the rest share: one rotation module (Euler angles,
quaternions, matrices, the Euler-rate map) and one integrator (RK4).

Imports only quad_ftc.core.config below it.
"""
