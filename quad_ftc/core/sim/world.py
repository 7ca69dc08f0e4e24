"""World files: the sensing, actuation and air a flight happens in (config/worlds/*.yaml).

A world says what stands between the vehicle and its controllers, each part optional:

- ``rotors``: rotor speeds with first-order dynamics (core/model/rotors.py), or none;
- ``imu``: gyro and accelerometer noise, bias random walk and turn-on bias, sampled every
  attitude tick (PX4's gazebo_imu_plugin model, core/model/sensors.py);
- ``odometry``: the state the controllers read (/quad/state): pose noise drawn at the pose
  rate and held between samples (a motion-capture system, RotorPy's external_mocap), body
  rates from the gyro or the truth, and a measurement delay in whole attitude ticks;
- ``command_delay_ticks``: rotor commands act this many ticks after they were computed;
- ``wind``: a steady wind plus Dryden turbulence (MIL-F-8785C; core/model/wind.py), acting
  through the translational drag on the air-relative velocity.

A section left out is off. ``ideal`` (config/worlds/ideal.yaml, the default) has every one
off: such a world flies today's code path unchanged (``World.ideal``), so the paper's
reproduction keeps its numbers to the bit. ``noise_scale`` multiplies every sensor noise,
random walk and turn-on sigma (a campaign axis). Every random draw comes from the flight's
seed (core/sim/streams.py).
"""

from dataclasses import dataclass

from quad_ftc.core.config.names import NameField
from quad_ftc.core.config.parse import (ConfigError, Field, join_where, load_yaml_mapping,
                                        parse_fields, parse_yaml)
from quad_ftc.core.sim.scenario import resolve_config_file

DEFAULT_WORLD = 'ideal'
_NONNEG = {'minimum': 0.0}
_TAU = {'minimum': 0.0, 'exclusive_minimum': True, 'maximum': 1e6}   # s
_DENSITY = {'minimum': 0.0, 'maximum': 1e3}
MAX_DELAY_S = 1.0
MAX_WIND_M_S = 50.0

