"""Scenarios as data: case files, controller parameter files, flight (rate/gain) files.

A case file (config/cases/*.yaml) says what happens: duration, faults, reference, plant
inertia scale, initial state. Controller files (config/nasmc.yaml, config/masmc.yaml) and
the flight file (config/flight.yaml) are ROS 2 parameter files (``/**:`` then
``ros__parameters:``), so the same files feed ``--params-file`` of the nodes.
"""

from dataclasses import dataclass, field
import math
from pathlib import Path

from quad_ftc.core.config import (ConfigError, Field, join_where, load_yaml_mapping,
                                  parse_fields, ros_parameters)
from quad_ftc.core.control.attitude import CONTROL_LAWS, SmcParams
from quad_ftc.core.control.position import PositionGains
from quad_ftc.core.faults import fault_from_mapping, FaultSchedule
from quad_ftc.core.paths import config_dir
from quad_ftc.core.reference import RollProfileReference, WaypointReference
from quad_ftc.core.timing import period_ns

_NONNEG = {'minimum': 0.0}
_POSITIVE = {'minimum': 0.0, 'exclusive_minimum': True}

CASE_FIELDS = {
    'name': Field('str', required=True),
    'description': Field('str', default=''),
    'duration_s': Field('float', required=True, **_POSITIVE),
    'inertia_scale': Field('float', default=1.0, **_POSITIVE),
    'reference': Field('any', required=True),
    'initial_state': Field('any', default={}),
    'faults': Field('any', default=[]),
}
INITIAL_STATE_FIELDS = {
    'position_m': Field('floats', default=(0.0, 0.0, 0.0), length=3),
    'velocity_m_s': Field('floats', default=(0.0, 0.0, 0.0), length=3),
    'euler_rad': Field('floats', default=(0.0, 0.0, 0.0), length=3),
    'euler_rate_rad_s': Field('floats', default=(0.0, 0.0, 0.0), length=3),
}
ROLL_PROFILE_FIELDS = {
    'kind': Field('str', required=True, choices=('roll_profile', 'waypoints')),
    'position_m': Field('floats', required=True, length=3),
    'roll_steps_deg': Field('any', required=True),   # [[t_s, roll_deg], ...]
}
WAYPOINT_FIELDS = {
    'kind': Field('str', required=True, choices=('roll_profile', 'waypoints')),
    'waypoints': Field('any', required=True),        # [[t_s, x, y, z], ...]
}


@dataclass(frozen=True)
class Case:
    """One flight scenario, validated."""

    name: str
    source: str
    duration_s: float
    inertia_scale: float
    reference: object
    faults: FaultSchedule
    initial_state: tuple         # the 12-state vector of quad_ftc.core.dynamics
    description: str = ''
    raw: dict = field(default_factory=dict, compare=False)   # the file, for provenance


def _time_rows(rows, width, where, what):
    """Validate a list of [t_s, v1, ...] rows with non-decreasing, non-negative times."""
    if not isinstance(rows, list) or not rows:
        raise ConfigError(f'{where}: expected a non-empty list of [{what}]')
    out = []
    last_t = -math.inf
    for i, row in enumerate(rows):
        spot = f'{where}[{i}]'
        values = Field('floats', length=width).parse(row, spot)
        if values[0] < 0.0:
            raise ConfigError(f'{spot}: time must be >= 0, got {values[0]:g}')
        if values[0] < last_t:
            raise ConfigError(f'{spot}: times must not decrease ({values[0]:g} after '
                              f'{last_t:g})')
        last_t = values[0]
        out.append(values)
    return out


