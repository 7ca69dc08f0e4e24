"""A bag's provenance back into files: the case, the flight rates and gains, the controller.

``quad-ftc rerun`` flies the recorded scenario again (same fault, same reference) with
another controller, from nothing but the bag's metadata.
"""

from pathlib import Path

from quad_ftc.bag import BagError
from quad_ftc.core.scenario import CONTROLLER_FIELDS, FLIGHT_FIELDS
import yaml


def _parameters(custom, node, path):
    text = custom.get(f'quad_ftc/parameters/{node}')
    if not text:
        raise BagError(f"{path}: no provenance for {node} in the bag's metadata (recorded "
                       'without the quad_ftc recorder?)')
    return yaml.safe_load(text)['parameters']


def _ros_file(path, parameters):
    path.write_text(yaml.safe_dump({'/**': {'ros__parameters': parameters}}, sort_keys=True))
    return path


def scenario_files(custom, bag_path, out_dir):
    """Write the recorded case, flight and controller files into ``out_dir``.

    Returns (case_file, flight_file, controller_file, vehicle_file or None).
    """
    if 'quad_ftc/case_yaml' not in custom:
        raise BagError(f'{bag_path}: the bag has no case file in its metadata: cannot rerun')
    out_dir = Path(out_dir)
    case_file = out_dir / 'case.yaml'
    case_file.write_text(custom['quad_ftc/case_yaml'])
    plant = _parameters(custom, 'plant_sim', bag_path)
    position = _parameters(custom, 'position_controller', bag_path)
    attitude = _parameters(custom, 'attitude_controller', bag_path)
    flight = {k: plant[k] for k in ('physics_rate_hz', 'attitude_rate_hz', 'position_rate_hz',
                                    'plant_model') if k in plant}   # older bags: no model
    flight.update({k: position[k] for k in FLIGHT_FIELDS if k.startswith('position_k')})
    flight_file = _ros_file(out_dir / 'flight.yaml', flight)
    controller_file = _ros_file(out_dir / 'controller.yaml',
                                {k: attitude[k] for k in CONTROLLER_FIELDS if k in attitude})
    vehicle = plant.get('vehicle_file') or None
    return case_file, flight_file, controller_file, vehicle


def vehicle_file_of(custom):
    """Return the vehicle file plant_sim flew with (None: the default vehicle)."""
    text = custom.get('quad_ftc/parameters/plant_sim')
    if not text:
        return None
    try:
        return (yaml.safe_load(text).get('parameters') or {}).get('vehicle_file') or None
    except (yaml.YAMLError, AttributeError):
        return None
