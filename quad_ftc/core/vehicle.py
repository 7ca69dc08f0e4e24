"""Vehicle parameters (MODEL.md section 7), loaded from YAML and validated."""

from dataclasses import dataclass, replace

from quad_ftc.core.config import ConfigError, Field, load_yaml_mapping, parse_fields
from quad_ftc.core.paths import config_dir

_POSITIVE = {'minimum': 0.0, 'exclusive_minimum': True}
_NONNEG = {'minimum': 0.0}
VEHICLE_FIELDS = {
    'mass_kg': Field('float', required=True, **_POSITIVE),
    'gravity_m_s2': Field('float', required=True, **_POSITIVE),
    'arm_length_m': Field('float', required=True, **_POSITIVE),
    'inertia_kg_m2': Field('floats', required=True, length=3, **_POSITIVE),
    'rotor_inertia_kg_m2': Field('float', required=True, **_NONNEG),
    'thrust_coefficient_n_s2': Field('float', required=True, **_POSITIVE),
    'drag_torque_coefficient_n_m_s2': Field('float', required=True, **_POSITIVE),
    'translational_drag_n_s_m': Field('floats', required=True, length=3, **_NONNEG),
    'rotational_drag_n_m_s': Field('floats', required=True, length=3, **_NONNEG),
    'rotor_thrust_max_n': Field('float', required=True, **_POSITIVE),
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

    def with_inertia_scale(self, scale):
        """Return this vehicle with Ix, Iy, Iz times ``scale`` (case 2's mismatch)."""
        return replace(self, inertia_kg_m2=tuple(scale * i for i in self.inertia_kg_m2))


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
