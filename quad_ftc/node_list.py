"""The one list of executables: setup.py, the launcher and the launch file read it.

Kept free of imports so setup.py can read it before any dependency is installed.
"""

# Console scripts that are not ROS nodes: name -> 'module:function'.
CONSOLE_SCRIPTS = {
    'quad-ftc': 'quad_ftc.cli:main',
}

# ROS 2 node executables (`ros2 run quad_ftc NAME`), in the order the launcher starts them:
# the recorder first, so it sees every message; the plant last (it waits for the rest).
NODES = {
    'recorder': 'quad_ftc.nodes.recorder:main',
    'fault_injector': 'quad_ftc.nodes.fault_injector:main',
    'fault_detector': 'quad_ftc.nodes.fault_detector:main',
    'attitude_controller': 'quad_ftc.nodes.attitude_controller:main',
    'position_controller': 'quad_ftc.nodes.position_controller:main',
    'plant_sim': 'quad_ftc.nodes.plant_sim:main',
}

# ROS 2 node executables that are tools, not part of a flight: installed like the nodes
# (`ros2 run quad_ftc NAME`), never started by `quad-ftc fly` or the launch file.
TOOLS = {
    'bag_replay': 'quad_ftc.nodes.bag_replay:main',
}

# Nodes that fly only with some attitude controllers: name -> those controllers.
CONTROLLER_NODES = {
    'fault_detector': ('active_ftc',),
}

# Nodes that run on simulation time (every node but the clock source).
SIM_TIME_NODES = ('recorder', 'fault_injector', 'fault_detector', 'attitude_controller',
                  'position_controller')


def flight_nodes(controller):
    """Return the nodes of a flight whose attitude law is ``controller``, in start order."""
    return tuple(name for name in NODES
                 if name not in CONTROLLER_NODES or controller in CONTROLLER_NODES[name])