ROTORS_FIELDS = {
    'dynamics': Field('str', required=True, choices=('none', 'first_order_speed'),
                      description='rotor speed model: none (thrust follows the command) or a '
                                  'first-order lag on rotor speed'),
    'time_constant_up_s': Field('float', default=None, **_TAU,
                                description='spin-up time constant of rotor speed [s]'),
    'time_constant_down_s': Field('float', default=None, **_TAU,
                                  description='spin-down time constant of rotor speed [s]'),
}
IMU_FIELDS = {
    'gyro_noise_density_rad_s_rthz': Field('float', default=0.0, **_DENSITY,
                                           description='gyro white noise density '
                                                       '[rad/s/sqrt(Hz)]'),
    'gyro_random_walk_rad_s2_rthz': Field('float', default=0.0, **_DENSITY,
                                          description='gyro bias random walk '
                                                      '[rad/s^2/sqrt(Hz)]'),
    'gyro_bias_correlation_time_s': Field('float', default=1000.0, **_TAU,
                                          description='gyro bias correlation time [s]'),
    'gyro_turn_on_bias_sigma_rad_s': Field('float', default=0.0, **_DENSITY,
                                           description='rms of the gyro bias at turn-on '
                                                       '[rad/s]'),
    'accel_noise_density_m_s2_rthz': Field('float', default=0.0, **_DENSITY,
                                           description='accelerometer white noise density '
                                                       '[m/s^2/sqrt(Hz)]'),
    'accel_random_walk_m_s3_rthz': Field('float', default=0.0, **_DENSITY,
                                         description='accelerometer bias random walk '
                                                     '[m/s^3/sqrt(Hz)]'),
    'accel_bias_correlation_time_s': Field('float', default=300.0, **_TAU,
                                           description='accelerometer bias correlation time '
                                                       '[s]'),
    'accel_turn_on_bias_sigma_m_s2': Field('float', default=0.0, **_DENSITY,
                                           description='rms of the accelerometer bias at '
                                                       'turn-on [m/s^2]'),
}
ODOMETRY_FIELDS = {
    'pose_rate_hz': Field('float', default=None, minimum=0.0, exclusive_minimum=True,
                          maximum=1e6, description='pose samples a second; divides the '
                                                   'attitude rate'),
    'position_noise_density_m_rthz': Field('float', default=0.0, **_DENSITY,
                                           description='position noise density '
                                                       '[m/sqrt(Hz)]'),
    'velocity_noise_density_m_s_rthz': Field('float', default=0.0, **_DENSITY,
                                             description='velocity noise density '
                                                         '[m/s/sqrt(Hz)]'),
    'attitude_noise_density_rad_rthz': Field('float', default=0.0, **_DENSITY,
                                             description='attitude noise density '
                                                         '[rad/sqrt(Hz)]'),
    'body_rates': Field('str', default='gyro', choices=('gyro', 'truth'),
                        description='the body rates in the odometry: the IMU gyro sample '
                                    '(as a rate loop reads) or the truth'),
    'delay_s': Field('float', default=0.0, minimum=0.0, maximum=MAX_DELAY_S,
                     description='measurement delay [s], whole attitude ticks'),
}
WIND_FIELDS = {
    'steady_m_s': Field('floats', default=(0.0, 0.0, 0.0), length=3, minimum=-MAX_WIND_M_S,
                        maximum=MAX_WIND_M_S, description='mean wind, world ENU [m/s]'),
    'dryden_sigma_m_s': Field('floats', default=(0.0, 0.0, 0.0), length=3, minimum=0.0,
                              maximum=MAX_WIND_M_S,
                              description='rms of the turbulence on x, y, z [m/s]'),
    'dryden_altitude_m': Field('float', default=2.0, minimum=0.0, exclusive_minimum=True,
                               maximum=300.0, description='altitude of the scale lengths '
                                                          '(MIL-F-8785C low altitude) [m]'),
    'dryden_airspeed_m_s': Field('float', default=1.0, minimum=0.0, exclusive_minimum=True,
                                 maximum=100.0, description='speed the frozen turbulence '
                                                            'passes at [m/s]'),
}
WORLD_FIELDS = {
    'name': NameField(required=True, description="the world's name (scorecards, bags)"),
    'description': Field('str', default='', description='one line for people'),
    'noise_scale': Field('float', default=1.0, minimum=0.0, maximum=100.0,
                         description='multiplies every sensor noise, random walk and turn-on '
                                     'sigma'),
    'rotors': Field('any', default=None, description='a rotors section (none: thrust '
                                                     'follows the command)'),
    'imu': Field('any', default=None, description='an imu section (none: no IMU)'),
    'odometry': Field('any', default=None, description='an odometry section (none: the '
                                                       'controllers read the true state)'),
    'command_delay_ticks': Field('int', default=0, minimum=0, maximum=100,
                                 description='rotor commands act this many attitude ticks '
                                             'after they were computed'),
    'wind': Field('any', default=None, description='a wind section (none: still air)'),
}
# The ``world`` parameter of the nodes that fly in one (plant_sim) or model it (fault_detector).
WORLD_PARAMETER = Field('str', default=DEFAULT_WORLD,
                        description='the world flown in: a name under config/worlds/ (ideal, '
                                    'px4_sitl, harsh) or a YAML path (ideal: no sensors, '
                                    'delays, rotor dynamics or wind)')
SECTIONS = {'rotors': ROTORS_FIELDS, 'imu': IMU_FIELDS, 'odometry': ODOMETRY_FIELDS,
            'wind': WIND_FIELDS}


