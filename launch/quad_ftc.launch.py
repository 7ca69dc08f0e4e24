"""Launch the quad_ftc graph with a full ROS 2 install (``ros2 launch``).

    ros2 launch quad_ftc quad_ftc.launch.py case:=case2 controller:=masmc out:=bags/run1
    ros2 launch quad_ftc quad_ftc.launch.py case:=case2 world:=px4_sitl seed:=1 out:=bags/w1

Which nodes fly, and each node's parameter files and parameters, come from
quad_ftc.node_list (FLIGHT_VALUES, WIRING), the table ``quad-ftc fly`` builds its command
lines from. The flight ends as ``quad-ftc fly`` ends one (FlightEnd): when plant_sim exits,
the other nodes are stopped with SIGINT, then the recorder once they are gone (it drains
what is still in flight), then the launch ends by itself. Only the launch imports below
cannot run on a pip-wheel install; there, ``quad-ftc fly`` starts the same executables.
"""

import os
import shlex
import sys
from typing import List

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import (DeclareLaunchArgument, EmitEvent, RegisterEventHandler,
                            SetEnvironmentVariable)
from launch.conditions import IfCondition
from launch.event_handlers import OnProcessExit, OnShutdown
from launch.events import matches_action, Shutdown
from launch.events.process import ShutdownProcess
from launch.substitution import Substitution
from launch.substitutions import (EnvironmentVariable, LaunchConfiguration,
                                  PathJoinSubstitution, PythonExpression)
from launch.utilities import normalize_to_list_of_substitutions, perform_substitutions
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from quad_ftc.graph.environment import DEFAULT_DISCOVERY_RANGE, fastdds_variables
from quad_ftc.launcher import flight_in_world, RECORDER_RESTARTS, STOP_TIMEOUT_S
from quad_ftc.node_list import CONTROLLER_NODES, EXIT_DISCOVERY_INCOMPLETE, NODES, wiring

# Launch arguments: name -> (default, description). Each feeds one of node_list's
# FLIGHT_VALUES (below); strings stay strings (ParameterValue), so out:='' works.
ARGUMENTS = {
    'case': ('case2', 'case name under share/quad_ftc/config/cases'),
    'controller': ('masmc', 'nasmc, masmc or active_ftc (a file under config/)'),
    'out': ('', 'bag directory ("" = bags/flight_<time>)'),
    'vehicle_file': ('', 'vehicle parameter YAML ("" = config/vehicle.yaml)'),
    'lockstep': ('true', 'true: lockstep; false: free-running'),
    'real_time_factor': ('1.0', 'free-running speed, simulated seconds per wall second'),
    'world': ('ideal', 'world name under config/worlds (ideal, px4_sitl, harsh) or a YAML path'),
    'seed': ('', 'seed of the world\'s noise and gusts ("" = the case\'s seed)'),
}
RECORDER = 'recorder'
# The recorder runs in a session of its own (graph/own_session.py): a terminal's Ctrl-C,
# sent to launch's whole process group, does not reach it; FlightEnd stops it last.
OWN_SESSION = f'{shlex.quote(sys.executable)} -m quad_ftc.graph.own_session '


class FlightWorld(Substitution):
    """A world value the arguments give only with the case's file: found as the launch runs.

    ``entropy``: plant_sim's world_entropy, [seed], or [the case's seed] without one (what
    plant_sim takes for an empty one; a launch parameter cannot be left out). ``topics``:
    whether the flight flies a world (launcher.flight_in_world: a world that is not ideal,
    or a motor fault in any), so the recorder records the world's topics.
    """

    def __init__(self, what, case_file, flight_file):
        super().__init__()
        self.what = what
        self.case_file = normalize_to_list_of_substitutions(case_file)
        self.flight_file = flight_file

    def describe(self):
        """Name it in launch's messages."""
        return f'FlightWorld({self.what})'

    def perform(self, context):
        """Return the value as parameter text: '[1]', 'true'."""
        from quad_ftc.core.sim.scenario import load_case
        case_file = perform_substitutions(context, self.case_file)
        if self.what == 'entropy':
            seed = perform_substitutions(context, [LaunchConfiguration('seed')]).strip()
            return f'[{seed or load_case(case_file).seed}]'
        world = perform_substitutions(context, [LaunchConfiguration('world')])
        return 'true' if flight_in_world(case_file, self.flight_file, world) else 'false'


