"""``quad-ftc fly``: the node graph as separate processes, the bag, the scorecard.

Each node is started as its own process from the same executables ``ros2 run`` starts
(``<prefix>/lib/quad_ftc/NAME``). The launcher waits for plant_sim to finish the flight,
stops the others with SIGINT (the recorder last, so it drains), validates the bag and
scores it. If any node fails, it stops the rest and says which.
"""

from dataclasses import dataclass, field
import functools
import json
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import time

from quad_ftc.core.config.names import safe_name
from quad_ftc.core.config.parse import ConfigError, parse_yaml, quote
from quad_ftc.core.config.paths import config_dir
# The launcher's users take these from here (the environment module is their one home).
from quad_ftc.graph.environment import (claim_domain_id, flight_domain,  # noqa: F401
                                        ros_environment)
from quad_ftc.graph.own_session import die_with_parent
from quad_ftc.node_list import (EXIT_DISCOVERY_INCOMPLETE, EXIT_WRITE_FAILED, flight_nodes, NODES,
                                TOOLS, wiring)
from quad_ftc.recording import recording_failure, RecordingFailed

STOP_TIMEOUT_S = 10.0
# Recorders replaced when one never sees every publisher (EXIT_DISCOVERY_INCOMPLETE: it
# exits before the first tick, and plant_sim waits for a ready one).
RECORDER_RESTARTS = 3


class FlightError(Exception):
    """The flight failed; the message names the node."""


def executable(name):
    """Path of node executable ``name`` where ``ros2 run`` looks for it.

    ament's index first (a colcon install), then this Python environment's
    lib/quad_ftc/ (an editable or pip install, setup.cfg's script_dir).
    """
    candidates = []
    try:
        from ament_index_python.packages import get_package_prefix, PackageNotFoundError
        try:
            candidates.append(Path(get_package_prefix('quad_ftc')) / 'lib' / 'quad_ftc' / name)
        except (PackageNotFoundError, OSError):   # OSError: no AMENT_PREFIX_PATH at all
            pass
    except ImportError:
        pass
    candidates.append(Path(sys.prefix) / 'lib' / 'quad_ftc' / name)
    for path in candidates:
        if path.is_file() and os.access(path, os.X_OK):
            return [str(path)]
    # Last resort: the module itself (same code, not the installed script).
    module = {**NODES, **TOOLS}[name].split(':')[0]
    return [sys.executable, '-c', f'import sys; from {module} import main; sys.exit(main())']


@dataclass
class FlightPlan:
    """What to fly and where to record it."""

    case_file: Path
    controller_file: Path
    flight_file: Path
    out: Path
    vehicle_file: Path = None
    lockstep: bool = True
    real_time_factor: float = 1.0
    extra: dict = field(default_factory=dict)   # node -> ['-p', 'k:=v', ...]
    # node -> argv of a program run in its place (docs/protocol.md: a node of your own);
    # it gets the graph's environment, not the node's arguments.
    commands: dict = field(default_factory=dict)
    # The world flown in (a name under config/worlds/ or a path; None: ideal) and the
    # entropy of its noise (a tuple of ints; None: the case's seed).
    world: str = None
    entropy: tuple = None

    @functools.cached_property
    def law(self):
        """Return the attitude law the controller file names (which nodes and topics fly)."""
        from quad_ftc.core.sim.scenario import load_controller
        return load_controller(self.controller_file).law

    @functools.cached_property
    def in_world(self):
        """Tell whether this flight flies a world (core/sim/world_tick.flight_world).

        Not only a world that is not ideal: a case with a motor fault needs the rotor speeds
        in any world. A file that is not valid says False here: the nodes refuse it, each
        with its own one-line message, as for any flight.
        """
        try:
            return flight_in_world(self.case_file, self.flight_file, self.world)
        except ConfigError:
            return False

    def nodes(self):
        """Return the nodes of this flight, in start order (``node_list.flight_nodes``)."""
        return flight_nodes(self.law)

    def values(self):
        """Return this flight's values for node_list.wiring (its FLIGHT_VALUES)."""
        return {'case_file': self.case_file, 'vehicle_file': self.vehicle_file,
                'law': self.law, 'out': self.out, 'lockstep': self.lockstep,
                'real_time_factor': float(self.real_time_factor),
                'world': None if self.world is None else str(self.world),
                'world_entropy': [int(e) for e in self.entropy] if self.entropy else None,
                'world_topics': True if self.in_world else None}

    def arguments(self, name):
        """``--ros-args`` of node ``name``, from node_list.WIRING."""
        files, parameters = wiring(name, self.values())
        paths = {'flight': self.flight_file, 'controller': self.controller_file}
        sim_time = parameters.pop('use_sim_time')
        args = ['--ros-args', '-p', f'use_sim_time:={_ros_text(sim_time)}']
        for key in files:
            args += ['--params-file', str(paths[key])]
        for key, value in parameters.items():
            args += ['-p', f'{key}:={_ros_text(value)}']
        return args + list(self.extra.get(name, ()))


