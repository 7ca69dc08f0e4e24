"""Vehicle parameters (docs/model.md §9), loaded from YAML and validated."""

from dataclasses import dataclass, replace

from quad_ftc.core.config.parse import ConfigError, Field, load_yaml_mapping, parse_fields
from quad_ftc.core.config.paths import config_dir

# Bounds wide enough for any multirotor from a 10 g micro to a 1 t cargo drone, narrow
# enough that 1 / I, b / d and friends stay finite.
VEHICLE_FIELDS = {
    'mass_kg': Field('float', required=True, minimum=1e-3, maximum=1e3,
                     description='mass m [kg]'),
    'gravity_m_s2': Field('float', required=True, minimum=0.0, exclusive_minimum=True,
                          maximum=100.0, description='gravity g [m/s^2]'),
    'arm_length_m': Field('float', required=True, minimum=1e-3, maximum=10.0,
                          description='rotor arm L, centre to rotor axis [m]'),
    'inertia_kg_m2': Field('floats', required=True, length=3, minimum=1e-7, maximum=1e4,
                           description='I_x, I_y, I_z [kg m^2]'),
    'rotor_inertia_kg_m2': Field('float', required=True, minimum=0.0, maximum=10.0,
                                 description='rotor inertia J_r (gyroscopic terms) [kg m^2]'),
    'thrust_coefficient_n_s2': Field('float', required=True, minimum=1e-12, maximum=1.0,
                                     description='thrust = b Omega^2: b [N s^2]'),
    'drag_torque_coefficient_n_m_s2': Field('float', required=True, minimum=1e-12,
                                            maximum=1.0,
                                            description='drag torque = d Omega^2: d [N m s^2]'),
    'translational_drag_n_s_m': Field('floats', required=True, length=3, minimum=0.0,
                                      maximum=1e3,
                                      description='K_1..K_3, drag on x, y, z [N s/m]'),
    'rotational_drag_n_m_s': Field('floats', required=True, length=3, minimum=0.0,
                                   maximum=1e3,
                                   description='K_4..K_6, drag on roll, pitch, yaw [N m s]'),
    'rotor_thrust_max_n': Field('float', required=True, minimum=1e-3, maximum=1e5,
                                description="one rotor's largest thrust [N]"),
}


@dataclass(frozen=True)
class VehicleParams:
    """Physical constants of the quadrotor (SI units, names carry them)."""

    mass_kg: float
    gravity_m_s2: float
    arm_length_m: float
    inertia_kg_m2: tuple            # (Ix, Iy, Iz)
    rotor_inertia_kg_m2: float      # Jr
    thrust_coefficient_n_s2: float  # b
    drag_torque_coefficient_n_m_s2: float  # d
    translational_drag_n_s_m: tuple  # (Kx, Ky, Kz)
    rotational_drag_n_m_s: tuple     # (K_phi, K_theta, K_psi)
    rotor_thrust_max_n: float

    @property
    def hover_thrust_n(self):
        """Total thrust that balances gravity, m g [N]."""
        return self.mass_kg * self.gravity_m_s2

    @property
    def hover_rotor_thrust_n(self):
        """Each rotor's share of the hover thrust, m g / 4 [N]."""
        return self.hover_thrust_n / 4.0

    def with_inertia_scale(self, scale):
        """Return this vehicle with Ix, Iy, Iz times ``scale`` (case 2's mismatch)."""
        return replace(self, inertia_kg_m2=tuple(scale * i for i in self.inertia_kg_m2))

    def with_mass_scale(self, scale):
        """Return this vehicle with its mass times ``scale`` (a payload the law ignores)."""
        return replace(self, mass_kg=scale * self.mass_kg)


def vehicle_from_mapping(data, where):
    """Build VehicleParams from a mapping; errors name ``where``."""
    values = parse_fields(data, VEHICLE_FIELDS, where)
    vehicle = VehicleParams(**values)
    if 4 * vehicle.rotor_thrust_max_n <= vehicle.hover_thrust_n:
        raise ConfigError(f'{where} rotor_thrust_max_n: four rotors at '
                          f'{vehicle.rotor_thrust_max_n:g} N cannot lift '
                          f'{vehicle.hover_thrust_n:g} N')
    return vehicle


def load_vehicle(path=None):
    """Load and validate a vehicle file (default: config/vehicle.yaml)."""
    path = path or config_dir() / 'vehicle.yaml'
    return vehicle_from_mapping(load_yaml_mapping(path), f'{path}:')