def flight_values(config):
    """Return node_list.FLIGHT_VALUES as substitutions of the launch arguments above."""
    def text(name):
        return ParameterValue(LaunchConfiguration(name), value_type=str)

    # Text or substitutions only inside PathJoinSubstitution (a nested list is refused by
    # launch): the suffix is appended to the joined path.
    case_file = [PathJoinSubstitution([config, 'cases', LaunchConfiguration('case')]), '.yaml']
    flight_file = os.path.join(config, 'flight.yaml')
    return {'case_file': ParameterValue(case_file, value_type=str),
            'vehicle_file': text('vehicle_file'),
            'law': text('controller'),
            'out': text('out'),
            'lockstep': ParameterValue(LaunchConfiguration('lockstep'), value_type=bool),
            'real_time_factor': ParameterValue(LaunchConfiguration('real_time_factor'),
                                               value_type=float),
            'world': text('world'),
            'world_entropy': ParameterValue(FlightWorld('entropy', case_file, flight_file),
                                            value_type=List[int]),
            'world_topics': ParameterValue(FlightWorld('topics', case_file, flight_file),
                                           value_type=bool)}


def flies_with(name):
    """Start a node of node_list.CONTROLLER_NODES only with its controllers."""
    if name not in CONTROLLER_NODES:
        return None
    controller = LaunchConfiguration('controller')
    tokens = []
    for law in CONTROLLER_NODES[name]:   # "'active_ftc' == '<controller>' or ... False"
        tokens += [f"'{law}' == '", controller, "' or "]
    return IfCondition(PythonExpression(tokens + ['False']))


class FlightFailed(RuntimeError):
    """A node ended before the flight did.

    Raised once every node is gone, so that ``ros2 launch`` exits 1 and names the node
    ("Caught exception in launch").
    """


def _ended(node):
    """Tell whether ``node`` (an ExecuteProcess) has exited, or will never run."""
    future = node.get_asyncio_future()   # None: not executed (its condition was false)
    return future is None or future.done()


class FlightEnd:
    """How a launched flight ends: as ``quad-ftc fly`` ends one (launcher.fly_graph).

    plant_sim exiting 0 is the end of the flight: every other node gets SIGINT (launch's
    ShutdownProcess: SIGTERM after STOP_TIMEOUT_S, then SIGKILL), and once all of them have
    exited, the recorder, which then drains what is still in flight and closes the bag;
    once it has exited, the launch shuts down. Any node exiting first (a failure), or the
    launch shutting down (Ctrl-C), starts the same sequence.
    """

    def __init__(self, make_recorder=None):
        self.nodes = {}            # name -> Node, in start order
        self.make_recorder = make_recorder   # () -> a fresh recorder Node, for a restart
        self.recorder_restarts = 0
        self.stopping = False
        self.recorder_asked = False
        self.over = False
        self.failures = []         # 'NAME exited with status N' of nodes that ended early

    def others(self):
        """Return the flight's nodes but the recorder."""
        return [node for name, node in self.nodes.items() if name != RECORDER]

    def others_ended(self):
        """Tell whether every node but the recorder has exited (or never ran)."""
        return all(_ended(node) for node in self.others())

    def handlers(self):
        """Return the event handlers that run the sequence (before the nodes start)."""
        return [self._on_exit(name, node) for name, node in self.nodes.items()] + [
            RegisterEventHandler(OnShutdown(on_shutdown=self._shutdown))]

    def _on_exit(self, name, node):
        return RegisterEventHandler(OnProcessExit(
            target_action=node, on_exit=lambda event, context: self._exited(name, event)))

    def _exited(self, name, event):
        if name == RECORDER and event.returncode == EXIT_DISCOVERY_INCOMPLETE and \
                not self.stopping and self.make_recorder and \
                self.recorder_restarts < RECORDER_RESTARTS:
            # Before any tick (plant_sim waits for a ready recorder): a fresh one, as
            # quad-ftc fly starts.
            self.recorder_restarts += 1
            self.nodes[RECORDER] = self.make_recorder()
            return [self._on_exit(RECORDER, self.nodes[RECORDER]), self.nodes[RECORDER]]
        if not self.stopping:
            if name != 'plant_sim' or event.returncode != 0:
                self.failures.append(f'{name} exited with status {event.returncode} before '
                                     'the end of the flight')
            self.stopping = True
            return [EmitEvent(event=ShutdownProcess(process_matcher=matches_action(node)))
                    for node in self.others() if not _ended(node)] + self._next()
        return self._next()

    def _shutdown(self, event, context):
        # launch stops every node but the recorder itself (Ctrl-C: the terminal signalled
        # them, or launch does when it has no terminal); RecorderNode waits for the rest.
        self.stopping = True
        return self._next()

    def _next(self):
        if not self.others_ended():
            return []
        recorder = self.nodes.get(RECORDER)
        if recorder is not None and not _ended(recorder):
            if self.recorder_asked:
                return []
            self.recorder_asked = True
            return [EmitEvent(event=ShutdownProcess(process_matcher=matches_action(recorder)))]
        if self.over:
            return []
        self.over = True
        if self.failures:
            raise FlightFailed('the flight failed: ' + '; '.join(self.failures))
        return [EmitEvent(event=Shutdown(reason='the flight is over'))]