def flight_in_world(case_file, flight_file, world=None):
    """Tell whether a flight of ``case_file`` in ``world`` (None: ideal) flies a world.

    As plant_sim decides it (core/sim/world_tick.flight_world), so the recorder records the
    world's topics exactly when plant_sim publishes them. ConfigError names a bad file.
    """
    from quad_ftc.core.sim.scenario import load_case, load_flight
    from quad_ftc.core.sim.world import load_world
    from quad_ftc.core.sim.world_tick import flight_world
    return flight_world(load_world(str(world) if world else None), load_case(case_file),
                        load_flight(flight_file)) is not None


def _ros_text(value):
    """Write a value as ``-p NAME:=TEXT`` needs it (ROS reads TEXT as YAML).

    A string or path that YAML would read as something else is quoted: rcl reads
    ``out:=bags/run #2`` as ``bags/run`` (a comment), ``out:=123`` as an integer, so the
    recorder would write elsewhere than the launcher looks. ConfigError if no quoting
    reads back (a lone surrogate: not UTF-8).
    """
    if isinstance(value, bool):
        return 'true' if value else 'false'
    text = str(value)
    if not isinstance(value, (str, Path)) or _reads_back(text, text):
        return text
    # Single quotes keep every printable character; double quotes escape the rest.
    for quoted in ("'" + text.replace("'", "''") + "'", _double_quoted(text)):
        if _reads_back(quoted, text):
            return quoted
    raise ConfigError(f'{quote(text)}: cannot be given to a ROS 2 node as a parameter value')


def _double_quoted(text):
    """``text`` as a YAML double-quoted scalar: JSON's escapes, and DEL and C1 escaped too.

    (YAML allows neither raw; astral characters stay raw, not JSON's surrogate pairs.)
    """
    escaped = json.dumps(text, ensure_ascii=False)
    return ''.join(f'\\u{ord(c):04x}' if 0x7f <= ord(c) <= 0x9f else c for c in escaped)


def _reads_back(written, text):
    """Tell whether ROS reads ``written``, as a parameter value, as the string ``text``."""
    try:
        return parse_yaml(written, 'a parameter value') == text
    except ConfigError:
        return False


@dataclass(frozen=True)
class Host:
    """Where a node of a Graph runs, when not where the launcher does.

    ``env``: its environment (its own discovery range, ROS_STATIC_PEERS); ``prefix``: the
    command its executable is run with, e.g. ``('ip', 'netns', 'exec', 'NS')``, which must
    exec the node in place (as ``ip netns exec`` does), so the PID the Graph holds is the
    node's and every signal reaches it.
    """

    env: dict
    prefix: tuple = ()


