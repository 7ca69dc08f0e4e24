"""Graph flights: the real executables in separate processes, an isolated domain each."""

import io
import os
from pathlib import Path
import signal
import threading
import time

from conftest import offline_flight
import numpy as np
import pytest
from quad_ftc import __version__
from quad_ftc.analysis.bag_log import read_flight
from quad_ftc.analysis.progress import Progress
from quad_ftc.bag import open_bag, validate_bag
from quad_ftc.core.metrics import scorecard
from quad_ftc.core.paths import config_dir
from quad_ftc.core.scenario import load_case
from quad_ftc.core.vehicle import load_vehicle
from quad_ftc.graph.topics import recorded_in
from quad_ftc.launcher import (default_flight_file, flight_fraction, FlightError, FlightPlan,
                               fly)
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
                     has_network=controller == 'masmc')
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
            '/clock': per_position_tick}


@pytest.mark.parametrize('case', ['case1', 'case3'])
def test_graph_flight_matches_the_offline_runner(tmp_path, domain_id, case):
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
    for name, count in _expected_counts(case, len(offline_log)).items():
        assert summary['topics'][name] == count, name
    # A status on every change of effectiveness and every simulated second.
    schedule, last, last_ns, statuses = load_case(case).faults, None, None, 0
    for k in range(len(offline_log)):
        eff = schedule.effectiveness(k * 0.002)
        if eff != last or last_ns is None or k * 2_000_000 - last_ns >= 1_000_000_000:
            statuses, last_ns = statuses + 1, k * 2_000_000
        last = eff
    assert summary['topics']['/quad/fault_injector/status'] == statuses
    assert set(summary['topics']) == {t.name for t in recorded_in('masmc')}


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_controller_swap_by_parameter_file_gives_nasmc(tmp_path, domain_id):
    terminal = _Terminal()
    bar = Progress(1.0, 'flying', stream=terminal, min_interval_s=0.0)
    fly(_plan(tmp_path, 'case1', 'nasmc'), domain_id=domain_id, timeout_s=300, progress=bar)
    # The bar followed plant_sim's progress lines (one per tenth of the 15 000 ticks).
    log = Path(str(tmp_path / 'bag') + '.logs') / 'plant_sim.log'
    assert log.read_text().count('flight progress: ') == 9
    assert flight_fraction(log) == pytest.approx(0.9)
    shown = [int(f.split('] ')[1].split('%')[0]) for f in terminal.getvalue().split('\r')
             if '%' in f]
    assert shown == sorted(shown) and shown[-1] == 90 and len(set(shown)) >= 5, shown
    flight, card = _graph_card(tmp_path / 'bag', 'case1', 'nasmc')
    _, offline_card = offline_flight('case1', 'nasmc')
    _assert_same_card(card, offline_card)
    assert flight.controller_name == 'nasmc' and not np.any(flight.log.fault_estimate)
    with open_bag(tmp_path / 'bag') as bag:
        params = bag.custom_data['quad_ftc/parameters/attitude_controller']
    assert 'controller: nasmc' in params


def test_two_graph_flights_give_identical_decoded_bags(tmp_path, domain_id):
    case = tmp_path / 'hover.yaml'
    case.write_text(HOVER_CASE.format(duration=2.0).replace(
        'faults: []', 'faults: [{rotor: 3, loss: 0.3, onset_s: 0.5, ramp_s: 0.4}]'))
    decoded = []
    for name in ('a', 'b'):
        fly(_plan(tmp_path, case, name=name), domain_id=domain_id, timeout_s=120)
        with open_bag(tmp_path / name) as bag:
            # Per topic, in log-time order: a bag is a set of timed streams (the order of
            # the streams' interleaving in the file is the scheduler's).
            decoded.append(sorted((topic, t, repr(msg)) for topic, t, msg in bag.decoded()))
    # 1000 ticks: 4 per-tick topics, 3 per position tick (200), and a status at t = 0, on
    # each of the ramp's 200 ticks and one simulated second after the last of them.
    assert len(decoded[0]) == 4 * 1000 + 3 * 200 + 202
    assert decoded[0] == decoded[1]


