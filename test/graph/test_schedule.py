"""plant_sim's tick schedule (quad_ftc/graph/schedule.py), without ROS.

The schedule decides which tick is integrated when and with which inputs; plant_sim only
converts messages and publishes. Here it is driven with stamps and monotonic times as
numbers, integrating the real core plant, in this process (nothing here imports rclpy) and
once in a process where no ROS module can be imported at all.
"""

import math
from pathlib import Path
import subprocess
import sys
import textwrap

from quad_ftc.core.model.vehicle import load_vehicle
from quad_ftc.core.sim.build import make_plant, tick_count
from quad_ftc.core.sim.scenario import case_from_mapping, load_flight
from quad_ftc.core.sim.termination import end_of_flight, GROUND_TOLERANCE_M
from quad_ftc.core.timing import NS_PER_S, period_ns
from quad_ftc.graph.schedule import (format_runs, FreeRun, gone_inputs, LateTicks, Lockstep,
                                     missing_peers, parse_runs)
from quad_ftc.graph.topics import POSITION_TICK_STATE, RECORDER_WINDOW_TICKS

WORLD_TOPICS = ('/quad/state/truth', '/quad/imu', '/quad/wind', '/quad/rotor_speed')

T_NS = period_ns(500.0)   # config/flight.yaml's attitude rate
MS = 1_000_000            # ns
ONES = (1.0,) * 4
ROS_MODULES = ('rclpy', 'rosidl_runtime_py', 'std_msgs', 'geometry_msgs', 'nav_msgs',
               'sensor_msgs', 'diagnostic_msgs', 'rosgraph_msgs', 'rcl_interfaces',
               'launch', 'launch_ros', 'ament_index_python')


def _case(duration_s=1.0, z_m=1.0):
    return case_from_mapping({
        'name': 'hover', 'duration_s': duration_s,
        'reference': {'kind': 'roll_profile', 'position_m': [0.0, 0.0, z_m],
                      'roll_steps_deg': [[0.0, 0.0]]},
        'initial_state': {'position_m': [0.0, 0.0, z_m]}, 'faults': []}, 'hover.yaml')


def _fly(schedule, plant, substeps):
    """Integrate what the schedule lets go, as plant_sim does; return the Stepped of each."""
    after = []
    while (tick := schedule.next_tick()) is not None:
        if end_of_flight(plant.state, tick.forces_n, plant.observed_state()) is not None:
            schedule.end()
            break
        plant.step(tick.forces_n, tick.effectiveness, substeps)
        after.append(schedule.stepped((tick.k + 1) * MS))   # tick k ends k + 1 ms in
    return after


def test_lockstep_integrates_tick_k_only_once_both_inputs_stamped_t_k_are_in():
    vehicle, flight = load_vehicle(), load_flight()
    case = _case(duration_s=0.01)
    plant, twin = make_plant(case, vehicle, flight), make_plant(case, vehicle, flight)
    ticks = Lockstep(tick_count(case, flight), T_NS, flight.position_every)
    assert ticks.n_ticks == 5 and ticks.next_tick() is None
    hover = (vehicle.hover_rotor_thrust_n,) * 4
    assert ticks.rotor_cmd(0, hover)           # tick 0's inputs may come before the start
    assert ticks.rotor_effectiveness(0, ONES)
    assert ticks.next_tick() is None           # nothing is integrated before the start
    ticks.start(0)
    tick = ticks.next_tick()
    assert (tick.k, tick.forces_n, tick.effectiveness) == (0, hover, ONES)
    plant.step(tick.forces_n, tick.effectiveness, flight.physics_substeps)
    after = ticks.stepped(1 * MS)
    assert (after.complete, after.publish, after.clock_since, after.status) == (
        False, True, None, False)
    assert ticks.k == 1 and ticks.t_ns == 2 * MS and ticks.next_tick() is None
    # A command not stamped t_1 is not tick 1's: an old one (a republished tick's answer)
    # or one from the future changes nothing.
    assert not ticks.rotor_cmd(0, (0.0,) * 4) and not ticks.rotor_cmd(4 * MS, (0.0,) * 4)
    assert not ticks.rotor_effectiveness(0, ONES)          # before tick 1
    lost = (1.0, 0.5, 1.0, 1.0)
    for k in range(1, 5):                                  # sent ahead: ticks 1..4
        assert ticks.rotor_effectiveness(k * T_NS, lost)
    assert ticks.waiting_for() == '/quad/rotor_cmd' and ticks.next_tick() is None
    for k in range(1, 5):
        assert ticks.rotor_cmd(k * T_NS, hover)
        assert ticks.next_tick().effectiveness == lost
        after = _fly(ticks, plant, flight.physics_substeps)
        assert [a.complete for a in after] == [k == 4]
    # Tick 4 was the last: no state for tick 5, the final status carries t_4.
    assert ticks.done and ticks.k == 5 and ticks.last_ns == 4 * T_NS
    assert not after[-1].publish and ticks.next_tick() is None
    twin.step(hover, ONES, flight.physics_substeps)
    for _ in range(4):
        twin.step(hover, lost, flight.physics_substeps)
    assert plant.state.tolist() == twin.state.tolist()   # the same steps, to the bit
    # Wall time between steps: 1 ms each; tick 0's is not counted (it waits for the graph).
    assert sorted(ticks.tick_wall_us.elements()) == [1000, 1000, 1000, 1000]
    assert ticks.latency_summary() == ('tick wall time median 1000 us, p90 1000 us, '
                                       'p99 1000 us, max 1000 us')


