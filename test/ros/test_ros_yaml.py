"""One parameter file means the same to ROS 2's parser (rclpy, --params-file) and to ours.

Each file below goes to the real attitude_controller node (rcl_yaml_param_parser reads it,
rclpy declares the parameters) and to ``quad-ftc sim``'s loader: both must give the same
values, or both must refuse it.
"""

from pathlib import Path

import pytest
from quad_ftc.core.config.parse import ConfigError
from quad_ftc.core.config.paths import config_dir
from quad_ftc.core.sim.scenario import load_controller, load_flight
from quad_ftc.nodes.attitude_controller import AttitudeControllerNode
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.impl.implementation_singleton import rclpy_implementation

RCLInvalidROSArgsError = rclpy_implementation.RCLInvalidROSArgsError   # rcl refused the file

MASMC = (config_dir() / 'masmc.yaml').read_text()
FLIGHT = (config_dir() / 'flight.yaml').read_text()
BETA = 'reaching_gain_beta: [50.0, 50.0, 50.0]'
WIDTHS = 'rbf_widths: [2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0]'


def beta(values):
    """Write the MASMC file with reaching_gain_beta as ``values``."""
    return MASMC.replace(BETA, f'reaching_gain_beta: {values}')


# (name, controller file text, flight file text, both accept it)
FILES = [
    ('as shipped', MASMC, FLIGHT, True),
    ('exponents without a dot', beta('[5e1, 5.0e1, 50e0]'),
     FLIGHT.replace('physics_rate_hz: 1000.0', 'physics_rate_hz: 1e3'), True),
    ('hexadecimal float', MASMC.replace(WIDTHS, 'rbf_widths: [0x1p0, 1.0, 0x1.8p0, 1.0, 1.0, '
                                        '1.0, 1.0]'), FLIGHT, True),
    ('signed exponent', MASMC, FLIGHT.replace('position_kp: [6.0, 6.0, 6.0]',
                                              'position_kp: [6.0e+0, +6.0, 60.0e-1]'), True),
    ('integers for doubles', beta('[50, 50, 50]'), FLIGHT, False),
    ('one integer among doubles', beta('[50.0, 50, 50.0]'), FLIGHT, False),
    ('underscore digits are a string', beta('[5_0.0, 50.0, 50.0]'), FLIGHT,
     False),
    ('a boolean word for a string', MASMC.replace('controller: masmc', 'controller: y'),
     FLIGHT, False),
    ('a quoted number is a string', beta("['50.0', 50.0, 50.0]"), FLIGHT,
     False),
    ('infinity', beta('[.inf, 50.0, 50.0]'), FLIGHT, False),
]


def _through_ros(context, controller_file, flight_file):
    node = AttitudeControllerNode(cli_args=['--ros-args', '--params-file', str(flight_file),
                                            '--params-file', str(controller_file)],
                                  context=context)
    try:
        return node.config['controller'], node.config['flight']
    finally:
        node.destroy_node()


@pytest.mark.parametrize('name, controller_text, flight_text, accepted', FILES,
                         ids=[f[0].replace(' ', '_') for f in FILES])
def test_ros_and_quad_ftc_read_a_parameter_file_alike(tmp_path, context, name,
                                                      controller_text, flight_text, accepted):
    controller_file = tmp_path / 'controller.yaml'
    controller_file.write_text(controller_text)
    flight_file = tmp_path / 'flight.yaml'
    flight_file.write_text(flight_text)
    if accepted:
        ros_controller, ros_flight = _through_ros(context, controller_file, flight_file)
        ours_controller, ours_flight = load_controller(controller_file), load_flight(flight_file)
        assert ros_controller.law == ours_controller.law
        assert ros_controller.params == ours_controller.params
        assert ros_flight == ours_flight
    else:
        with pytest.raises((ConfigError, InvalidParameterTypeException,
                            InvalidParameterValueException, RCLInvalidROSArgsError)):
            _through_ros(context, controller_file, flight_file)
        with pytest.raises(ConfigError) as refused:
            load_controller(controller_file)
            load_flight(flight_file)
        assert str(controller_file) in str(refused.value)


def test_the_shipped_files_are_in_rclpy_form():
    # Every double in the shipped parameter files is written as a double (5.0, not 5).
    for path in (config_dir() / 'masmc.yaml', config_dir() / 'nasmc.yaml',
                 config_dir() / 'flight.yaml'):
        assert Path(path).is_file()
        (load_flight if path.name == 'flight.yaml' else load_controller)(path)