class Graph:
    """The running node processes; ends them all, by PID, whatever happens.

    ``hosts`` ({node: Host}) runs some nodes elsewhere (test_hosts.py: two network
    namespaces); the rest run here, in ``env``.
    """

    def __init__(self, plan, env, log_dir, hosts=None):
        self.plan = plan
        self.env = env
        self.hosts = dict(hosts or {})
        self.log_dir = Path(log_dir)
        self.processes = {}
        self.before_stop = None   # called once the flight is over, before any stop

    def start(self, names=None, ready_timeout_s=60.0, one_at_a_time=False):
        """Start ``names`` (default: the flight's nodes), at once or one by one; wait for all.

        Start-up order does not matter: plant_sim waits until every node it needs is on the
        graph, and the recorder until it sees every publisher (for a node not started yet,
        however long it takes). At once, the flight's start-up is the slowest node's, not
        the sum of five (11-20 s under load here); 30 short flights started each way showed
        no discovery failure (docs/development.md, Fast DDS and start-up).
        """
        self.log_dir.mkdir(parents=True, exist_ok=True)
        names = self.plan.nodes() if names is None else names
        for name in names:
            self._spawn(name)
            if one_at_a_time:
                self._wait_ready(name, ready_timeout_s)
        for name in names:
            self._wait_ready(name, ready_timeout_s)

    def _spawn(self, name):
        host = self.hosts.get(name, Host(self.env))
        argv = (list(self.plan.commands[name]) if name in self.plan.commands
                else [*executable(name), *self.plan.arguments(name)])
        with open(self.log_dir / f'{name}.log', 'w') as log:
            self.processes[name] = subprocess.Popen(
                [*host.prefix, *argv], env=host.env,
                stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                start_new_session=True, preexec_fn=die_with_parent)

    def _wait_ready(self, name, timeout_s):
        """Wait for the node's 'ready' log line (the node's exit is the main loop's to report).

        A program run in a node's place is not waited for: plant_sim waits until it is on
        the graph.
        """
        if name in self.plan.commands:
            return
        log_path = self.log_dir / f'{name}.log'
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.processes[name].poll() is not None:
                return   # the main loop reports it
            if f'[{name}]: ready' in log_path.read_text():
                return
            time.sleep(0.02)
        raise FlightError(f'{name} did not say "ready" in {timeout_s:g} s; its log ends:\n'
                          f'{self.log_tail(name)}')

    def restart(self, name):
        """Start ``name`` again (its previous log is kept as NAME.log.N)."""
        log_path = self.log_dir / f'{name}.log'
        attempt = 1
        while (self.log_dir / f'{name}.log.{attempt}').exists():
            attempt += 1
        log_path.rename(self.log_dir / f'{name}.log.{attempt}')
        self.start([name])

    def poll(self):
        """{name: return code} of the processes that have ended."""
        return {n: p.returncode for n, p in self.processes.items() if p.poll() is not None}

    def stop(self, names, timeout_s=STOP_TIMEOUT_S):
        """SIGINT ``names``, then SIGKILL what is still up after ``timeout_s``."""
        live = [n for n in names if n in self.processes and self.processes[n].poll() is None]
        for name in live:
            self.processes[name].send_signal(signal.SIGINT)
        deadline = time.monotonic() + timeout_s
        for name in live:
            try:
                self.processes[name].wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                self.processes[name].kill()
                self.processes[name].wait()

    def stop_all(self):
        """Stop every node, the recorder last (it drains what is still in flight)."""
        self.stop([n for n in self.processes if n != 'recorder'])
        self.stop(['recorder'])

    def log_tail(self, name, lines=5):
        """Return the last lines of a node's log."""
        try:
            text = (self.log_dir / f'{name}.log').read_text().strip().splitlines()
        except OSError:
            return ''
        return '\n'.join(text[-lines:])


_PROGRESS_LINE = re.compile(rb'\[plant_sim\]: flight progress: (\d+)/(\d+) ticks')


def flight_fraction(log_path):
    """How far the flight is (0..1), from the last progress line in plant_sim's log."""
    try:
        with open(log_path, 'rb') as log:
            log.seek(max(0, os.fstat(log.fileno()).st_size - 4096))
            found = _PROGRESS_LINE.findall(log.read())
    except OSError:
        return 0.0
    if not found:
        return 0.0
    done, total = found[-1]
    return int(done) / max(int(total), 1)