class ParameterClient:
    """Sets parameters of a running node from this process, like ``ros2 param set``."""

    def __init__(self, node_name, timeout_s=30.0):
        import rclpy
        from rcl_interfaces.srv import SetParameters
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('test_param_client', context=self.context)
        self.client = self.node.create_client(SetParameters, f'/{node_name}/set_parameters')
        assert self.client.wait_for_service(timeout_sec=timeout_s), 'no parameter service'

    def set_double(self, name, value, timeout_s=10.0):
        import rclpy
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import SetParameters
        request = SetParameters.Request(parameters=[Parameter(name=name, value=ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE, double_value=value))])
        future = self.client.call_async(request)
        executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        executor.add_node(self.node)
        executor.spin_until_future_complete(future, timeout_sec=timeout_s)
        executor.remove_node(self.node)
        return future.result().results[0]

    def close(self):
        import rclpy
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _wait_for_log(path, text, timeout_s=60.0):
    deadline = time.monotonic() + timeout_s
    while text not in path.read_text():
        assert time.monotonic() < deadline, f'{path.name} never said {text!r}'
        time.sleep(0.05)


def test_runtime_fault_injection_takes_effect_next_tick_and_is_recorded(tmp_path, domain_id):
    from quad_ftc.launcher import Graph, ros_environment
    case = tmp_path / 'hover.yaml'
    case.write_text(HOVER_CASE.format(duration=120.0))   # longer than the test: no race
    graph = Graph(_plan(tmp_path, case), ros_environment(domain_id), tmp_path / 'logs')
    try:
        graph.start()
        client = ParameterClient('fault_injector')
        try:
            _wait_for_log(tmp_path / 'logs' / 'plant_sim.log', 'starting the flight')
            time.sleep(0.5)   # the flight is under way
            bad = client.set_double('rotor_2_loss', 1.5)
            good = client.set_double('rotor_2_loss', 0.3)
        finally:
            client.close()
        time.sleep(1.0)   # let the fault act for a while
        assert graph.processes['plant_sim'].poll() is None, 'still flying when injected'
    finally:
        graph.stop_all()   # SIGINT: the recorder drains and closes the bag
    assert not bad.successful
    assert 'rotor_2_loss' in bad.reason or 'range' in bad.reason
    assert good.successful
    flight = read_flight(tmp_path / 'bag')
    eff = flight.log.effectiveness[:, 1]
    changes = np.nonzero(np.diff(eff))[0]
    assert len(changes) == 1, 'one switch from healthy to the injected loss'
    k = changes[0] + 1
    assert np.all(eff[:k] == 1.0) and np.all(eff[k:] == pytest.approx(0.7))
    assert 0.0 < flight.log.t_s[k] < flight.log.t_s[-1]   # injected while flying
    # The plant felt it from that tick on: rotor 2 (right) lost thrust, roll went positive.
    roll = flight.log.state[:, 3]
    assert np.max(np.abs(roll[:k])) < 1e-9 and np.max(roll[k:]) > 1e-3
    with open_bag(tmp_path / 'bag') as bag:
        statuses = [msg for _, _, msg in bag.decoded(topics=['/quad/fault_injector/status'])]
    assert any(s.status[1].level == 1 and 'loss' in s.status[1].message   # WARN
               for s in statuses)


