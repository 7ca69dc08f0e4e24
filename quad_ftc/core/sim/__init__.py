"""A flight from its files to its log.

The resolved scenario (case, flight and controller files), the reference, the one tick loop
(runner.py in Python, flight_kernel.py compiled), termination, the flight log.

Imports config, model and control below it.
"""