@dataclass(frozen=True)
class World:
    """A validated world file; sections are dicts of their fields, or None when off."""

    name: str
    source: str
    text: str                 # the file as read: provenance, and ``rerun`` reads it back
    noise_scale: float = 1.0
    rotors: dict = None
    imu: dict = None
    odometry: dict = None
    command_delay_ticks: int = 0
    wind: dict = None
    description: str = ''

    @property
    def ideal(self):
        """Tell whether every part is off: the flight is today's ideal one, to the bit."""
        return (self.rotors is None and self.imu is None and self.odometry is None
                and self.command_delay_ticks == 0 and self.wind is None)

    @property
    def rotor_dynamics(self):
        """Return the rotor model's name: none when the section is off."""
        return 'none' if self.rotors is None else self.rotors['dynamics']

    def measurement_delay_ticks(self, attitude_rate_hz):
        """Return the odometry's delay in attitude ticks (0 without an odometry section)."""
        if self.odometry is None:
            return 0
        return round(self.odometry['delay_s'] * attitude_rate_hz)

    def pose_every(self, attitude_rate_hz):
        """Return the attitude ticks per pose sample (1 without a pose rate: every tick)."""
        if self.odometry is None or self.odometry['pose_rate_hz'] is None:
            return 1
        return round(attitude_rate_hz / self.odometry['pose_rate_hz'])

    def check_rates(self, attitude_rate_hz, where=None):
        """Refuse a delay that is not whole ticks, or a pose rate that does not divide."""
        where = where or f'{self.source}:'
        if self.odometry is None:
            return
        ticks = self.odometry['delay_s'] * attitude_rate_hz
        if abs(ticks - round(ticks)) > 1e-9:
            raise ConfigError(f'{join_where(where, "odometry.delay_s")}: '
                              f'{self.odometry["delay_s"]:g} s is not a whole number of '
                              f'attitude ticks ({1e3 / attitude_rate_hz:g} ms each)')
        rate = self.odometry['pose_rate_hz']
        if rate is not None:
            ratio = attitude_rate_hz / rate
            if rate > attitude_rate_hz or abs(ratio - round(ratio)) > 1e-9:
                raise ConfigError(f'{join_where(where, "odometry.pose_rate_hz")}: '
                                  f'{rate:g} Hz must divide the attitude rate '
                                  f'({attitude_rate_hz:g} Hz)')


def world_from_text(text, source):
    """Validate a world file's text read from ``source``."""
    data = parse_yaml(text, str(source))
    if not isinstance(data, dict):
        raise ConfigError(f'{source}: expected a mapping, got {type(data).__name__}')
    return world_from_mapping(data, source, text)


def world_from_mapping(data, source, text=None):
    """Validate a world mapping (``text``: the file it came from, kept as provenance)."""
    where = f'{source}:'
    values = parse_fields(data, WORLD_FIELDS, where)
    sections = {}
    for key, fields in SECTIONS.items():
        if values[key] is None:
            sections[key] = None
            continue
        sections[key] = parse_fields(values[key], fields, join_where(where, key))
    rotors = sections['rotors']
    if rotors is not None and rotors['dynamics'] != 'none':
        for key in ('time_constant_up_s', 'time_constant_down_s'):
            if rotors[key] is None:
                raise ConfigError(f'{join_where(where, "rotors")}: missing required key '
                                  f'{key!r} (dynamics {rotors["dynamics"]})')
    if rotors is not None and rotors['dynamics'] == 'none':
        rotors = None   # the same as no section: the ideal thrust path
    if text is None:
        import yaml
        text = yaml.safe_dump(data, sort_keys=False)
    return World(values['name'], str(source), text, values['noise_scale'], rotors,
                 sections['imu'], sections['odometry'], values['command_delay_ticks'],
                 sections['wind'], values['description'])


def load_world(name_or_path=None):
    """Load a world by name (config/worlds/NAME.yaml) or path; None gives ``ideal``."""
    path = resolve_config_file(name_or_path or DEFAULT_WORLD, 'worlds', 'world')
    load_yaml_mapping(path)   # the usual size, binary and duplicate-key checks
    return world_from_text(path.read_text(encoding='utf-8'), path)


def world_field_paths():
    """Every field a campaign may vary, as ``section.key`` (or a top-level key)."""
    paths = [key for key in WORLD_FIELDS if key not in SECTIONS and key != 'name']
    for section, fields in SECTIONS.items():
        paths += [f'{section}.{key}' for key in fields]
    return paths