def test_killing_a_controller_ends_the_flight_naming_it(tmp_path, domain_id):
    case = tmp_path / 'hover.yaml'
    case.write_text(HOVER_CASE.format(duration=120.0))

    def kill_later(graph):
        def worker():
            _wait_for_log(graph.log_dir / 'plant_sim.log', 'starting the flight')
            time.sleep(2.0)
            os.kill(graph.processes['attitude_controller'].pid, signal.SIGKILL)
        threading.Thread(target=worker, daemon=True).start()

    start = time.monotonic()
    with pytest.raises(FlightError, match=r'attitude_controller was killed by signal 9'):
        fly(_plan(tmp_path, case), domain_id=domain_id, timeout_s=120, on_start=kill_later)
    assert time.monotonic() - start < 4.0 + 15.0
    flight = read_flight(tmp_path / 'bag')   # the partial bag is readable and scores
    assert 0.1 < flight.log.t_s[-1] < 120.0
    validate_bag(tmp_path / 'bag')


def test_free_running_flies_on_wall_time(tmp_path, domain_id):
    case = tmp_path / 'hover.yaml'
    case.write_text(HOVER_CASE.format(duration=2.0))
    plan = _plan(tmp_path, case)
    plan.lockstep, plan.real_time_factor = False, 2.0
    wall_s = fly(plan, domain_id=domain_id, timeout_s=120)
    flight = read_flight(tmp_path / 'bag')
    # 2 simulated seconds at 2x wall: about 1 s of flying after a start-up of a few seconds.
    assert 1.0 < wall_s < 30.0
    assert len(flight.log) > 500 and np.all(np.isfinite(flight.log.state))
    # Hovering with the controller in the loop (inputs taken as they come): no drift.
    assert np.max(np.abs(flight.log.state[:, 2] - 1.0)) < 0.01


def test_nodes_in_reverse_order_and_a_restarted_node_do_not_deadlock(tmp_path, domain_id):
    from quad_ftc.launcher import Graph, ros_environment
    case = tmp_path / 'hover.yaml'
    case.write_text(HOVER_CASE.format(duration=6.0))
    plan = _plan(tmp_path, case)
    plan.extra = {'plant_sim': ['-p', 'input_timeout_s:=1.0']}
    graph = Graph(plan, ros_environment(domain_id), tmp_path / 'logs')
    try:
        graph.start(list(reversed(plan.nodes())))   # the plant first: it waits for the rest
        time.sleep(2.0)
        graph.processes['position_controller'].kill()
        graph.processes['position_controller'].wait()
        graph.start(['position_controller'])        # a fresh one picks the flight up
        deadline = time.monotonic() + 90.0
        while graph.processes['plant_sim'].poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
        assert graph.processes['plant_sim'].returncode == 0, graph.log_tail('plant_sim')
    finally:
        graph.stop_all()
    log = (tmp_path / 'logs' / 'plant_sim.log').read_text()
    assert 'waiting for:' in log and 'flight complete: 3000 ticks' in log
    flight = read_flight(tmp_path / 'bag')
    assert len(flight.log) == 3000
    assert np.max(np.abs(flight.log.state[:, 2] - 1.0)) < 0.05


def test_the_bag_carries_its_provenance(tmp_path, domain_id):
    case = tmp_path / 'hover.yaml'
    case.write_text(HOVER_CASE.format(duration=0.5))
    fly(_plan(tmp_path, case), domain_id=domain_id, timeout_s=120)
    with open_bag(tmp_path / 'bag') as bag:
        custom = bag.custom_data
    assert custom['quad_ftc/case_yaml'] == case.read_text()
    assert custom['quad_ftc/case_file'] == str(case)
    assert custom['quad_ftc/package_version'] == __version__
    assert len(custom['quad_ftc/git_revision']) >= 7
    for node in ('plant_sim', 'fault_injector', 'position_controller', 'attitude_controller',
                 'recorder'):
        params = yaml.safe_load(custom[f'quad_ftc/parameters/{node}'])
        assert params['node'] == f'/{node}'
        assert params['parameters']['use_sim_time'] is (node != 'plant_sim')
    attitude = yaml.safe_load(custom['quad_ftc/parameters/attitude_controller'])['parameters']
    assert attitude['reaching_gain_beta'] == [50.0, 50.0, 50.0]