def test_lockstep_holds_the_loop_while_the_recorder_is_a_window_behind():
    ticks = Lockstep(2000, T_NS, 5, wait_for_recorder=True)
    ticks.start(0)
    ticks.recorder_progress(0)
    for k in range(RECORDER_WINDOW_TICKS + 2):
        ticks.rotor_cmd(k * T_NS, (1.0,) * 4)
        ticks.rotor_effectiveness(k * T_NS, ONES)
        if ticks.next_tick() is None:
            break
        ticks.stepped(k * MS)
    # Tick 501 is 501 ticks past the recorder's t = 0: it waits, with every input in.
    assert ticks.k == RECORDER_WINDOW_TICKS + 1
    assert ticks.waiting_for() == 'the recorder (recorded up to t = 0 s)'
    assert ticks.recorder_progress(T_NS)
    assert ticks.next_tick().k == RECORDER_WINDOW_TICKS + 1


def test_lockstep_republishes_a_tick_that_waits_and_ends_a_flight_that_cannot_go_on():
    ticks = Lockstep(100, T_NS, 5)
    ticks.start(0)

    def never():
        raise AssertionError('the graph is queried only once the input timeout passed')
    assert ticks.stall(4 * NS_PER_S, 5.0, 60.0, never) is None
    stall = ticks.stall(5 * NS_PER_S, 5.0, 60.0, list)
    assert stall == (False, '/quad/rotor_cmd, /quad/rotor_effectiveness', 5.0)
    # The republish counts as progress: the next verdict comes 5 s later, not at once.
    assert ticks.stall(9 * NS_PER_S, 5.0, 60.0, never) is None
    gone = ticks.stall(10 * NS_PER_S, 5.0, 60.0, lambda: ['attitude_controller (gone)'])
    assert gone == (True, 'attitude_controller (gone)', 5.0) and ticks.done
    late = Lockstep(100, T_NS, 5)
    late.start(0)
    for now_s in range(5, 61, 5):    # republished every 5 s, never answered
        assert not late.stall(now_s * NS_PER_S, 5.0, 60.0, list).fatal
    stall = late.stall(65 * NS_PER_S, 5.0, 60.0, list)
    assert stall.fatal and stall.text == ('no progress in 65 s, waiting for /quad/rotor_cmd, '
                                          '/quad/rotor_effectiveness')


def test_a_crash_ends_the_flight_at_the_tick_the_core_names():
    # Rotors off from 1 m: eq. 1 falls at g (translational drag 1e-3 of it); the end check
    # on tick k's state says crashed at the first t_k with z < -GROUND_TOLERANCE_M.
    vehicle, flight = load_vehicle(), load_flight()
    case = _case(duration_s=1.0, z_m=1.0)
    plant = make_plant(case, vehicle, flight)
    ticks = Lockstep(tick_count(case, flight), T_NS, flight.position_every)
    ticks.start(0)
    for k in range(ticks.n_ticks):
        ticks.rotor_cmd(k * T_NS, (0.0,) * 4)
        ticks.rotor_effectiveness(k * T_NS, ONES)
        _fly(ticks, plant, flight.physics_substeps)
        if ticks.done:
            break
    fall_s = math.sqrt(2.0 * (1.0 + GROUND_TOLERANCE_M) / vehicle.gravity_m_s2)
    assert ticks.k == math.ceil(fall_s * NS_PER_S / T_NS) == 226
    assert ticks.done and ticks.last_ns == 226 * T_NS   # the final status: t_226, not t_499
    assert -3e-3 < plant.state[2] < -GROUND_TOLERANCE_M
    assert ticks.rotor_cmd(226 * T_NS, (0.0,) * 4) and ticks.next_tick() is None


