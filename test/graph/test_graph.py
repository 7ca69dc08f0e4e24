"""Graph flights: the real executables in separate processes, an isolated domain each."""

import io
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import threading
import time

from conftest import offline_flight
import numpy as np
import pytest
from quad_ftc import __version__
from quad_ftc.analysis.bag_log import read_flight
from quad_ftc.analysis.progress import Progress
from quad_ftc.bag import open_bag, validate_bag
from quad_ftc.core.config.paths import config_dir
from quad_ftc.core.model.frames import odometry_to_state
from quad_ftc.core.model.vehicle import load_vehicle
from quad_ftc.core.score.metrics import scorecard
from quad_ftc.core.sim.build import make_plant
from quad_ftc.core.sim.scenario import load_case, load_flight, uses_network
from quad_ftc.graph.schedule import parse_runs
from quad_ftc.graph.topics import recorded_in
from quad_ftc.launcher import (claim_domain_id, default_flight_file, flight_fraction, FlightError,
                               FlightPlan, fly)
import yaml

pytestmark = pytest.mark.graph

HOVER_CASE = """
name: hover
duration_s: {duration}
reference:
  kind: roll_profile
  position_m: [0.0, 0.0, 1.0]
  roll_steps_deg: [[0.0, 0.0]]
initial_state: {{position_m: [0.0, 0.0, 1.0]}}
faults: []
"""


def _plan(tmp_path, case, controller='masmc', name='bag'):
    case_file = Path(case) if os.path.isabs(str(case)) else config_dir() / 'cases' / \
        f'{case}.yaml'
    return FlightPlan(case_file, config_dir() / f'{controller}.yaml', default_flight_file(),
                      tmp_path / name)


def _graph_card(bag, case_name, controller):
    flight = read_flight(bag)
    card = scorecard(flight.log, load_vehicle(), case_name, controller,
                     has_network=uses_network(controller))
    return flight, card


def _assert_same_card(graph, offline):
    for key, value in offline.items():
        if key != 'wall_time_s':
            assert graph[key] == value, key


def _expected_counts(case_name, ticks):
    """Count what the protocol publishes: per tick and per position tick."""
    every = 5   # 500 Hz attitude ticks / 100 Hz position loop
    per_position_tick = len(range(0, ticks, every))
    return {'/quad/state': ticks, '/quad/rotor_cmd': ticks,
            '/quad/rotor_effectiveness': ticks,
            '/quad/attitude_controller/internals': ticks,
            '/quad/attitude_setpoint': per_position_tick,
            '/quad/thrust_setpoint': per_position_tick,
            '/clock': per_position_tick,
            '/quad/plant_sim/status': 2}   # at t = 0 and at the last tick


# Case 1 in full (30 s, a rotor fault); case 3 cut to its first 12 s: take-off and the first
# waypoint step at 10 s, the position loop's whole path through the graph, without the 88 s
# more (and its faults) that took 1.5-2 minutes of a test run (test_report scores all four
# cases in full, every node in one process).
CUT_S = {'case1': None, 'case3': 12.0}


