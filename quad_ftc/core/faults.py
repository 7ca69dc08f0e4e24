"""Actuator faults: per-rotor loss of effectiveness schedules (paper eq. 5).

A fault on rotor i scales its thrust by (1 - gamma_i), gamma in [0, 1]: 0 healthy, 1 total
loss. Each fault has an onset, an optional linear ramp to its full gamma and an optional
end; several faults may act at once, and on one rotor they combine multiplicatively (two
independent damages each keep their fraction).
"""

from dataclasses import dataclass

from quad_ftc.core.config import ConfigError, Field, parse_fields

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
        if t_s < self.onset_s or (self.end_s is not None and t_s >= self.end_s):
            return 0.0
        if self.ramp_s > 0.0 and t_s < self.onset_s + self.ramp_s:
            return self.loss * (t_s - self.onset_s) / self.ramp_s
        return self.loss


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

    def effectiveness(self, t_s):
        """Return each rotor's thrust factor, 1 - gamma, at ``t_s`` (a 4-tuple)."""
        eff = [1.0, 1.0, 1.0, 1.0]
        for fault in self.faults:
            eff[fault.rotor - 1] *= 1.0 - fault.loss_at(t_s)
        return tuple(eff)

    def onsets_s(self):
        """Onset times of the faults, in order."""
        return [f.onset_s for f in self.faults]