def test_free_running_integrates_what_the_wall_clock_says_with_the_newest_inputs():
    ticks = FreeRun(1000, T_NS, 5, hover_thrust_n=1.6, real_time_factor=1.0)
    ticks.start(10 * MS)
    # Tick k is due once (k + 1) periods have passed: at 10 ms + 6.5 ms, ticks 0..2.
    assert ticks.pace(16 * MS + 500_000) == 2 and ticks.due == 3
    tick = ticks.next_tick()
    assert (tick.k, tick.forces_n, tick.effectiveness) == (0, (1.6,) * 4, ONES)
    steps = [ticks.stepped()]
    while (tick := ticks.next_tick()) is not None:
        steps.append(ticks.stepped())
    # Catching up, only the newest state goes out, with /clock and the position state if
    # a multiple of 5 fell among ticks 1..3.
    assert [s.publish for s in steps] == [False, False, True] and ticks.unpublished == 2
    assert steps[-1].clock_since == 1 and ticks.outputs(5, since=1) == (False, False)
    assert ticks.late.count == 3 and ticks.behind_max == 2
    # The command of tick 3 and an effectiveness sent ahead for tick 4 arrive.
    assert not ticks.rotor_cmd(3 * T_NS, (2.0,) * 4)
    assert not ticks.rotor_cmd(2 * T_NS, (9.0,) * 4)      # older: changes nothing
    ticks.rotor_effectiveness(4 * T_NS, (0.5, 1.0, 1.0, 1.0))
    assert ticks.pace(18 * MS) == 0
    tick = ticks.next_tick()
    assert (tick.k, tick.forces_n, tick.effectiveness) == (3, (2.0,) * 4, ONES)
    after = ticks.stepped()
    assert after.late_run == (0, 2) and after.publish and ticks.late.count == 3
    assert ticks.pace(20 * MS) == 0
    tick = ticks.next_tick()        # no command for tick 4: the one of tick 3, held
    assert (tick.k, tick.forces_n, tick.effectiveness) == (4, (2.0,) * 4, (0.5, 1, 1, 1))
    ticks.stepped()
    assert ticks.late.count == 4 and ticks.late_effectiveness == 4   # ticks 0-3 had none
    assert ticks.pace(20 * MS) == -1 and ticks.next_tick() is None    # tick 5 is not due
    # Twice as fast from tick 5 on, counted from now.
    assert ticks.retime(21 * MS, 2.0) and ticks.anchor == (21 * MS, 5)
    assert not ticks.retime(21 * MS, 2.0)
    assert ticks.pace(23 * MS) == 1 and ticks.due == 7


def test_a_free_running_flight_reports_its_late_runs_and_ends_on_its_last_tick():
    ticks = FreeRun(1000, T_NS, 5, hover_thrust_n=1.6, real_time_factor=1.0)
    ticks.start(0)
    statuses = []
    for k in range(1000):
        if k < 480 or k >= 995:    # commands on time, except ticks 480-994
            ticks.rotor_cmd(k * T_NS, (1.6,) * 4)
        ticks.rotor_effectiveness(k * T_NS, ONES)
        ticks.pace((k + 1) * T_NS)
        after = ticks.stepped() if ticks.next_tick() else None
        if after.status:
            statuses.append((ticks.k, dict(ticks.status()[2])))
    # The run 480-994 ended at tick 995, not on a whole second: no status in between; the
    # last tick (999) ends the flight, and the final status carries t_999.
    assert statuses == [] and after.complete and ticks.done and ticks.last_ns == 999 * T_NS
    warn, text, values = ticks.status()
    values = dict(values)
    assert warn and text == 'free-running: 515 of 1000 ticks late'
    assert parse_runs(values['late_runs_ended']) == [(480, 994)]
    assert (values['late_ticks'], values['late_runs'], values['longest_late_run'],
            values['late_effectiveness_ticks'], values['unpublished_ticks']) == (
                515, 1, '480-994', 0, 0)
    assert ticks.late_summary() == (
        'free-running at 1x: 515 of 1000 ticks late (rotor command held) in 1 runs, longest '
        '515 from tick 480; effectiveness late on 0; the plant at most 0 ticks behind the '
        'wall clock (0 states passed over catching up)')


def test_a_late_run_that_ends_in_a_second_puts_a_status_at_its_end():
    ticks = FreeRun(2000, T_NS, 5, hover_thrust_n=1.6, real_time_factor=1.0)
    ticks.start(0)
    stamps = []
    for k in range(1200):
        if not 100 <= k < 110:
            ticks.rotor_cmd(k * T_NS, (1.6,) * 4)
        ticks.pace((k + 1) * T_NS)
        if ticks.next_tick() and ticks.stepped().status:
            stamps.append(ticks.t_ns)
            assert dict(ticks.status()[2])['late_runs_ended'] == '100-109'
    assert stamps == [1 * NS_PER_S]    # at the first whole second after the run, once
    assert ticks.late.take() == []


