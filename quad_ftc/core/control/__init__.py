"""Control laws and what they need.

The PID position loop (eq. 32-33), NASMC and MASMC (eq. 12-28), the fault detector, the
reduced-attitude law and active_ftc.

Imports config and model below it.
"""
