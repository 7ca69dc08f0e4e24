"""The vehicle and the world it flies in.

Parameters, the paper's plant (eq. 1), the rigid body, the mixer, actuator faults (eq. 5)
and the Odometry frames.

Imports only quad_ftc.core.config below it.
"""
