"""docs/protocol.md, proven by a stranger: a third party's node flies, late joiners join.

One flight of case 1 (its profile compressed to 8 s) with the project's plant, fault
injector, position controller and recorder, and in place of its attitude controller a PD
law written from docs/protocol.md alone (test/stranger/pd_attitude_controller.py: plain
rclpy, no quad_ftc import, its gains and vehicle as ROS parameters). After the fault the
plant is stopped (SIGSTOP) and subscribers join late, as ``ros2 topic echo`` would.
"""

import json
import math
import os
from pathlib import Path
import re
import shlex
import signal
import subprocess
import sys
import threading
import time

from conftest import offline_flight, restore_environment
import numpy as np
import pytest
from quad_ftc.analysis.bag_log import score_bag
from quad_ftc.bag import open_bag, validate_bag
from quad_ftc.core.config.paths import config_dir
from quad_ftc.core.score.metrics import LOSS_OUTCOMES
from quad_ftc.launcher import claim_domain_id, default_flight_file, FlightPlan, fly
import yaml

pytestmark = pytest.mark.graph

STRANGER = Path(__file__).resolve().parent / 'stranger' / 'pd_attitude_controller.py'
KP, KD = 400.0, 40.0     # 1/s^2, 1/s: a critically damped double pole at -20 rad/s
GAMMA, FAULT_S = 0.1, 4.2   # case 1's fault (rotor 2 loses 10 %), at 0.3 of the flight
PERIOD_NS = 2_000_000    # 500 Hz ticks


def _case(out):
    """Case 1 with its times divided by 2.5 (a 5 deg roll step each 1.5 s), 8 s long."""
    case = yaml.safe_load((config_dir() / 'cases' / 'case1.yaml').read_text())
    case['name'], case['duration_s'] = 'case1_compressed', 8.0
    case['reference']['roll_steps_deg'] = [[0.0, 0.0], [1.5, 5.0], [3.0, 0.0], [4.5, -5.0],
                                           [6.0, 0.0]]
    assert case['faults'] == [{'rotor': 2, 'loss': GAMMA, 'onset_s': 14.0}]
    case['faults'][0]['onset_s'] = FAULT_S   # in the 0 deg segment, before the -5 step
    path = out / 'case1_compressed.yaml'
    path.write_text(yaml.safe_dump(case))
    return path


def _stranger_command():
    """Return the stranger's command line: its gains, the vehicle of config/vehicle.yaml."""
    vehicle = yaml.safe_load((config_dir() / 'vehicle.yaml').read_text())
    params = {'kp': KP, 'kd': KD, 'inertia_kg_m2': vehicle['inertia_kg_m2'],
              **{k: vehicle[k] for k in ('arm_length_m', 'thrust_coefficient_n_s2',
                                         'drag_torque_coefficient_n_m_s2',
                                         'rotor_thrust_max_n')}}
    args = [sys.executable, str(STRANGER), '--ros-args']
    for key, value in params.items():
        args += ['-p', f'{key}:={value}']
    return args


class LateJoiner:
    """Subscribers in this process, as ``ros2 topic echo`` makes them, counting lost ones.

    Like echo: once a topic's publisher is seen, its reliability and durability. Keep last
    1000 (echo: 5): a reader that keeps up with the stream, and that would get a latched
    writer's whole history, had it one.
    """

    TOPICS = {'/quad/fault_injector/status': 'diagnostic_msgs/DiagnosticArray',
              '/quad/rotor_effectiveness': 'sensor_msgs/JointState',
              '/quad/attitude_setpoint': 'trajectory_msgs/MultiDOFJointTrajectory'}

    def __init__(self):
        import importlib

        import rclpy
        from rclpy.event_handler import SubscriptionEventCallbacks
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import HistoryPolicy, QoSProfile
        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context,
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.node = rclpy.create_node('late_joiner', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.received, self.lost, self.durability = {}, {}, {}
        for name, msgtype in self.TOPICS.items():
            package, _, type_name = msgtype.partition('/')
            msg_class = getattr(importlib.import_module(f'{package}.msg'), type_name)
            publishers = []
            self.spin_until(lambda: publishers.extend(
                self.node.get_publishers_info_by_topic(name)) or publishers, 30.0,
                f'a publisher of {name}')
            offered = publishers[0].qos_profile
            qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                             reliability=offered.reliability, durability=offered.durability)
            self.durability[name] = offered.durability.name.lower()
            got, lost = self.received.setdefault(name, []), self.lost.setdefault(name, [])
            events = SubscriptionEventCallbacks(
                message_lost=lambda info, lost=lost: lost.append(info.total_count_change))
            self.node.create_subscription(msg_class, name, lambda msg, got=got: got.append(msg),
                                          qos, event_callbacks=events)

    def spin_until(self, done, timeout_s, what):
        """Spin until ``done()``; fail naming ``what`` on timeout."""
        deadline = time.monotonic() + timeout_s
        while not done():
            if time.monotonic() > deadline:
                raise AssertionError(f'waited {timeout_s:g} s for {what}; received '
                                     f'{ {k: len(v) for k, v in self.received.items()} }')
            self.executor.spin_once(timeout_sec=0.01)

    def close(self):
        """Destroy the node and end its context."""
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


