"""Actuator faults: per-rotor loss of effectiveness schedules (paper eq. 5).

A fault on rotor i scales its thrust by (1 - gamma_i), gamma in [0, 1]: 0 healthy, 1 total
loss. Each fault has an onset, an optional linear ramp to its full gamma and an optional
end; several faults may act at once, and on one rotor they combine multiplicatively (two
independent damages each keep their fraction).
"""

from dataclasses import dataclass
import math

import numpy as np

from quad_ftc.core.config import ConfigError, Field, parse_fields
from quad_ftc.core.jit import jit

ROTOR_COUNT = 4

FAULT_FIELDS = {
    'rotor': Field('int', required=True, choices=(1, 2, 3, 4)),
    'loss': Field('float', required=True, minimum=0.0, maximum=1.0),  # gamma
    'onset_s': Field('float', required=True, minimum=0.0),
    'ramp_s': Field('float', default=0.0, minimum=0.0),
    'end_s': Field('float', default=None, minimum=0.0),
}


@dataclass(frozen=True)
class RotorFault:
    """Loss of effectiveness ``loss`` (gamma) on ``rotor`` (1..4) from ``onset_s``."""

    rotor: int
    loss: float
    onset_s: float
    ramp_s: float = 0.0
    end_s: float = None

    def loss_at(self, t_s):
        """Gamma of this fault at time ``t_s`` [s]."""
        return fault_loss(t_s, self.loss, self.onset_s, self.ramp_s,
                          math.inf if self.end_s is None else self.end_s)


@jit
def fault_loss(t_s, loss, onset_s, ramp_s, end_s):
    """Gamma of one fault at ``t_s``: 0 before onset and from end_s, a linear ramp between."""
    if t_s < onset_s or t_s >= end_s:
        return 0.0
    if ramp_s > 0.0 and t_s < onset_s + ramp_s:
        return loss * (t_s - onset_s) / ramp_s
    return loss


@jit
def schedule_effectiveness(t_s, rotor_index, loss, onset_s, ramp_s, end_s):
    """Each rotor's thrust factor 1 - gamma at ``t_s`` (a 4-tuple), faults combined by product.

    The faults are arrays (rotor_index 0..3), in the order FaultSchedule sorts them.
    """
    e0 = 1.0
    e1 = 1.0
    e2 = 1.0
    e3 = 1.0
    for j in range(len(rotor_index)):
        factor = 1.0 - fault_loss(t_s, loss[j], onset_s[j], ramp_s[j], end_s[j])
        r = rotor_index[j]
        if r == 0:
            e0 *= factor
        elif r == 1:
            e1 *= factor
        elif r == 2:
            e2 *= factor
        else:
            e3 *= factor
    return e0, e1, e2, e3


def fault_from_mapping(data, where):
    """Validate one fault entry of a case file."""
    values = parse_fields(data, FAULT_FIELDS, where)
    if values['end_s'] is not None and values['end_s'] <= values['onset_s']:
        raise ConfigError(f'{where}.end_s: must be after onset_s ({values["onset_s"]:g} s), '
                          f'got {values["end_s"]:g}')
    return RotorFault(**values)


class FaultSchedule:
    """Every fault of a flight; gives the per-rotor effectiveness at any time."""

    def __init__(self, faults=()):
        self.faults = tuple(sorted(faults, key=lambda f: (f.onset_s, f.rotor)))
        # Column arrays, for the compiled per-tick function (and the flight kernel).
        self.arrays = (np.array([f.rotor - 1 for f in self.faults], dtype=np.int64),
                       np.array([f.loss for f in self.faults], dtype=np.float64),
                       np.array([f.onset_s for f in self.faults], dtype=np.float64),
                       np.array([f.ramp_s for f in self.faults], dtype=np.float64),
                       np.array([math.inf if f.end_s is None else f.end_s
                                 for f in self.faults], dtype=np.float64))

    def effectiveness(self, t_s):
        """Return each rotor's thrust factor, 1 - gamma, at ``t_s`` (a 4-tuple)."""
        return schedule_effectiveness(t_s, *self.arrays)

    def onsets_s(self):
        """Onset times of the faults, in order."""
        return [f.onset_s for f in self.faults]
