"""The one list of executables and how a flight wires them.

setup.py, the launcher and the launch file read it. Kept free of imports so setup.py can
read it before any dependency is installed.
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

# Nodes that run on simulation time: none. Every node of the loop takes its time from the
# stamps (docs/protocol.md), and a use_sim_time node takes each /clock (every fifth tick) in
# a callback of its own that nothing in it uses. Measured, case 3 composed, three rounds
# alternated in the same minutes: 162-173 us of CPU a tick with none on sim time, 179-182 us
# with the five. A node or tool of yours that needs a ROS clock sets use_sim_time itself.
SIM_TIME_NODES = ()

# How a flight wires each node: the parameter files it is given (``--params-file``, in this
# order, after the flight file every node gets) and the parameters the flight sets, each
# from a value of the flight (a key of FLIGHT_VALUES) or a constant. ``quad-ftc fly``,
# ``--composed`` and the launch file all build their arguments from this table.
FLIGHT_FILE = 'flight'        # config/flight.yaml or --flight: every node reads it
WIRING = {
    'recorder': {'files': (), 'parameters': {'controller': 'law', 'out': 'out',
                                             'world_topics': 'world_topics'}},
    'fault_injector': {'files': (), 'parameters': {'case': 'case_file'}},
    'fault_detector': {'files': ('controller',),
                       'parameters': {'case': 'case_file', 'vehicle_file': 'vehicle_file',
                                      'world': 'world'}},
    'attitude_controller': {'files': ('controller',),
                            'parameters': {'vehicle_file': 'vehicle_file'}},
    'position_controller': {'files': (),
                            'parameters': {'case': 'case_file', 'vehicle_file': 'vehicle_file'}},
    'plant_sim': {'files': (),
                  'parameters': {'case': 'case_file', 'vehicle_file': 'vehicle_file',
                                 'controller': 'law', 'wait_for_recorder': True,
                                 'lockstep': 'lockstep',
                                 'real_time_factor': 'real_time_factor',
                                 'world': 'world', 'world_entropy': 'world_entropy'}},
}
# The values of a flight the table refers to: name -> what it is. A value the flight leaves
# unset (None: no --vehicle) is not passed, so the node keeps its default.
FLIGHT_VALUES = {
    'case_file': 'the case file (config/cases/NAME.yaml or a path)',
    'vehicle_file': 'the vehicle file (unset: config/vehicle.yaml)',
    'law': 'the attitude law the controller file names (nasmc, masmc, nasmc_robust, '
           'masmc_robust, active_ftc)',
    'out': 'the bag directory',
    'lockstep': 'true: lockstep; false: free-running',
    'real_time_factor': 'free-running speed (simulated seconds per wall second)',
    'world': 'the world file (config/worlds/NAME.yaml or a path; unset: ideal)',
    'world_entropy': "the entropy of the world's noise, a list of whole numbers (unset: the "
                     "case's seed)",
    'world_topics': 'true in a world flight (the recorder records its topics; unset: ideal)',
}

# Exit statuses of the node executables (beside 0 and the signals).
EXIT_CONFIG_ERROR = 2            # a bad parameter file or value: one line names it
EXIT_WRITE_FAILED = 74           # the recorder could not write the bag (EX_IOERR): one line
EXIT_DISCOVERY_INCOMPLETE = 75   # the recorder never saw every publisher: start a fresh one


def flight_nodes(controller):
    """Return the nodes of a flight whose attitude law is ``controller``, in start order."""
    return tuple(name for name in NODES
                 if name not in CONTROLLER_NODES or controller in CONTROLLER_NODES[name])


def wiring(name, values):
    """Return (parameter file keys, {parameter: value}) of node ``name`` in a flight.

    ``values`` maps FLIGHT_VALUES keys to this flight's values (anything: strings, paths,
    launch substitutions); a parameter whose value is None is left out. The files are keys
    of the files the caller holds: FLIGHT_FILE first, then the node's own.
    """
    row = WIRING[name]
    parameters = {'use_sim_time': name in SIM_TIME_NODES}
    for parameter, source in row['parameters'].items():
        value = values[source] if isinstance(source, str) else source
        if value is not None:
            parameters[parameter] = value
    return (FLIGHT_FILE, *row['files']), parameters