def fly(plan, domain_id=None, timeout_s=None, on_start=None, progress=None, stats=None):
    """Fly ``plan`` through the graph; return the wall time [s]. Raises FlightError.

    ``progress`` (an analysis.progress.Progress of total 1) follows the flight; ``stats``, a
    dict, receives 'recorder_restarts' (recorders that never saw every publisher, replaced
    before the first tick).
    """
    with flight_domain(domain_id) as domain:
        graph = Graph(plan, ros_environment(domain), Path(str(plan.out) + '.logs'))
        return fly_graph(graph, timeout_s, on_start, progress, stats)


def fly_graph(graph, timeout_s=None, on_start=None, progress=None, stats=None):
    """Fly ``graph`` (a Graph not started yet) as ``fly`` does; return the wall time [s]."""
    start = time.monotonic()
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        graph.start()
        if on_start:
            on_start(graph)
        restarts = 0
        if stats is not None:
            stats['recorder_restarts'] = 0
        while True:
            ended = graph.poll()
            if 'plant_sim' in ended and ended['plant_sim'] == 0:
                break
            if ended.get('recorder') == EXIT_DISCOVERY_INCOMPLETE and \
                    restarts < RECORDER_RESTARTS:
                restarts += 1   # before any tick: plant_sim waits for a ready recorder
                if stats is not None:
                    stats['recorder_restarts'] = restarts
                graph.restart('recorder')
                continue
            _raise_if_recording_failed(graph)
            if ended:
                name, rc = next(iter(ended.items()))
                how = (f'was killed by signal {-rc}' if rc < 0 else f'exited with status {rc}')
                raise FlightError(f'{name} {how} {time.monotonic() - start:.1f} s into the '
                                  f'flight; its log ({graph.log_dir / (name + ".log")}) ends:\n'
                                  f'{graph.log_tail(name)}')
            if timeout_s and time.monotonic() - start > timeout_s:
                raise FlightError(f'the flight did not finish in {timeout_s:g} s (plant_sim '
                                  f'log: {graph.log_tail("plant_sim", 2)})')
            if progress is not None and progress.enabled:
                progress.update(flight_fraction(graph.log_dir / 'plant_sim.log'))
            time.sleep(0.05)
        wall_s = time.monotonic() - start
    finally:
        if graph.before_stop:
            graph.before_stop()
        graph.stop_all()
        signal.signal(signal.SIGTERM, previous)
    _raise_if_recording_failed(graph)   # closing the bag can fail too
    return wall_s


def _raise_if_recording_failed(graph):
    """Raise RecordingFailed with the recorder's one line if it could not write the bag."""
    recorder = graph.processes.get('recorder')
    if recorder is not None and recorder.poll() == EXIT_WRITE_FAILED:
        try:
            text = (graph.log_dir / 'recorder.log').read_text(errors='replace')
        except OSError:
            text = ''
        raise RecordingFailed(recording_failure(text) or 'recording failed: the recorder '
                              f'could not write {graph.plan.out} (see its log)')


def _raise_interrupt(signum, _frame):
    """SIGTERM ends the flight like Ctrl-C: the nodes are stopped, the bag closed."""
    raise KeyboardInterrupt(f'signal {signum}')


def default_out(case_name, controller_name):
    """bags/<case>_<controller>_<wall time> (bags/ of the working directory).

    Both names come from files (a case's ``name``, a recorded bag's): each must be a name,
    not a path (core/config/names.py), so the bag stays inside bags/. ConfigError if not.
    """
    stamp = time.strftime('%Y%m%d_%H%M%S')
    case_name = safe_name(case_name, 'the case name (bags/CASE_LAW_TIME)')
    controller_name = safe_name(controller_name, 'the controller name (bags/CASE_LAW_TIME)')
    return Path('bags') / f'{case_name}_{controller_name}_{stamp}'


def default_flight_file():
    """config/flight.yaml."""
    return config_dir() / 'flight.yaml'
