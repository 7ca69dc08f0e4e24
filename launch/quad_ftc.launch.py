"""Launch the quad_ftc graph with a full ROS 2 install (``ros2 launch``).

    ros2 launch quad_ftc quad_ftc.launch.py case:=case2 controller:=masmc out:=bags/run1

Which nodes fly, and each node's parameter files and parameters, come from
quad_ftc.node_list (FLIGHT_VALUES, WIRING), the table ``quad-ftc fly`` builds its command
lines from. Only the launch imports below cannot run on a pip-wheel install; there,
``quad-ftc fly`` starts the same executables.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, SetEnvironmentVariable
from launch.conditions import IfCondition
from launch.substitutions import (EnvironmentVariable, LaunchConfiguration,
                                  PathJoinSubstitution, PythonExpression)
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from quad_ftc.node_list import CONTROLLER_NODES, NODES, wiring

# Launch arguments: name -> (default, description). Each feeds one of node_list's
# FLIGHT_VALUES (below); strings stay strings (ParameterValue), so out:='' works.
ARGUMENTS = {
    'case': ('case2', 'case name under share/quad_ftc/config/cases'),
    'controller': ('masmc', 'nasmc, masmc or active_ftc (a file under config/)'),
    'out': ('', 'bag directory ("" = bags/flight_<time>)'),
    'vehicle_file': ('', 'vehicle parameter YAML ("" = config/vehicle.yaml)'),
    'lockstep': ('true', 'true: lockstep; false: free-running'),
    'real_time_factor': ('1.0', 'free-running speed, simulated seconds per wall second'),
}


def flight_values(config):
    """Return node_list.FLIGHT_VALUES as substitutions of the launch arguments above."""
    def text(name):
        return ParameterValue(LaunchConfiguration(name), value_type=str)

    case_file = PathJoinSubstitution([config, 'cases', [LaunchConfiguration('case'), '.yaml']])
    return {'case_file': ParameterValue(case_file, value_type=str),
            'vehicle_file': text('vehicle_file'),
            'law': text('controller'),
            'out': text('out'),
            'lockstep': ParameterValue(LaunchConfiguration('lockstep'), value_type=bool),
            'real_time_factor': ParameterValue(LaunchConfiguration('real_time_factor'),
                                               value_type=float)}


def flies_with(name):
    """Start a node of node_list.CONTROLLER_NODES only with its controllers."""
    if name not in CONTROLLER_NODES:
        return None
    controller = LaunchConfiguration('controller')
    tokens = []
    for law in CONTROLLER_NODES[name]:   # "'active_ftc' == '<controller>' or ... False"
        tokens += [f"'{law}' == '", controller, "' or "]
    return IfCondition(PythonExpression(tokens + ['False']))


def node_parameters(config):
    """Return {node: its ``parameters``}: its files, then its values (node_list.wiring)."""
    files = {'flight': os.path.join(config, 'flight.yaml'),
             'controller': PathJoinSubstitution([config, [LaunchConfiguration('controller'),
                                                          '.yaml']])}
    values = flight_values(config)
    out = {}
    for name in NODES:
        file_keys, parameters = wiring(name, values)
        out[name] = [files[key] for key in file_keys] + [parameters]
    return out


def generate_launch_description():
    """Every node of quad_ftc.node_list, wired as ``quad-ftc fly`` wires them."""
    config = os.path.join(get_package_share_directory('quad_ftc'), 'config')
    nodes = [Node(package='quad_ftc', executable=name, name=name, output='screen',
                  parameters=parameters, condition=flies_with(name))
             for name, parameters in node_parameters(config).items()]
    return LaunchDescription([
        # Stay on this host unless the user's environment says otherwise.
        SetEnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE', EnvironmentVariable(
            'ROS_AUTOMATIC_DISCOVERY_RANGE', default_value='LOCALHOST')),
        *(DeclareLaunchArgument(name, default_value=default, description=description)
          for name, (default, description) in ARGUMENTS.items()),
        *nodes,
    ])