def _reference_from_mapping(data, start_m, where):
    if not isinstance(data, dict) or 'kind' not in data:
        raise ConfigError(f'{where}: expected a mapping with kind: roll_profile or waypoints')
    if data['kind'] == 'roll_profile':
        values = parse_fields(data, ROLL_PROFILE_FIELDS, where)
        rows = _time_rows(values['roll_steps_deg'], 2, join_where(where, 'roll_steps_deg'),
                          't_s, roll_deg')
        return RollProfileReference(values['position_m'],
                                    [(t, math.radians(deg)) for t, deg in rows])
    values = parse_fields(data, WAYPOINT_FIELDS, where)
    rows = _time_rows(values['waypoints'], 4, join_where(where, 'waypoints'),
                      't_s, x_m, y_m, z_m')
    return WaypointReference(start_m, [(r[0], r[1:]) for r in rows])


def case_from_mapping(data, source):
    """Validate a case mapping read from ``source``."""
    where = f'{source}:'
    values = parse_fields(data, CASE_FIELDS, where)
    init = parse_fields(values['initial_state'], INITIAL_STATE_FIELDS,
                        join_where(where, 'initial_state'))
    faults_where = join_where(where, 'faults')
    if not isinstance(values['faults'], list):
        raise ConfigError(f'{faults_where}: expected a list of faults')
    faults = [fault_from_mapping(f, f'{faults_where}[{i}]')
              for i, f in enumerate(values['faults'])]
    reference = _reference_from_mapping(values['reference'], init['position_m'],
                                        join_where(where, 'reference'))
    initial_state = (init['position_m'] + init['euler_rad'] + init['velocity_m_s']
                     + init['euler_rate_rad_s'])
    return Case(values['name'], str(source), values['duration_s'], values['inertia_scale'],
                reference, FaultSchedule(faults), initial_state, values['description'],
                raw=data)


def resolve_config_file(name_or_path, folder, what):
    """Resolve a bare name (``case2``) under config/``folder``, or a YAML path."""
    path = Path(name_or_path)
    if path.suffix in ('.yaml', '.yml') or path.exists():
        if not path.is_file():
            raise ConfigError(f'{path}: no such {what} file')
        return path
    candidate = config_dir() / folder / f'{name_or_path}.yaml'
    if not candidate.is_file():
        known = sorted(p.stem for p in (config_dir() / folder).glob('*.yaml'))
        raise ConfigError(f'unknown {what} {name_or_path!r} (known: {", ".join(known)}; '
                          f'or give a path to a YAML file)')
    return candidate


def load_case(name_or_path):
    """Load a case by name (config/cases/NAME.yaml) or path."""
    path = resolve_config_file(name_or_path, 'cases', 'case')
    return case_from_mapping(load_yaml_mapping(path), path)


# Controller parameter files (ROS 2 form). Names are the attitude_controller's parameters.
CONTROLLER_FIELDS = {
    'controller': Field('str', required=True, choices=tuple(CONTROL_LAWS)),
    'surface_slope_c': Field('floats', default=SmcParams.c, length=3, **_POSITIVE),
    'reaching_gain_beta': Field('floats', default=SmcParams.beta, length=3, **_NONNEG),
    'switching_adaptation_alpha2': Field('floats', default=SmcParams.alpha2, length=3,
                                         **_NONNEG),
    'switching_gain_initial': Field('floats', default=SmcParams.gamma_hat_initial, length=3,
                                    **_NONNEG),
    'network_adaptation_alpha1': Field('floats', default=SmcParams.alpha1, length=3,
                                       **_NONNEG),
    'rbf_centres': Field('floats', default=SmcParams.rbf_centres),
    'rbf_widths': Field('floats', default=SmcParams.rbf_widths, **_POSITIVE),
}


@dataclass(frozen=True)
class ControllerConfig:
    """Which attitude law, with which gains; ``source`` for provenance."""

    law: str
    params: SmcParams
    source: str
    parameters: dict    # the ROS parameter values as given (complete)


