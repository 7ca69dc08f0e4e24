"""Actuator faults: per-rotor loss of effectiveness schedules (paper eq. 5).

A fault on rotor i scales its thrust by (1 - gamma_i), gamma in [0, 1]: 0 healthy, 1 total
loss. Each fault has an onset, an optional linear ramp to its full gamma and an optional
end; several faults may act at once, and on one rotor they combine multiplicatively (two
independent damages each keep their fraction).

What is lost (``mode``):
- ``propeller`` (the default, the paper's eq. 5): a damaged propeller. The motor keeps
  following its command, so the rotor's speed, and its gyroscopic torque J_r Omega, stay;
  thrust and drag torque are (1 - gamma) of what that speed gives.
- ``motor``: a weakened or stopped motor. The speed command is sqrt(1 - gamma) of the
  commanded one (the same steady thrust as a propeller fault), and thrust, drag torque and
  the gyroscope follow the rotor's actual speed: a total loss stops the rotor (with the
  world's spin-down time constant, core/sim/world.py), as Gazebo's motor failure sets the
  joint speed to 0 (PX4-SITL_gazebo-classic gazebo_motor_model.cpp:282-286).
"""

from dataclasses import dataclass
import math

import numpy as np

from quad_ftc.core.config.parse import ConfigError, Field, parse_fields
from quad_ftc.core.jit import jit

ROTOR_COUNT = 4

FAULT_FIELDS = {
    'rotor': Field('int', required=True, choices=(1, 2, 3, 4),
                   description='which rotor: 1 front, 2 right, 3 rear, 4 left (docs/model.md)'),
    'loss': Field('float', required=True, minimum=0.0, maximum=1.0,  # gamma
                  description='loss of effectiveness gamma (eq. 5): 0 healthy, 1 total loss'),
    'onset_s': Field('float', required=True, minimum=0.0,
                     description='when the fault starts [s]; before duration_s'),
    'ramp_s': Field('float', default=0.0, minimum=0.0,
                    description='the loss grows linearly from 0 over this long [s] (0: a '
                                'step)'),
    'end_s': Field('float', default=None, minimum=0.0,
                   description='when the rotor is whole again [s] (none: never)'),
    'mode': Field('str', default='propeller', choices=('propeller', 'motor'),
                  description='what is lost: the propeller (speed and gyroscope stay) or the '
                              'motor (the rotor slows or stops)'),
}


@dataclass(frozen=True)
class RotorFault:
    """Loss of effectiveness ``loss`` (gamma) on ``rotor`` (1..4) from ``onset_s``."""

    rotor: int
    loss: float
    onset_s: float
    ramp_s: float = 0.0
    end_s: float = None
    mode: str = 'propeller'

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


# One runtime loss change: from the tick at ``t_s`` on, rotor ``rotor``'s runtime gamma is
# ``loss`` (quad-ftc rerun replays a recorded flight's `ros2 param set rotor_N_loss` so).
LOSS_CHANGE_FIELDS = (Field('float', minimum=0.0), Field('int', choices=(1, 2, 3, 4)),
                      Field('float', minimum=0.0, maximum=1.0))


def parse_loss_changes(text, where):
    """Read ``[[t_s, rotor, loss], ...]`` (YAML, '' for none): a tuple sorted by time."""
    from quad_ftc.core.config.parse import parse_yaml
    if not text.strip():
        return ()
    data = parse_yaml(text, where.rstrip(':'))
    if not isinstance(data, list):
        raise ConfigError(f'{where}: expected a list of [t_s, rotor, loss], got {data!r:.60}')
    changes = []
    for i, entry in enumerate(data):
        if not isinstance(entry, list) or len(entry) != 3:
            raise ConfigError(f'{where}[{i}]: expected [t_s, rotor, loss], got {entry!r:.60}')
        t_s, rotor, loss = (field.parse(value, f'{where}[{i}][{j}]')
                            for j, (field, value) in enumerate(zip(LOSS_CHANGE_FIELDS, entry)))
        changes.append((t_s, rotor, loss))
    return tuple(sorted(changes, key=lambda c: c[0]))   # stable: same-tick order kept


def format_loss_changes(changes):
    """Write loss changes as parse_loss_changes reads them (floats exactly, by repr)."""
    return '[' + ', '.join(f'[{float(t_s)!r}, {int(rotor)}, {float(loss)!r}]'
                           for t_s, rotor, loss in changes) + ']' if changes else ''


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
        self.arrays = self._columns(self.faults)
        # The same columns split by mode: a world flight applies the two differently.
        self.propeller_arrays = self._columns([f for f in self.faults if f.mode == 'propeller'])
        self.motor_arrays = self._columns([f for f in self.faults if f.mode == 'motor'])

    @staticmethod
    def _columns(faults):
        return (np.array([f.rotor - 1 for f in faults], dtype=np.int64),
                np.array([f.loss for f in faults], dtype=np.float64),
                np.array([f.onset_s for f in faults], dtype=np.float64),
                np.array([f.ramp_s for f in faults], dtype=np.float64),
                np.array([math.inf if f.end_s is None else f.end_s for f in faults],
                         dtype=np.float64))

    @property
    def has_motor_faults(self):
        """Tell whether a fault of ``mode: motor`` is in the schedule (it needs a world path)."""
        return len(self.motor_arrays[0]) > 0

    def effectiveness(self, t_s):
        """Return each rotor's thrust factor, 1 - gamma, at ``t_s`` (a 4-tuple)."""
        return schedule_effectiveness(t_s, *self.arrays)

    def split_effectiveness(self, t_s):
        """(propeller, motor) factors at ``t_s``: each the product over its mode's faults."""
        return (schedule_effectiveness(t_s, *self.propeller_arrays),
                schedule_effectiveness(t_s, *self.motor_arrays))

    def onsets_s(self):
        """Onset times of the faults, in order."""
        return [f.onset_s for f in self.faults]