def _stamp_ns(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


@pytest.fixture(scope='module')
def stranger_flight(tmp_path_factory):
    """Fly the stranger's node with the project's; join late mid-flight. (bag, observed)."""
    out = tmp_path_factory.mktemp('stranger')
    plan = FlightPlan(_case(out), config_dir() / 'masmc.yaml', default_flight_file(),
                      out / 'bag', commands={'attitude_controller': _stranger_command()},
                      # No republished tick while it is stopped (the default 5 s would).
                      extra={'plant_sim': ['-p', 'input_timeout_s:=30.0']})
    observed, errors = {}, []
    domain, lock = claim_domain_id(20, 89)
    saved = dict(os.environ)
    os.environ.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')

    def join_late(graph):
        plant = graph.processes['plant_sim']
        log = graph.log_dir / 'plant_sim.log'

        def worker():
            joiner, stopped = None, False
            try:
                # 5.6 s: 1.4 s after the fault, every status since is "rotor_2 WARN".
                deadline = time.monotonic() + 120.0
                while 'flight progress: 2800/4000' not in log.read_text():
                    assert plant.poll() is None and time.monotonic() < deadline, \
                        'plant_sim never reached tick 2800'
                    time.sleep(0.02)
                os.kill(plant.pid, signal.SIGSTOP)
                stopped = True
                joiner = LateJoiner()
                status = joiner.received['/quad/fault_injector/status']
                joiner.spin_until(lambda: status, 30.0, 'the latched fault status')
                # The writer sends its whole history in one burst on matching: anything
                # more than the one message would be here within this quiet period.
                quiet = time.monotonic() + 1.0
                joiner.spin_until(lambda: time.monotonic() > quiet, 5.0, 'a quiet second')
                observed['while_stopped'] = {k: list(v) for k, v in joiner.received.items()}
                os.kill(plant.pid, signal.SIGCONT)
                stopped = False
                stream = joiner.received['/quad/rotor_effectiveness']
                joiner.spin_until(lambda: len(stream) >= 50, 60.0,
                                  '50 effectiveness messages after the plant resumed')
                observed['after'] = {k: list(v) for k, v in joiner.received.items()}
                observed['lost'] = {k: sum(v) for k, v in joiner.lost.items()}
                observed['durability'] = dict(joiner.durability)
            except Exception as exc:   # noqa: B902 - reported by the test
                errors.append(exc)
            finally:
                if stopped:
                    os.kill(plant.pid, signal.SIGCONT)
                if joiner is not None:
                    joiner.close()
        thread = threading.Thread(target=worker, daemon=True)
        thread.start()
        observed['thread'] = thread

    try:
        wall_s = fly(plan, domain_id=domain, timeout_s=300, on_start=join_late)
        observed['thread'].join(timeout=30.0)
    finally:
        lock.close()
        restore_environment(saved)
    observed['wall_s'], observed['case'] = wall_s, plan.case_file
    observed['errors'] = errors
    return out / 'bag', observed


def test_a_third_party_pd_controller_flies_case_1_in_lockstep(stranger_flight):
    bag, observed = stranger_flight
    vehicle = yaml.safe_load((config_dir() / 'vehicle.yaml').read_text())
    summary = validate_bag(bag)
    flight, _, card = score_bag(bag)
    print(f'the stranger flew {len(flight.log)} ticks in {observed["wall_s"]:.1f} s of wall '
          f'time (the plant stopped for about 1 s of it); {card}')
    # Lockstep with a stranger: every tick answered once, nothing lost, none late.
    ticks = 4000
    assert len(flight.log) == ticks and card['controller'] == 'pd_stranger'
    for name in ('/quad/state', '/quad/rotor_cmd', '/quad/rotor_effectiveness',
                 '/quad/attitude_controller/internals'):
        assert summary['topics'][name] == ticks, name
    assert summary['topics']['/quad/attitude_setpoint'] == ticks // 5
    assert card['outcome'] not in LOSS_OUTCOMES
    t, roll = flight.log.t_s, flight.log.state[:, 3]
    roll_ref = flight.log.attitude_ref_rad[:, 0]
    error_deg = np.degrees(roll - roll_ref)
    # Before the fault: the law cancels the reference's own dynamics (its rate and
    # acceleration are fed forward) and what is left is sampling. The setpoint comes at
    # 100 Hz and is held for 5 ticks (a staircase of steps |roll_ref'| T_pos, T_pos = 10 ms)
    # and each command is held for a tick (T = 2 ms): the error stays below
    # max |roll_ref'| (T_pos + T) (roll_ref' of the eq. 34 filter, from the log; 0.06 deg).
    pre = t < FAULT_S
    sampling_deg = np.max(np.abs(np.gradient(roll_ref, t))) * (0.010 + 0.002)
    sampling_deg = math.degrees(sampling_deg)
    assert card['roll_peak_error_pre_fault_deg'] <= sampling_deg, (card, sampling_deg)
    assert card['pitch_peak_error_pre_fault_deg'] < 1e-6   # nothing excites pitch
    # After it: a PD law has no integral, so the lost 10 % of rotor 2 is a constant roll
    # torque gamma F2 L that the law holds with a constant error e = gamma F2 L / (Ix kp),
    # the vehicle rolling past its setpoint (a loss on rotor 2 pushes roll positive:
    # docs/model.md). In the steady state the commanded F2 = U1 / 4 - U_roll / (2 L) with
    # U_roll = -gamma F2 L (the law cancels the lost torque), so F2 = (U1 / 4) / (1 -
    # gamma / 2), and the position loop makes up the lost thrust: U1 - gamma F2 = m g. With
    # the staircase above on top, and 2 % for what the static balance leaves out (the
    # tilt's 1 / cos 5 deg, the yaw loop's share of rotor 2).
    m_g = vehicle['mass_kg'] * vehicle['gravity_m_s2']
    u1_n = m_g / (1 - GAMMA / (4 * (1 - GAMMA / 2)))
    f2_n = u1_n / 4 / (1 - GAMMA / 2)
    expected_deg = math.degrees(GAMMA * f2_n * vehicle['arm_length_m'] /
                                (vehicle['inertia_kg_m2'][0] * KP))   # 0.757 deg
    settled = t >= FAULT_S + 0.5   # the double pole at -20 rad/s: e^-10 left
    offset_deg = error_deg[settled]
    assert 0.98 * expected_deg - sampling_deg <= np.min(offset_deg), (expected_deg, card)
    assert np.max(offset_deg) <= 1.02 * expected_deg + sampling_deg, (expected_deg, card)
    # So it never settles into the 0.1 deg band again: degraded, not lost.
    assert card['outcome'] == 'degraded', card
    # Altitude: the position loop (kp_z = 6 / s^2, kd_z = 2 / s) takes the lost thrust
    # gamma F2 as a step of gamma F2 / m in z''; a second-order loop of damping
    # kd_z / (2 sqrt(kp_z)) = 0.41 overshoots its static deflection by 24 % and the integral
    # only takes from it: the drop is at most 1.24 gamma F2 / (m kp_z) (5.5 cm).
    flight_file = yaml.safe_load(default_flight_file().read_text())['/**']['ros__parameters']
    kp_z = flight_file['position_kp'][2]
    drop_bound_m = 1.24 * GAMMA * f2_n / (vehicle['mass_kg'] * kp_z)
    assert 0.5 * drop_bound_m < card['faults'][0]['altitude_drop_m'] <= drop_bound_m, card
    # Before the fault the altitude is the position loop's alone (the roll steps tilt the
    # thrust): as with the project's MASMC, offline. An attitude 0.06 deg off changes the
    # vertical thrust by 1 - cos(0.06 deg) = 5e-7 of it: far below 0.1 mm.
    offline_log, _ = offline_flight(str(observed['case']), 'masmc')
    z_error = np.abs(1.0 - flight.log.state[:, 2])
    offline_z = np.abs(1.0 - offline_log.state[:, 2])
    assert abs(np.max(z_error[pre]) - np.max(offline_z[offline_log.t_s < FAULT_S])) < 1e-4


def test_a_late_joiner_gets_the_state_in_force_and_no_old_stream(stranger_flight):
    bag, observed = stranger_flight
    assert not observed['errors'], observed['errors']
    stopped, after = observed['while_stopped'], observed['after']
    # The latched fault status: one message, the one in force (the fault's: rotor 2 WARN),
    # not the history of statuses since t = 0; the streams: nothing old at all.
    (status,) = stopped['/quad/fault_injector/status']
    assert stopped['/quad/rotor_effectiveness'] == []
    assert stopped['/quad/attitude_setpoint'] == []
    levels = [ord(s.level) for s in status.status]   # byte: OK 0, WARN 1
    assert levels == [0, 1, 0, 0], levels
    gamma = {kv.key: float(kv.value) for kv in status.status[1].values}['gamma']
    assert gamma == pytest.approx(GAMMA, abs=1e-12)
    # Once the plant resumed: the stream from the next tick on, every tick, in order.
    stream = [_stamp_ns(m) for m in after['/quad/rotor_effectiveness']]
    assert stream == list(range(stream[0], stream[0] + PERIOD_NS * len(stream), PERIOD_NS))
    assert all(m.position[1] == pytest.approx(1.0 - GAMMA, abs=1e-12)
               for m in after['/quad/rotor_effectiveness'])
    assert observed['lost'] == dict.fromkeys(observed['lost'], 0), observed['lost']
    # The status it got is the bag's newest before the plant stopped.
    with open_bag(bag) as reader:
        statuses = [t for _, t, _ in reader.decoded(topics=['/quad/fault_injector/status'])]
    before = [s for s in statuses if s < stream[0]]
    assert _stamp_ns(status) == before[-1] >= FAULT_S * 1e9
    # Latched state, and streams: as the topic table says.
    assert observed['durability'] == {'/quad/fault_injector/status': 'transient_local',
                                      '/quad/rotor_effectiveness': 'volatile',
                                      '/quad/attitude_setpoint': 'volatile'}


def _wait_for_log(path, text, process, timeout_s=120.0):
    """Poll a node's log until it says ``text``; fail naming it if the node exits first."""
    deadline = time.monotonic() + timeout_s
    while not path.exists() or text not in path.read_text():
        if process.poll() is not None or time.monotonic() > deadline:
            tail = path.read_text()[-1500:] if path.exists() else '(no log)'
            raise AssertionError(f'{path.name} never said {text!r}; it ends:\n{tail}')
        time.sleep(0.02)


def test_a_restarted_attitude_controller_gets_the_setpoint_in_force(tmp_path, domain_id):
    # The setpoints are a stream, not latched: a fresh attitude controller gets the one in
    # force because plant_sim republishes the tick it waits for and position_controller
    # answers a republished tick with it (docs/protocol.md, section 8). Killed (SIGKILL) at
    # 1.6 s of a 4 s flight with a 5 deg roll step at 0.5 s, then started again.
    from quad_ftc.analysis.bag_log import read_flight
    from quad_ftc.launcher import Graph, ros_environment
    case = yaml.safe_load((config_dir() / 'cases' / 'case1.yaml').read_text())
    case.update(name='restart', duration_s=4.0, faults=[])
    case['reference']['roll_steps_deg'] = [[0.0, 0.0], [0.5, 5.0]]
    case_file = tmp_path / 'restart.yaml'
    case_file.write_text(yaml.safe_dump(case))
    plan = FlightPlan(case_file, config_dir() / 'masmc.yaml', default_flight_file(),
                      tmp_path / 'bag', extra={'plant_sim': ['-p', 'input_timeout_s:=1.0']})
    graph = Graph(plan, ros_environment(domain_id), tmp_path / 'logs')
    plant_log = tmp_path / 'logs' / 'plant_sim.log'
    try:
        graph.start()
        _wait_for_log(plant_log, 'flight progress: 800/2000', graph.processes['plant_sim'])
        graph.processes['attitude_controller'].kill()
        graph.processes['attitude_controller'].wait()
        graph.start(['attitude_controller'])
        assert graph.processes['plant_sim'].wait(timeout=120.0) == 0, \
            graph.log_tail('plant_sim', 10)
    finally:
        graph.stop_all()
    log = plant_log.read_text()
    assert 'flight complete: 2000 ticks' in log, log[-2000:]
    waited = [int(k) for k in re.findall(r'tick (\d+) \(t = [\d.]+ s\) waits for '
                                         r'/quad/rotor_cmd', log)]
    assert waited and 'republishing it' in log, log[-2000:]
    restart_k = waited[0]
    # Every stream once per tick (a republished tick's answers recorded once), in order.
    summary = validate_bag(tmp_path / 'bag')
    for name in ('/quad/state', '/quad/rotor_cmd', '/quad/rotor_effectiveness',
                 '/quad/attitude_controller/internals'):
        assert summary['topics'][name] == 2000, name
    assert summary['topics']['/quad/attitude_setpoint'] == 400
    # Up to the tick it died at, the flight is the offline one, bit for bit; from there
    # the fresh law starts from its initial (adaptive) state and holds the roll setpoint
    # as it did at t = 0: within a tenth of a degree by the end.
    flight = read_flight(tmp_path / 'bag')
    offline_log, _ = offline_flight(str(case_file), 'masmc')
    assert np.array_equal(flight.log.state[:restart_k + 1], offline_log.state[:restart_k + 1])
    error_deg = np.degrees(flight.log.state[:, 3] - flight.log.attitude_ref_rad[:, 0])
    assert np.max(np.abs(error_deg[-250:])) < 0.1
    assert np.max(np.abs(flight.log.state[:, 2] - 1.0)) < 0.01


HOVER_S = 1.0   # a hover, no fault: what quad-ftc fly --node flies with the stranger


def test_quad_ftc_fly_node_flies_a_program_in_a_node_s_place(tmp_path, domain_id):
    # The same stranger, started by the command line's --node instead of a FlightPlan: it
    # holds a level hover (zero attitude error, so zero torque: the mixer's hover thrusts),
    # and the bag is scored as its own (its provenance names it).
    case = yaml.safe_load((config_dir() / 'cases' / 'case1.yaml').read_text())
    case.update(name='hover', duration_s=HOVER_S, faults=[])
    case['reference']['roll_steps_deg'] = [[0.0, 0.0]]
    case_file = tmp_path / 'hover.yaml'
    case_file.write_text(yaml.safe_dump(case))
    command = ' '.join(shlex.quote(arg) for arg in _stranger_command())
    fly_cli = subprocess.run(
        [sys.executable, '-m', 'quad_ftc.cli', 'fly', '--case', str(case_file),
         '--domain-id', str(domain_id), '--out', str(tmp_path / 'bag'), '--json',
         '--node', f'attitude_controller={command}'],
        capture_output=True, text=True, timeout=180)
    assert fly_cli.returncode == 0, fly_cli.stderr[-3000:]
    card = json.loads(fly_cli.stdout)
    assert card['controller'] == 'pd_stranger' and card['outcome'] == 'no_fault'
    assert card['roll_rmse_pre_fault_deg'] < 1e-6 and card['altitude_rmse_m'] < 1e-6
    ticks = round(HOVER_S * 500)
    assert validate_bag(tmp_path / 'bag')['topics']['/quad/rotor_cmd'] == ticks
    assert 'attitude_controller: ' in fly_cli.stderr   # the banner names the program


@pytest.mark.parametrize('node, says', [
    ('plant_sim=./x', 'plant_sim is the lockstep itself'),
    ('nope=./x', 'not a node of a masmc flight (one of: recorder, fault_injector, '
                 'attitude_controller, position_controller)'),
    ('attitude_controller=', 'expected NAME=COMMAND'),
    ('attitude_controller=./x "open', 'No closing quotation'),
])
def test_quad_ftc_fly_node_refuses_what_it_cannot_fly_in_one_line(node, says):
    refused = subprocess.run([sys.executable, '-m', 'quad_ftc.cli', 'fly', '--case', 'case1',
                              '--node', node], capture_output=True, text=True, timeout=60)
    assert refused.returncode == 2 and refused.stdout == ''
    assert refused.stderr.count('\n') == 1 and says in refused.stderr, refused.stderr


def test_quad_ftc_fly_node_is_refused_with_composed():
    refused = subprocess.run([sys.executable, '-m', 'quad_ftc.cli', 'fly', '--case', 'case1',
                              '--composed', '--node', 'attitude_controller=./x'],
                             capture_output=True, text=True, timeout=60)
    assert refused.returncode == 2
    assert refused.stderr.strip() == ('quad-ftc: error: --node runs a program in its own '
                                      'process: not with --composed')