def test_the_last_tick_closes_a_late_run_under_way():
    ticks = FreeRun(10, T_NS, 5, hover_thrust_n=1.6, real_time_factor=1.0)
    ticks.start(0)
    ticks.pace(10 * T_NS)
    steps = []
    while ticks.next_tick() is not None:
        steps.append(ticks.stepped())
    assert steps[-1].complete and steps[-1].late_run == (0, 9)
    assert [s.publish for s in steps] == [False] * 10 and ticks.unpublished == 9
    crashed = FreeRun(10, T_NS, 5, hover_thrust_n=1.6, real_time_factor=1.0)
    crashed.start(0)
    crashed.pace(4 * T_NS)
    while crashed.next_tick() is not None:
        crashed.stepped()
    assert crashed.end() == (0, 3) and crashed.done and crashed.last_ns == 4 * T_NS
    assert crashed.next_tick() is None


def test_each_tick_says_what_it_publishes():
    ticks = Lockstep(100, T_NS, 5)
    assert ticks.outputs(5) == (True, True)             # tick 0: /clock, position state
    ticks.k = 3
    assert ticks.outputs(5) == (False, False)
    assert ticks.outputs(5, republish=True) == (False, True)
    assert ticks.outputs(1) == (True, False)
    ticks.k = 7
    assert ticks.outputs(5, since=4) == (True, True)    # tick 5 fell in the catch-up 4..7
    assert ticks.outputs(5, since=6) == (False, False)
    tenths = []
    for k in range(101):
        ticks.k = k
        tenths.append(ticks.at_a_tenth())
    assert [k for k, tenth in enumerate(tenths) if tenth] == list(range(0, 100, 10))


def test_the_flight_starts_once_every_node_the_table_names_is_on_the_graph():
    graph = {('/quad/rotor_cmd', 'pub'): {'attitude_controller'},
             ('/quad/rotor_effectiveness', 'pub'): {'fault_injector'},
             ('/quad/state', 'sub'): {'attitude_controller', 'recorder'},
             (POSITION_TICK_STATE, 'sub'): {'position_controller', 'fault_injector'}}

    def peers(name, kind):
        return graph.get((name, kind), set())
    assert missing_peers(peers, 'masmc', False, False) == []
    assert missing_peers(peers, 'active_ftc', False, False) == [
        'fault_detector (reader of /quad/state)']
    assert missing_peers(peers, 'masmc', True, False) == [
        'recorder (ready: sees every publisher)']
    assert missing_peers(peers, 'masmc', True, True) == []
    # A world flight's tick 0 must reach the recorder on the world's topics too.
    assert missing_peers(peers, 'masmc', True, True, world=True) == [
        f'recorder (reader of {name})' for name in WORLD_TOPICS]
    assert missing_peers(peers, 'masmc', False, False, world=True) == []
    for name in WORLD_TOPICS:
        graph[(name, 'sub')] = {'recorder'}
    assert missing_peers(peers, 'masmc', True, True, world=True) == []
    graph[('/quad/rotor_effectiveness', 'pub')] = set()
    assert missing_peers(peers, 'masmc', False, False) == [
        'fault_injector (publisher of /quad/rotor_effectiveness)']
    assert gone_inputs(peers) == [
        'fault_injector (no publisher left on /quad/rotor_effectiveness)']


def test_late_ticks_are_counted_in_runs():
    late = LateTicks()
    for k, is_late in enumerate([False, True, True, False, True, False, False, True]):
        late.tick(k, is_late)
    assert late.close() == (7, 7)
    assert (late.count, late.runs, late.longest) == (4, 3, (1, 2))
    runs = late.take()
    assert runs == [(1, 2), (4, 4), (7, 7)] and late.take() == []
    assert parse_runs(format_runs(runs)) == runs and format_runs(runs) == '1-2 4-4 7-7'


def test_the_schedule_flies_where_no_ros_module_can_be_imported():
    # A process whose import system refuses every ROS package: the schedule, the core
    # plant and the end-of-flight rule still fly the free fall above to the same tick.
    code = textwrap.dedent(f"""
        import importlib.abc, sys
        class NoRos(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name.split('.')[0] in {ROS_MODULES!r}:
                    raise ImportError(f'{{name}}: no ROS here')
        sys.meta_path.insert(0, NoRos())
        try:
            import rclpy
            raise SystemExit('rclpy imported')
        except ImportError:
            pass
        import test_schedule as t
        t.test_a_crash_ends_the_flight_at_the_tick_the_core_names()
        t.test_a_free_running_flight_reports_its_late_runs_and_ends_on_its_last_tick()
        print(sorted(m for m in sys.modules if m.split('.')[0] in {ROS_MODULES!r}))
    """)
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         cwd=Path(__file__).parent)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip() == '[]'