class RecorderNode(Node):
    """The recorder: however the launch ends, it is stopped after every other node.

    launch's own shutdown (Ctrl-C) would signal it with the rest, and the bag would close
    while the others still publish (a mid-flight cut lost the last 1.3 s). Until the other
    nodes have exited, its shutdown waits; FlightEnd asks again once they have.
    """

    def __init__(self, flight_end, **options):
        super().__init__(**options)
        self._flight_end = flight_end

    def _shutdown_process(self, context, *, send_sigint):
        if not self._flight_end.others_ended():
            return None
        # SIGINT always: in its own session, no terminal's Ctrl-C has reached it.
        return super()._shutdown_process(context, send_sigint=True)


def node_parameters(config):
    """Return {node: its ``parameters``}: its files, then its values (node_list.wiring)."""
    files = {'flight': os.path.join(config, 'flight.yaml'),
             'controller': [PathJoinSubstitution([config, LaunchConfiguration('controller')]),
                            '.yaml']}
    values = flight_values(config)
    parameters = {}
    for name in NODES:
        file_keys, values_of = wiring(name, values)
        parameters[name] = [files[key] for key in file_keys] + [values_of]
    return parameters


def generate_launch_description():
    """Every node of quad_ftc.node_list, wired and stopped as ``quad-ftc fly`` does."""
    config = os.path.join(get_package_share_directory('quad_ftc'), 'config')
    parameters = node_parameters(config)

    def options(name):
        # exec_name: launch's label for the process (the recorder's command is python's).
        return {'package': 'quad_ftc', 'executable': name, 'name': name, 'exec_name': name,
                'output': 'screen', 'condition': flies_with(name),
                'sigterm_timeout': str(STOP_TIMEOUT_S), 'parameters': parameters[name]}

    end = FlightEnd(lambda: RecorderNode(end, prefix=[
        OWN_SESSION, LaunchConfiguration('launch-prefix', default='')], **options(RECORDER)))
    for name in NODES:
        end.nodes[name] = end.make_recorder() if name == RECORDER else Node(**options(name))
    # The environment of quad-ftc fly (graph/environment.py): this host unless the user's
    # environment says otherwise, and the project's Fast DDS profile for that range.
    environment = {'ROS_AUTOMATIC_DISCOVERY_RANGE': DEFAULT_DISCOVERY_RANGE, **os.environ}
    return LaunchDescription([
        SetEnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE', EnvironmentVariable(
            'ROS_AUTOMATIC_DISCOVERY_RANGE', default_value=DEFAULT_DISCOVERY_RANGE)),
        *(SetEnvironmentVariable(key, value)
          for key, value in fastdds_variables(environment, config).items()),
        *(DeclareLaunchArgument(name, default_value=default, description=description)
          for name, (default, description) in ARGUMENTS.items()),
        *end.handlers(),
        *end.nodes.values(),
    ])