def controller_from_parameters(params, where):
    """Validate attitude_controller parameters (a ros__parameters mapping)."""
    values = parse_fields(params, CONTROLLER_FIELDS, where)
    if len(values['rbf_centres']) != len(values['rbf_widths']):
        raise ConfigError(f'{join_where(where, "rbf_widths")}: expected one width per centre '
                          f'({len(values["rbf_centres"])}), got {len(values["rbf_widths"])}')
    smc = SmcParams(c=values['surface_slope_c'], beta=values['reaching_gain_beta'],
                    alpha2=values['switching_adaptation_alpha2'],
                    gamma_hat_initial=values['switching_gain_initial'],
                    alpha1=values['network_adaptation_alpha1'],
                    rbf_centres=values['rbf_centres'], rbf_widths=values['rbf_widths'])
    return ControllerConfig(values['controller'], smc, where.rstrip(':'), values)


def load_controller(name_or_path):
    """Load ``nasmc``/``masmc`` (config/NAME.yaml) or a parameter file path."""
    path = resolve_config_file(name_or_path, '.', 'controller')
    data = load_yaml_mapping(path)
    return controller_from_parameters(ros_parameters(data, path), f'{path}:')


# Loop rates and position gains, shared by every node (config/flight.yaml).
FLIGHT_FIELDS = {
    'physics_rate_hz': Field('float', default=1000.0, **_POSITIVE),
    'attitude_rate_hz': Field('float', default=500.0, **_POSITIVE),
    'position_rate_hz': Field('float', default=100.0, **_POSITIVE),
    'position_kp': Field('floats', default=PositionGains.kp, length=3, **_NONNEG),
    'position_kd': Field('floats', default=PositionGains.kd, length=3, **_NONNEG),
    'position_ki': Field('floats', default=PositionGains.ki, length=3, **_NONNEG),
}


@dataclass(frozen=True)
class FlightConfig:
    """Loop rates (physics >= attitude >= position, integer ratios) and position gains."""

    physics_rate_hz: float = 1000.0
    attitude_rate_hz: float = 500.0
    position_rate_hz: float = 100.0
    position_gains: PositionGains = PositionGains()

    @property
    def physics_substeps(self):
        """Physics steps per attitude step."""
        return round(self.physics_rate_hz / self.attitude_rate_hz)

    @property
    def position_every(self):
        """Attitude steps per position step."""
        return round(self.attitude_rate_hz / self.position_rate_hz)


def _integer_ratio(high, low):
    ratio = high / low
    return abs(ratio - round(ratio)) < 1e-9 and round(ratio) >= 1


def flight_from_parameters(params, where):
    """Validate the flight parameters (rates and position gains)."""
    v = parse_fields(params, FLIGHT_FIELDS, where)
    if not _integer_ratio(v['physics_rate_hz'], v['attitude_rate_hz']):
        raise ConfigError(f'{join_where(where, "attitude_rate_hz")}: physics_rate_hz '
                          f'({v["physics_rate_hz"]:g}) must be a whole multiple of it '
                          f'({v["attitude_rate_hz"]:g})')
    if not _integer_ratio(v['attitude_rate_hz'], v['position_rate_hz']):
        raise ConfigError(f'{join_where(where, "position_rate_hz")}: attitude_rate_hz '
                          f'({v["attitude_rate_hz"]:g}) must be a whole multiple of it '
                          f'({v["position_rate_hz"]:g})')
    for key in ('physics_rate_hz', 'attitude_rate_hz', 'position_rate_hz'):
        try:
            period_ns(v[key])
        except ValueError as exc:
            raise ConfigError(f'{join_where(where, key)}: {exc}') from None
    gains = PositionGains(kp=v['position_kp'], kd=v['position_kd'], ki=v['position_ki'])
    return FlightConfig(v['physics_rate_hz'], v['attitude_rate_hz'], v['position_rate_hz'],
                        gains)


def load_flight(path=None):
    """Load config/flight.yaml (or ``path``)."""
    path = Path(path) if path else config_dir() / 'flight.yaml'
    data = load_yaml_mapping(path)
    return flight_from_parameters(ros_parameters(data, path), f'{path}:')
