"""When a flight ends before its duration: the ground plane and numerical divergence.

One rule for the offline runner and plant_sim alike (both call ``end_of_flight`` on the
plant's state and the rotor command of the tick, before integrating it), so a crash ends a
graph flight on the same tick as ``quad-ftc sim``; the scorecard (core/score/metrics.py) then
finds the same tick in the log and names the outcome.

- The ground is the plane z = GROUND_Z_M (ENU, z up); cases 3-4 start on it. Eq. 1 has no
  contact force, so a vehicle more than GROUND_TOLERANCE_M below the plane is falling
  through it: a crash, and the flight ends there.
- A non-finite state or rotor command (a tumbling vehicle's rates overflowing, a law
  dividing by zero) cannot be integrated further: the flight has diverged.
"""

import math

from quad_ftc.core.jit import jit

GROUND_Z_M = 0.0
# Rounding in a hover on the ground moves z by ~1e-15 m; 1 mm below it is falling.
GROUND_TOLERANCE_M = 1e-3
CRASHED = 'crashed'
DIVERGED = 'diverged'


# end_code's values.
FLYING, CRASHED_CODE, DIVERGED_CODE = 0, 1, 2


@jit
def end_code(state, forces_n, observed):
    """FLYING, CRASHED_CODE or DIVERGED_CODE for this tick (the kernels' form of the rule)."""
    for i in range(len(state)):
        if not math.isfinite(state[i]):
            return DIVERGED_CODE
    for i in range(len(forces_n)):
        if not math.isfinite(forces_n[i]):
            return DIVERGED_CODE
    for i in range(len(observed)):
        if not math.isfinite(observed[i]):
            return DIVERGED_CODE
    if state[2] < GROUND_Z_M - GROUND_TOLERANCE_M:
        return CRASHED_CODE
    return FLYING


def end_of_flight(state, forces_n, observed):
    """``(outcome, reason)`` if the flight ends at this tick, else None.

    ``state``: the plant's 12-state at t_k (quad_ftc.core.model.dynamics layout); ``forces_n``:
    the rotor command for [t_k, t_k+1); ``observed``: the state as the controllers saw it
    (after the Odometry round trip), checked for finiteness too.
    """
    code = end_code(state, tuple(forces_n), tuple(observed))
    if code == FLYING:
        return None
    if code == CRASHED_CODE:
        return CRASHED, (f'z = {state[2]:.3f} m: through the ground plane (z = '
                         f'{GROUND_Z_M:g} m)')
    for what, values in (('state', state), ('rotor command', forces_n),
                         ('observed state', observed)):
        for i, value in enumerate(values):
            if not math.isfinite(value):
                return DIVERGED, f'{what}[{i}] = {value!r} (not finite)'
    raise AssertionError('end_code and end_of_flight disagree')