@pytest.mark.parametrize('name', ['case1', 'case3'])
def test_graph_flight_matches_the_offline_runner(tmp_path, domain_id, name):
    case = name
    if CUT_S[name]:
        cut = yaml.safe_load((config_dir() / 'cases' / f'{name}.yaml').read_text())
        cut['duration_s'] = CUT_S[name]
        cut['faults'] = [f for f in cut['faults'] if f['onset_s'] < CUT_S[name]]
        case = str(tmp_path / f'{name}_first_{CUT_S[name]:g}_s.yaml')
        Path(case).write_text(yaml.safe_dump(cut))
    fly(_plan(tmp_path, case), domain_id=domain_id, timeout_s=600)
    summary = validate_bag(tmp_path / 'bag')
    offline_log, offline_card = offline_flight(case, 'masmc')
    flight, card = _graph_card(tmp_path / 'bag', case, 'masmc')
    # Same core, same step order, same conversions: equal to far better than 1e-9.
    assert flight.log.state.shape == offline_log.state.shape
    assert np.max(np.abs(flight.log.state - offline_log.state)) <= 1e-9
    assert flight.log.equals(offline_log)   # in fact bit-identical
    _assert_same_card(card, offline_card)
    # Lossless: every message the protocol publishes is in the bag, once.
    for topic_name, count in _expected_counts(case, len(offline_log)).items():
        assert summary['topics'][topic_name] == count, topic_name
    # A status on every change of effectiveness and every simulated second.
    assert summary['topics']['/quad/fault_injector/status'] == _fault_statuses(
        load_case(case).faults, len(offline_log))
    assert set(summary['topics']) == {t.name for t in recorded_in('masmc')}
    # Lockstep: the plant says so, and that no tick went without its command.
    plant = _plant_statuses(tmp_path / 'bag')
    assert [(t, v['mode'], v['ticks'], v['late_ticks']) for t, v, _ in plant] == [
        (0, 'lockstep', '0', '0'),
        ((len(offline_log) - 1) * 2_000_000, 'lockstep', str(len(offline_log)), '0')]


class _Terminal(io.StringIO):
    def isatty(self):
        return True


@pytest.fixture(scope='module')
def nasmc_bag(tmp_path_factory):
    """Case 1 with NASMC through the graph, its progress bar on a terminal: (bag, bar text).

    Shared by the tests that only read this bag (swap by parameter file, provenance).
    """
    out = tmp_path_factory.mktemp('nasmc')
    terminal = _Terminal()
    bar = Progress(1.0, 'flying', stream=terminal, min_interval_s=0.0)
    domain, lock = claim_domain_id(20, 89)
    try:
        fly(_plan(out, 'case1', 'nasmc'), domain_id=domain, timeout_s=900, progress=bar)
    finally:
        lock.close()
    return out / 'bag', terminal.getvalue()


def test_controller_swap_by_parameter_file_gives_nasmc(nasmc_bag):
    bag, shown_text = nasmc_bag
    # The bar followed plant_sim's progress lines (one per tenth of the 15 000 ticks).
    log = Path(str(bag) + '.logs') / 'plant_sim.log'
    assert log.read_text().count('flight progress: ') == 9
    assert flight_fraction(log) == pytest.approx(0.9)
    shown = [int(f.split('] ')[1].split('%')[0]) for f in shown_text.split('\r') if '%' in f]
    assert shown == sorted(shown) and shown[-1] == 90 and len(set(shown)) >= 5, shown
    flight, card = _graph_card(bag, 'case1', 'nasmc')
    _, offline_card = offline_flight('case1', 'nasmc')
    _assert_same_card(card, offline_card)
    assert flight.controller_name == 'nasmc' and not np.any(flight.log.fault_estimate)
    with open_bag(bag) as reader:
        params = reader.custom_data['quad_ftc/parameters/attitude_controller']
    assert 'controller: nasmc' in params


def test_the_bag_carries_its_provenance(nasmc_bag):
    bag, _ = nasmc_bag
    case = config_dir() / 'cases' / 'case1.yaml'
    with open_bag(bag) as reader:
        custom = reader.custom_data
    assert custom['quad_ftc/case_yaml'] == case.read_text()
    assert custom['quad_ftc/case_file'] == str(case)
    assert custom['quad_ftc/package_version'] == __version__
    assert len(custom['quad_ftc/git_revision']) >= 7
    for node in ('plant_sim', 'fault_injector', 'position_controller', 'attitude_controller',
                 'recorder'):
        params = yaml.safe_load(custom[f'quad_ftc/parameters/{node}'])
        assert params['node'] == f'/{node}'
        assert params['parameters']['use_sim_time'] is False   # time is the stamp
    attitude = yaml.safe_load(custom['quad_ftc/parameters/attitude_controller'])['parameters']
    assert attitude['reaching_gain_beta'] == [50.0, 50.0, 50.0]
    assert attitude['controller'] == 'nasmc'


