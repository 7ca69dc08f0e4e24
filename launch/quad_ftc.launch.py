"""Launch the quad_ftc graph with a full ROS 2 install (``ros2 launch``).

    ros2 launch quad_ftc quad_ftc.launch.py case:=case2 controller:=masmc out:=bags/run1

The node list comes from quad_ftc.node_list, the single definition setup.py and
``quad-ftc fly`` use. Only the launch imports below cannot run on a pip-wheel install;
there, ``quad-ftc fly`` starts the same executables.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, SetEnvironmentVariable
from launch.conditions import IfCondition
from launch.substitutions import (EnvironmentVariable, LaunchConfiguration,
                                  PathJoinSubstitution, PythonExpression)
from launch_ros.actions import Node
from quad_ftc.node_list import CONTROLLER_NODES, NODES, SIM_TIME_NODES


def generate_launch_description():
    """Every node of quad_ftc.node_list, wired as ``quad-ftc fly`` wires them."""
    config = os.path.join(get_package_share_directory('quad_ftc'), 'config')
    case = LaunchConfiguration('case')
    case_file = PathJoinSubstitution([config, 'cases', [case, '.yaml']])
    controller_file = PathJoinSubstitution([config, [LaunchConfiguration('controller'),
                                                     '.yaml']])
    flight_file = os.path.join(config, 'flight.yaml')
    controller = LaunchConfiguration('controller')
    per_node = {
        'recorder': [{'out': LaunchConfiguration('out'), 'controller': controller}],
        'fault_injector': [{'case': case_file}],
        'fault_detector': [controller_file, {'case': case_file}],
        'position_controller': [{'case': case_file}],
        'attitude_controller': [controller_file],
        'plant_sim': [{'case': case_file, 'wait_for_recorder': True,
                       'controller': controller}],
    }

    def flies_with(name):
        # A node of node_list.CONTROLLER_NODES starts only with its controllers.
        if name not in CONTROLLER_NODES:
            return None
        tokens = []
        for law in CONTROLLER_NODES[name]:   # "'active_ftc' == '<controller>' or ... False"
            tokens += [f"'{law}' == '", controller, "' or "]
        return IfCondition(PythonExpression(tokens + ['False']))

    nodes = [Node(package='quad_ftc', executable=name, name=name, output='screen',
                  parameters=[flight_file, {'use_sim_time': name in SIM_TIME_NODES}]
                  + per_node[name], condition=flies_with(name))
             for name in NODES]
    return LaunchDescription([
        # Stay on this host unless the user's environment says otherwise.
        SetEnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE', EnvironmentVariable(
            'ROS_AUTOMATIC_DISCOVERY_RANGE', default_value='LOCALHOST')),
        DeclareLaunchArgument('case', default_value='case2',
                              description='case name under share/quad_ftc/config/cases'),
        DeclareLaunchArgument('controller', default_value='masmc',
                              description='nasmc, masmc or active_ftc (a file under config/)'),
        DeclareLaunchArgument('out', default_value='',
                              description='bag directory ("" = bags/flight_<time>)'),
        *nodes,
    ])
