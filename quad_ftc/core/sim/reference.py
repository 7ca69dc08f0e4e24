"""References: the eq. 34 second-order filter, the roll profile and filtered waypoints.

The filter ``y'' + 2 zeta wn y' + wn^2 y = wn^2 r`` (eq. 34: wn = 2 rad/s, zeta = 0.75)
driven by a piecewise-constant command is evaluated in closed form (a sum of step
responses), so a reference is a pure function of time: every node and the offline runner
sample the same numbers at any rate, with no filter state to keep in step.
"""

import math

import numpy as np
from quad_ftc.core.control.position import ReferenceSample
from quad_ftc.core.jit import jit

# Eq. 34: phi_d'' + 3 phi_d' + 4 phi_d = 4 phi_r.
EQ34_NATURAL_FREQUENCY_RAD_S = 2.0
EQ34_DAMPING = 0.75


class FilteredSteps:
    """One axis: a command that starts at ``initial`` and jumps at given times, filtered.

    The filter starts at rest at ``initial``. ``steps`` is a list of (t_s, value).
    """

    def __init__(self, initial, steps, natural_frequency_rad_s=EQ34_NATURAL_FREQUENCY_RAD_S,
                 damping=EQ34_DAMPING):
        if not 0.0 < damping < 1.0:
            raise ValueError(f'filter damping must be in (0, 1), got {damping!r}')
        if not natural_frequency_rad_s > 0.0:
            raise ValueError(f'filter natural frequency must be > 0, got '
                             f'{natural_frequency_rad_s!r}')
        self.initial = float(initial)
        self._wn2 = natural_frequency_rad_s ** 2
        self._decay = damping * natural_frequency_rad_s
        self._wd = natural_frequency_rad_s * math.sqrt(1.0 - damping ** 2)
        jumps = []   # (t_s, size) of each change of the command
        level = self.initial
        for t_s, value in sorted(steps):
            if value != level:
                jumps.append((float(t_s), float(value) - level))
                level = float(value)
        self.jump_t_s = np.array([t for t, _ in jumps], dtype=np.float64)
        self.jump_size = np.array([size for _, size in jumps], dtype=np.float64)

    @property
    def constants(self):
        """(wn^2, zeta wn, damped frequency) of the filter: what ``filter_sample`` takes."""
        return self._wn2, self._decay, self._wd

    def sample(self, t_s):
        """(y, dy/dt, d2y/dt2) at ``t_s``."""
        return filter_sample(t_s, self.initial, self.jump_t_s, self.jump_size, self._wn2,
                             self._decay, self._wd)


@jit
def filter_sample(t_s, initial, jump_t_s, jump_size, wn2, decay, wd):
    """Sample the eq. 34 filter and its derivatives at ``t_s``: a sum of step responses.

    Each jump of the command by ``size`` at ``t0`` adds the step response of
    y'' + 2 zeta wn y' + wn^2 y = wn^2 r, with decay = zeta wn and wd = wn sqrt(1 - zeta^2).
    """
    y = initial
    dy = 0.0
    ddy = 0.0
    for j in range(len(jump_t_s)):
        tau = t_s - jump_t_s[j]
        if tau < 0.0:
            break
        size = jump_size[j]
        envelope = math.exp(-decay * tau)
        sin_wd = math.sin(wd * tau)
        cos_wd = math.cos(wd * tau)
        y += size * (1.0 - envelope * (cos_wd + decay / wd * sin_wd))
        dy += size * wn2 / wd * envelope * sin_wd
        ddy += size * wn2 / wd * envelope * (wd * cos_wd - decay * sin_wd)
    return y, dy, ddy


class RollProfileReference:
    """Cases 1-2: hold position, track the filtered roll profile (eq. 34)."""

    regulates_xy = False

    def __init__(self, position_m, roll_steps_rad):
        self.position_m = tuple(position_m)
        self.roll = FilteredSteps(0.0, roll_steps_rad)

    def sample(self, t_s):
        """Sample the reference at ``t_s``."""
        return ReferenceSample(self.position_m, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, True,
                               self.roll.sample(t_s))


class WaypointReference:
    """Cases 3-4: waypoints held from given times, each axis through the eq. 34 filter."""

    regulates_xy = True

    def __init__(self, start_m, waypoints):
        """``waypoints``: list of (t_s, (x, y, z)); the filters start at rest at start_m."""
        self.axes = [FilteredSteps(start_m[i], [(t, p[i]) for t, p in waypoints])
                     for i in range(3)]

    def sample(self, t_s):
        """Sample the reference at ``t_s``."""
        (x, vx, ax), (y, vy, ay), (z, vz, az) = (axis.sample(t_s) for axis in self.axes)
        return ReferenceSample((x, y, z), (vx, vy, vz), (ax, ay, az), 0.0)