class ParameterClient:
    """Sets parameters of running nodes from this process, like ``ros2 param set``."""

    def __init__(self, *node_names, timeout_s=30.0):
        from rcl_interfaces.srv import SetParameters
        import rclpy
        self.context = rclpy.Context()
        # No rclpy signal handlers: they would take Ctrl-C (and the launcher's SIGTERM) away
        # from the test run for good.
        rclpy.init(context=self.context,
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.node = rclpy.create_node('test_param_client', context=self.context)
        self.clients = {}
        for name in node_names:
            client = self.node.create_client(SetParameters, f'/{name}/set_parameters')
            assert client.wait_for_service(timeout_sec=timeout_s), \
                f'/{name}/set_parameters not on the graph after {timeout_s:g} s'
            self.clients[name] = client

    def set_value(self, node_name, name, value, timeout_s=10.0):
        """Set ``name`` on ``node_name`` (typed as ``value`` is); return the result."""
        from rcl_interfaces.srv import SetParameters
        import rclpy
        from rclpy.parameter import Parameter
        request = SetParameters.Request(parameters=[Parameter(name, value=value)
                                                    .to_parameter_msg()])
        future = self.clients[node_name].call_async(request)
        executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        executor.add_node(self.node)
        executor.spin_until_future_complete(future, timeout_sec=timeout_s)
        executor.remove_node(self.node)
        assert future.done(), f'{node_name} set_parameters({name}) had no answer in ' \
                              f'{timeout_s:g} s'
        return future.result().results[0]

    def close(self):
        import rclpy
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _wait_for_log(path, text, timeout_s=60.0, process=None):
    """Poll a node's log until it contains ``text``; fail naming it and the log's end.

    With ``process`` (the node's Popen), fail at once if it exits first.
    """
    deadline = time.monotonic() + timeout_s
    while not path.exists() or text not in path.read_text():
        ended = process is not None and process.poll() is not None
        if ended or time.monotonic() > deadline:
            tail = path.read_text()[-1500:] if path.exists() else '(no log)'
            why = 'before it exited' if ended else f'in {timeout_s:g} s'
            raise AssertionError(f'{path.name} did not say {text!r} {why}; it ends:\n{tail}')
        time.sleep(0.05)


def _wait_for_exit(graph, name, timeout_s):
    """Wait until node ``name`` exits; fail naming it and its log's end."""
    try:
        return graph.processes[name].wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        raise AssertionError(f'{name} did not finish in {timeout_s:g} s; its log ends:\n'
                             f'{graph.log_tail(name, 10)}') from None


def test_runtime_sets_are_checked_recorded_scored_and_rerun(tmp_path, domain_id):
    """A live flight: bad sets refused (issue 10), a fault set at run time recorded and rerun.

    The fault takes effect from the next tick; the bag's /quad/parameter_changes names that
    tick, `quad-ftc score` lists it and `quad-ftc rerun` flies it again at that tick, to the
    bit (lockstep: same inputs, same flight).
    """
    import json

    from quad_ftc.analysis.bag_log import score_bag
    from quad_ftc.launcher import Graph, ros_environment
    case = tmp_path / 'hover.yaml'
    case.write_text(HOVER_CASE.format(duration=6.0))   # progress lines every 0.6 s
    graph = Graph(_plan(tmp_path, case), ros_environment(domain_id), tmp_path / 'logs')
    try:
        graph.start()
        client = ParameterClient('fault_injector', 'plant_sim', 'attitude_controller')
        try:
            # Under way (0.6 s flown), with 5.4 s left: the sets land while flying.
            _wait_for_log(tmp_path / 'logs' / 'plant_sim.log', 'flight progress: 300/3000')
            bad = client.set_value('fault_injector', 'rotor_2_loss', 1.5)
            no_clock = client.set_value('plant_sim', 'clock_every_ticks', 0)   # killed plant_sim
            no_speed = client.set_value('plant_sim', 'real_time_factor', 0.0)  # "> 0": inclusive
            no_switch = client.set_value('attitude_controller', 'controller', 'nasmc')
            good = client.set_value('fault_injector', 'rotor_2_loss', 0.3)
        finally:
            client.close()
        assert _wait_for_exit(graph, 'plant_sim', 120.0) == 0, graph.log_tail('plant_sim')
    finally:
        graph.stop_all()   # SIGINT: the recorder drains and closes the bag
    assert not bad.successful
    assert 'rotor_2_loss' in bad.reason or 'range' in bad.reason
    assert not no_clock.successful and 'clock_every_ticks' in no_clock.reason
    assert no_speed.reason == 'plant_sim: real_time_factor: must be > 0, got 0'
    assert not no_switch.successful and 'read-only' in no_switch.reason
    assert good.successful
    flight, _, card = score_bag(tmp_path / 'bag')
    assert flight.controller_name == 'masmc'
    eff = flight.log.effectiveness[:, 1]
    changes = np.nonzero(np.diff(eff))[0]
    assert len(changes) == 1, 'one switch from healthy to the injected loss'
    k = changes[0] + 1
    assert np.all(eff[:k] == 1.0) and np.all(eff[k:] == pytest.approx(0.7))
    assert 0.6 <= flight.log.t_s[k] < flight.log.t_s[-1] - 1.0   # injected while flying
    # The plant felt it from that tick on: rotor 2 (right) lost thrust, roll went positive.
    roll = flight.log.state[:, 3]
    assert np.max(np.abs(roll[:k])) < 1e-9 and np.max(roll[k:]) > 1e-3
    with open_bag(tmp_path / 'bag') as bag:
        statuses = [msg for _, _, msg in bag.decoded(topics=['/quad/fault_injector/status'])]
    assert any(s.status[1].level == 1 and 'loss' in s.status[1].message   # WARN
               for s in statuses)
    # The bag says what changed, where, from which tick, from what to what: only the
    # accepted set, stamped with the first tick that flew with it.
    assert card['parameter_changes'] == [{
        't_s': flight.log.t_s[k], 'stamp_ns': round(flight.log.t_s[k] * 1e9),
        'node': '/fault_injector', 'name': 'rotor_2_loss', 'old': 0.0, 'new': 0.3}]
    assert card['faults'][0]['onset_s'] <= flight.log.t_s[k]   # scored as the fault it was
    cli = [sys.executable, '-m', 'quad_ftc.cli']
    scored = subprocess.run(cli + ['score', str(tmp_path / 'bag')], capture_output=True,
                            text=True, timeout=120)
    assert scored.returncode == 0, scored.stderr
    assert f'runtime parameter change at {flight.log.t_s[k]:g} s: /fault_injector ' \
           'rotor_2_loss 0.0 -> 0.3' in scored.stdout
    # rerun flies the same fault at the same tick: the same flight, bit for bit.
    rerun = subprocess.run(cli + ['rerun', str(tmp_path / 'bag'), '--composed',
                                  '--out', str(tmp_path / 'rerun'), '--json'], capture_output=True,
                           text=True, timeout=600, env=ros_environment(domain_id))
    assert rerun.returncode == 0, rerun.stderr[-2000:]
    again = read_flight(tmp_path / 'rerun')
    assert again.log.equals(flight.log)
    rerun_card = json.loads(rerun.stdout)
    for key, value in json.loads(json.dumps(card, allow_nan=False)).items():
        if key not in ('wall_time_s', 'bag', 'bag_messages'):
            assert rerun_card[key] == value, key


def test_killing_a_controller_ends_the_flight_naming_it(tmp_path, domain_id):
    case = tmp_path / 'hover.yaml'
    case.write_text(HOVER_CASE.format(duration=60.0))   # progress lines every 6 s
    killed = []

    def kill_later(graph):
        def worker():
            _wait_for_log(graph.log_dir / 'plant_sim.log', 'flight progress: 3000/30000')
            os.kill(graph.processes['attitude_controller'].pid, signal.SIGKILL)
            killed.append(time.monotonic())
        threading.Thread(target=worker, daemon=True).start()

    with pytest.raises(FlightError, match=r'attitude_controller was killed by signal 9'):
        fly(_plan(tmp_path, case), domain_id=domain_id, timeout_s=120, on_start=kill_later)
    # Noticed at once (the launcher polls every 50 ms; then it stops the other nodes), not
    # at the end of the flight, 54 simulated seconds later (over 30 s of wall time).
    assert killed and time.monotonic() - killed[0] < 20.0
    flight = read_flight(tmp_path / 'bag')   # the partial bag is readable and scores
    # plant_sim logs tick 3000's progress as it integrates it, before its state (t = 6 s) goes
    # out: the controller may die first, so the bag holds up to 5.998 s at least.
    assert 6.0 - 0.002 <= flight.log.t_s[-1] < 60.0
    validate_bag(tmp_path / 'bag')


def _plant_statuses(bag):
    """Return [(t_ns, {key: value}, DiagnosticStatus)] of /quad/plant_sim/status, in order."""
    with open_bag(bag) as reader:
        return [(t_ns, {kv.key: kv.value for kv in msg.status[0].values}, msg.status[0])
                for _, t_ns, msg in reader.decoded(topics=['/quad/plant_sim/status'])]


def _late_ticks(statuses):
    """Return the set of late ticks the bag reports: the union of every status's runs."""
    late = set()
    for _, values, _ in statuses:
        for first, last in parse_runs(values.get('late_runs_ended', '')):
            run = set(range(first, last + 1))
            assert not run & late, f'run {first}-{last} reported twice'
            late |= run
    return late


def _recorded(bag, name, period_ns):
    """{tick: 12-state} of /quad/state or {tick: rotor thrusts} of /quad/rotor_cmd."""
    out = {}
    with open_bag(bag) as reader:
        for _, t_ns, msg in reader.decoded(topics=[name]):
            if name == '/quad/state':
                pose, twist = msg.pose.pose, msg.twist.twist
                out[t_ns // period_ns] = np.array(odometry_to_state((
                    pose.position.x, pose.position.y, pose.position.z, pose.orientation.x,
                    pose.orientation.y, pose.orientation.z, pose.orientation.w,
                    twist.linear.x, twist.linear.y, twist.linear.z, twist.angular.x,
                    twist.angular.y, twist.angular.z)))
            else:
                out[t_ns // period_ns] = tuple(msg.effort)
    return out


class Signals:
    """Signals sent by PID from a thread when plant_sim's log says so; stopped ones resumed.

    ``steps``: [(when, pid, signal)], ``when`` a text to wait for in the log, or a number of
    seconds after the previous signal (a stimulus of that length). ``times`` gets, per
    signal, (monotonic ns before, monotonic ns after) sending it: it took effect in between.
    """

    def __init__(self, log_path, steps, process=None):
        self.log_path, self.steps, self.process = log_path, steps, process
        self.times, self.stopped, self.error = [], set(), None
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        try:
            for when, pid, sig in self.steps:
                if isinstance(when, str):
                    _wait_for_log(self.log_path, when, timeout_s=120.0, process=self.process)
                else:
                    deadline = self.times[-1][1] + int(when * 1e9)
                    while time.monotonic_ns() < deadline:
                        time.sleep(0.005)
                before = time.monotonic_ns()
                os.kill(pid, sig)
                self.times.append((before, time.monotonic_ns()))
                if sig == signal.SIGSTOP:
                    self.stopped.add(pid)
                else:
                    self.stopped.discard(pid)
        except Exception as exc:   # noqa: B902 - reported by the test
            self.error = exc
        finally:
            for pid in self.stopped:
                os.kill(pid, signal.SIGCONT)


def test_free_running_holds_the_last_command_counts_late_ticks_and_keeps_wall_time(
        tmp_path, domain_id):
    # 3 s at 1x with a 5 deg roll step at 0.2 s (so the rotor commands change every tick).
    # The attitude controller is stopped (SIGSTOP) from progress line 300 to line 900, and
    # the plant itself for 0.3 s of wall time from line 1200. At 500 m: held and stale
    # commands may tumble the vehicle, and in 3 s not even full thrust downwards reaches the
    # ground (0.5 (g + 4 x 6 N / 0.65 kg) 3^2 = 210 m), which would end the flight early.
    case = tmp_path / 'roll.yaml'
    case.write_text(HOVER_CASE.format(duration=3.0).replace(
        '[[0.0, 0.0]]', '[[0.0, 0.0], [0.2, 5.0]]').replace('1.0]', '500.0]'))
    plan = _plan(tmp_path, case)
    plan.lockstep, plan.real_time_factor = False, 1.0
    period_ns, n_ticks = 2_000_000, 1500   # wall ns per tick at 1x, ticks
    plant_log = tmp_path / 'bag.logs' / 'plant_sim.log'
    signals = []

    def on_start(graph):
        controller = graph.processes['attitude_controller'].pid
        plant = graph.processes['plant_sim'].pid
        signals.append(Signals(plant_log, [
            ('flight progress: 300/1500', controller, signal.SIGSTOP),
            ('flight progress: 900/1500', controller, signal.SIGCONT),
            ('flight progress: 1200/1500', plant, signal.SIGSTOP),
            (0.3, plant, signal.SIGCONT)], graph.processes['plant_sim']))
        signals[0].thread.start()

    fly(plan, domain_id=domain_id, timeout_s=120, on_start=on_start)
    signals[0].thread.join(timeout=30.0)
    assert not signals[0].thread.is_alive(), 'the signal thread is still waiting'
    assert signals[0].error is None and len(signals[0].times) == 4, signals[0].error
    # Each signal took effect between the two times taken around it: the controller was
    # stopped at least from stop_c to cont_c, the plant from stop_p to cont_p.
    (_, stop_c), (cont_c, _), (_, stop_p), (cont_p, _) = signals[0].times
    log = plant_log.read_text()
    t0_ns = int(re.search(r'tick 0 at monotonic_ns=(\d+)', log).group(1))
    done = re.search(r'flight complete: 1500 ticks in ([\d.]+) s wall; free-running at 1x: '
                     r'(\d+) of 1500 ticks late .* in (\d+) runs, longest (\d+) from tick '
                     r'(\d+); effectiveness late on (\d+); the plant at most (\d+) ticks '
                     r'behind the wall clock \((\d+) states passed over', log)
    assert done, log[-2000:]
    wall_s, late_count, runs, _, _, _, behind, passed_over = (float(done.group(1)),
                                                              *map(int, done.groups()[1:]))
    # Wall time: never ahead of the wall clock, and caught up after its own stop.
    assert wall_s >= n_ticks * period_ns / 1e9
    assert wall_s <= n_ticks * period_ns / 1e9 + 5.0, 'the plant did not catch up'
    assert behind >= (cont_p - stop_p) // period_ns - 2
    # The bag says what the log says: every late tick once, in runs, at t = 0 and the end.
    statuses = _plant_statuses(tmp_path / 'bag')
    late = _late_ticks(statuses)
    first_t, first, _ = statuses[0]
    last_t, last, final = statuses[-1]
    assert first_t == 0 and first['late_ticks'] == '0' and first['mode'] == 'free-running'
    assert last_t == (n_ticks - 1) * period_ns and last['ticks'] == str(n_ticks)
    assert int(last['late_ticks']) == late_count == len(late)
    assert int(last['late_runs']) == runs and int(last['behind_max_ticks']) == behind
    assert int(last['unpublished_ticks']) == passed_over
    assert final.level == final.WARN and f'{late_count} of 1500 ticks late' in final.message
    # Integrated while the controller was stopped: tick j's state goes out no earlier than
    # t0 + j periods, so from j >= (stop - t0) / period on nobody answers it before SIGCONT,
    # and tick j is integrated (at t0 + (j + 1) periods, or later) without its command.
    controller_stopped = set(range((stop_c - t0_ns) // period_ns + 1,
                                   (cont_c - t0_ns) // period_ns))
    assert len(controller_stopped) >= 300 and controller_stopped <= late
    # The plant's own stop: the ticks it owed on SIGCONT are integrated back to back, late.
    owed = set(range((stop_p - t0_ns) // period_ns + 2, (cont_p - t0_ns) // period_ns))
    assert len(owed) >= 140 and owed <= late
    # What it held while the controller was stopped: one rotor command, the newest it had
    # (one from before the stop), on every one of those ticks. Re-integrating the recorded
    # state with it reproduces the recorded states (to the Odometry round trip's ~1e-15).
    # Up to 0.2 s before SIGCONT (the first command after it replaces the held one) and from
    # 0.2 s after the stop on (a command sent just before it may still be on its way, or
    # waiting in the plant's queue on a loaded machine).
    states, commands = (_recorded(tmp_path / 'bag', name, period_ns)
                        for name in ('/quad/state', '/quad/rotor_cmd'))
    # Every state went out and was recorded but those the plant passed over catching up.
    assert len(states) == n_ticks - int(last['unpublished_ticks'])
    assert int(last['unpublished_ticks']) >= len(owed) - 1
    ticks = [j for j in sorted(controller_stopped)[100:-100] if j in states]
    plant = make_plant(load_case(str(case)), load_vehicle(), load_flight())
    fits = []
    for held in [k for k in sorted(commands) if k < ticks[0]]:   # however far behind
        plant.state[:] = states[ticks[0]]
        for j in range(ticks[0], ticks[-1]):
            plant.step(commands[held], (1.0,) * 4, 2)
            if j + 1 in states and np.max(np.abs(plant.state - states[j + 1])) > 1e-9:
                break
        else:
            fits.append(held)
    assert len(fits) == 1, fits


def test_nodes_in_reverse_order_and_a_restarted_node_do_not_deadlock(tmp_path, domain_id):
    from quad_ftc.launcher import Graph, ros_environment
    case = tmp_path / 'hover.yaml'
    case.write_text(HOVER_CASE.format(duration=6.0))
    plan = _plan(tmp_path, case)
    plan.extra = {'plant_sim': ['-p', 'input_timeout_s:=1.0']}
    graph = Graph(plan, ros_environment(domain_id), tmp_path / 'logs')
    try:
        graph.start(list(reversed(plan.nodes())), one_at_a_time=True)   # the plant first
        _wait_for_log(tmp_path / 'logs' / 'plant_sim.log', 'flight progress: 300/3000')
        graph.processes['position_controller'].kill()
        graph.processes['position_controller'].wait()
        graph.start(['position_controller'])        # a fresh one picks the flight up
        assert _wait_for_exit(graph, 'plant_sim', 120.0) == 0, graph.log_tail('plant_sim')
    finally:
        graph.stop_all()
    log = (tmp_path / 'logs' / 'plant_sim.log').read_text()
    assert 'waiting for:' in log and 'flight complete: 3000 ticks' in log
    flight = read_flight(tmp_path / 'bag')
    assert len(flight.log) == 3000
    assert np.max(np.abs(flight.log.state[:, 2] - 1.0)) < 0.05


def test_a_recorder_started_long_before_the_other_nodes_still_records(tmp_path, domain_id):
    # The recorder waits for nodes that have not started, however late they come; only a
    # node that is up whose publisher stays unseen (a half-matched pair) makes it give up.
    # Here it gives such a node 2 s, and the others start 5 s after it.
    from quad_ftc.launcher import Graph, ros_environment
    case = tmp_path / 'hover.yaml'
    case.write_text(HOVER_CASE.format(duration=0.2))
    plan = _plan(tmp_path, case)
    plan.extra = {'recorder': ['-p', 'discovery_timeout_s:=2.0']}
    graph = Graph(plan, ros_environment(domain_id), tmp_path / 'logs')
    try:
        graph.start(['recorder'])
        # Logged 5 s after its start, while nothing else runs yet.
        _wait_for_log(tmp_path / 'logs' / 'recorder.log', 'waiting for: ')
        graph.start([name for name in plan.nodes() if name != 'recorder'])
        assert _wait_for_exit(graph, 'plant_sim', 120.0) == 0, graph.log_tail('plant_sim')
    finally:
        graph.stop_all()
    log = (tmp_path / 'logs' / 'recorder.log').read_text()
    assert graph.processes['recorder'].returncode == 0, log[-1500:]
    assert 'discovery incomplete' not in log and 'every publisher seen' in log
    assert validate_bag(tmp_path / 'bag')['topics']['/quad/state'] == 100


def _fault_statuses(schedule, ticks):
    """Count the fault statuses a flight publishes (latched state, docs/protocol.md).

    At t = 0, on a change of a rotor's level (healthy, partial, total loss), on the first
    tick after a change that went unreported (a ramp's end) and every simulated second.
    """
    def levels(eff):
        return [0 if e == 1.0 else (1 if e > 0.0 else 2) for e in eff]
    last, last_ns, statuses, unreported = None, None, 0, False
    for k in range(ticks):
        eff = schedule.effectiveness(k * 0.002)
        changed = eff != last
        unreported = unreported or changed
        if (last_ns is None or (last is not None and levels(eff) != levels(last))
                or (unreported and not changed) or k * 2_000_000 - last_ns >= 1_000_000_000):
            statuses, last_ns, unreported = statuses + 1, k * 2_000_000, False
        last = eff
    return statuses


# Each flight is a fresh discovery of every participant. Ten catch a restart that happens to
# one flight in ten with probability 1 - 0.9^10 = 0.65 (twenty: 0.88, for 35 s more of a
# suite that must stay under ten minutes).
REPEATED_FLIGHTS = 10


def test_repeated_flights_give_identical_bags_each_recorder_seeing_every_publisher(
        tmp_path, domain_id, monkeypatch):
    # 10 flights of 0.3 s, a fault ramping in on rotor 3 from 0.1 s to 0.2 s. Each bag must
    # decode identically (a bag is a set of timed streams: per topic, in log-time order; the
    # interleaving of the streams in the file is the scheduler's). And no recorder may need
    # replacing: the launcher starts a fresh one if a recorder never sees every publisher
    # (the Fast DDS half-matched pair); with every node started at once, 100 ms heartbeats
    # and faster announcements it never had to (docs/development.md). The kernels run as
    # plain Python (QUAD_FTC_NO_JIT): 150 ticks do not need numba, whose cache load would
    # be most of every node's start-up.
    monkeypatch.setenv('QUAD_FTC_NO_JIT', '1')
    case = tmp_path / 'ramp.yaml'
    case.write_text(HOVER_CASE.format(duration=0.3).replace(
        'faults: []', 'faults: [{rotor: 3, loss: 0.3, onset_s: 0.1, ramp_s: 0.1}]'))
    ticks = 150
    statuses = _fault_statuses(load_case(str(case)).faults, ticks)
    first, restarts = None, []
    for i in range(REPEATED_FLIGHTS):
        stats = {}
        fly(_plan(tmp_path, case, name=f'f{i}'), domain_id=domain_id, timeout_s=120,
            stats=stats)
        restarts.append(stats['recorder_restarts'])
        with open_bag(tmp_path / f'f{i}') as bag:
            decoded = sorted((topic, t, repr(msg)) for topic, t, msg in bag.decoded())
        if first is None:
            first = decoded
            # 4 per-tick topics, 3 per position tick, the fault statuses and the plant's
            # status at the first and the last tick.
            assert len(first) == 4 * ticks + 3 * (ticks // 5) + statuses + 2
        assert decoded == first, f'flight {i} differs from flight 0'
    assert sum(restarts) == 0, restarts
