"""Outcomes and fault events: every flight gets a verdict, every fault shape is scored right.

Offline flights (quad_ftc.core.sim.runner) of small hover cases; the bag side of the same
shapes is in test_outcomes_graph.py.
"""

import json
import math

import numpy as np
import pytest
from quad_ftc.cli import main
from quad_ftc.core.score.metrics import ALTITUDE_LOSS_M, ATTITUDE_LOSS_DEG, fault_events, scorecard
from quad_ftc.core.sim.runner import run_case
from quad_ftc.core.sim.scenario import (case_from_mapping, load_case, load_controller,
                                        load_flight)
from quad_ftc.core.sim.termination import end_of_flight, GROUND_TOLERANCE_M
import yaml


def hover_case(name, faults, duration_s=12.0, height_m=1.0, **extra):
    """Make a hover at ``height_m`` with ``faults`` (a list of fault mappings)."""
    return {'name': name, 'duration_s': duration_s,
            'reference': {'kind': 'roll_profile', 'position_m': [0.0, 0.0, height_m],
                          'roll_steps_deg': [[0.0, 0.0]]},
            'initial_state': {'position_m': [0.0, 0.0, height_m], **extra},
            'faults': faults}


def fly(case_mapping, law='masmc', flight=None):
    """(log, scorecard) of an offline flight of ``case_mapping``."""
    from quad_ftc.core.model.vehicle import load_vehicle
    vehicle = load_vehicle()
    case = case_from_mapping(case_mapping, f'<{case_mapping["name"]}>')
    log, wall_s = run_case(case, load_controller(law), flight or load_flight(), vehicle)
    return log, scorecard(log, vehicle, case.name, law, wall_s)


def strict_json(card):
    """Round-trip through JSON the way a strict parser would (no NaN/Infinity tokens)."""
    def refuse(token):
        raise ValueError(f'non-standard JSON token {token}')
    return json.loads(json.dumps(card, allow_nan=False), parse_constant=refuse)


@pytest.mark.parametrize('law', ['nasmc', 'masmc'])
def test_a_total_rotor_loss_is_a_crash_that_ends_the_flight(law):
    log, card = fly(hover_case('total', [{'rotor': 2, 'loss': 1.0, 'onset_s': 2.0}]), law)
    assert card['outcome'] == 'crashed'
    # Free fall from 1 m takes sqrt(2 / g) = 0.45 s; a tumbling vehicle with thrust left
    # falls no faster, and it cannot hover: the crash comes between 0.45 s and 2 s after.
    assert 2.0 + 0.45 <= card['outcome_time_s'] <= 4.0
    # The flight ends on the crash tick: the last row is the first one below the ground.
    z = log.state[:, 2]
    assert z[-1] < -GROUND_TOLERANCE_M and np.all(z[:-1] >= -GROUND_TOLERANCE_M)
    assert log.t_s[-1] == card['outcome_time_s']
    assert card['sim_time_s'] == pytest.approx(card['outcome_time_s'] + 0.002)
    # Never called a recovery.
    assert card['recovery_time_s'] is None
    strict_json(card)


def test_outcomes_of_the_papers_cases_are_recovered_or_degraded():
    from conftest import offline_flight
    for case, law, outcome in (('case1', 'masmc', 'recovered'), ('case1', 'nasmc', 'degraded'),
                               ('case2', 'masmc', 'recovered'), ('case2', 'nasmc', 'degraded'),
                               ('case3', 'masmc', 'recovered'), ('case3', 'nasmc', 'degraded'),
                               ('case4', 'masmc', 'recovered'), ('case4', 'nasmc', 'degraded')):
        card = offline_flight(case, law)[1]
        assert card['outcome'] == outcome, (case, law, card['outcome_reason'])
    # recovered: the time is when the error entered the band for good
    card = offline_flight('case1', 'masmc')[1]
    assert card['outcome_time_s'] == pytest.approx(14.0 + card['recovery_time_s'])


def test_a_flight_without_faults_has_no_fault_outcome():
    _, card = fly(hover_case('calm', [], duration_s=2.0))
    assert card['outcome'] == 'no_fault' and card['faults'] == []
    assert card['recovery_time_s'] is None and card['outcome_time_s'] is None


def test_diverged_flight_ends_with_strict_json(tmp_path, capsys):
    # 1000 rad/s on every axis with a 10 ms RK4 step: the cross-coupling terms of eq. 1
    # (about 7e5 rad/s^2) grow faster than the integrator can follow and overflow.
    case = tmp_path / 'spin.yaml'
    case.write_text(yaml.safe_dump(hover_case('spin', [], duration_s=5.0, height_m=100.0,
                                              euler_rate_rad_s=[1000.0] * 3)))
    flight = tmp_path / 'slow.yaml'
    flight.write_text('/**:\n  ros__parameters:\n    physics_rate_hz: 100.0\n'
                      '    attitude_rate_hz: 100.0\n    position_rate_hz: 100.0\n')
    assert main(['sim', '--case', str(case), '--flight', str(flight), '--json']) == 0
    card = strict_json(json.loads(capsys.readouterr().out))
    assert card['outcome'] == 'diverged' and 'not finite' in card['outcome_reason']
    assert card['outcome_time_s'] < 5.0 and card['sim_time_s'] < 5.0
    assert card['finite'] is False
    # Exit status: 0 for a flight that ran, 1 with --fail-on-loss.
    assert main(['sim', '--case', str(case), '--flight', str(flight),
                 '--fail-on-loss']) == 1


def test_fail_on_loss_passes_a_recovered_flight(capsys):
    assert main(['sim', '--case', 'case1', '--controller', 'masmc', '--fail-on-loss']) == 0
    assert 'recovered' in capsys.readouterr().out


def test_termination_rule():
    state = [0.0] * 12
    healthy = (1.0,) * 4

    def end(state, forces=healthy):
        return end_of_flight(state, forces, state)

    assert end(state) is None
    state[2] = -0.5 * GROUND_TOLERANCE_M      # touching the ground is not a crash
    assert end(state) is None
    state[2] = -2 * GROUND_TOLERANCE_M
    assert end(state)[0] == 'crashed'
    state[2] = 0.0
    assert end(state, (1.0, math.nan, 1.0, 1.0))[0] == 'diverged'
    state[7] = math.inf
    assert 'state[7]' in end(state)[1]
    # Finite values whose sum overflows are not a divergence.
    assert end([1e308] * 12) is None


def test_lost_attitude_and_lost_altitude_are_named_with_their_time():
    from quad_ftc.core.sim.flight_log import FlightLog
    n = 1000
    t = np.arange(n) * 0.002
    state = np.zeros((n, 12))
    state[:, 2] = 5.0
    ref = np.zeros((n, 3))
    ref[:, 2] = 5.0
    log = FlightLog(t, state, ref, np.zeros((n, 3)), np.full((n, 4), 1.6), np.ones((n, 4)),
                    np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3)), regulates_xy=False)
    log.effectiveness[500:, 1] = 0.5
    log.state[700:, 2] = 5.0 - ALTITUDE_LOSS_M - 0.01     # sinks, stays level
    from quad_ftc.core.model.vehicle import load_vehicle
    card = scorecard(log, load_vehicle(), 'synthetic', 'masmc')
    assert card['outcome'] == 'lost_altitude' and card['outcome_time_s'] == t[700]
    log.state[800:, 3] = np.radians(ATTITUDE_LOSS_DEG + 1.0)   # and then rolls over
    card = scorecard(log, load_vehicle(), 'synthetic', 'masmc')
    assert card['outcome'] == 'lost_attitude' and card['outcome_time_s'] == t[800]
    assert str(ATTITUDE_LOSS_DEG)[:2] in card['outcome_reason']


# -- fault shapes ------------------------------------------------------------------------

def test_several_rotors_failing_on_one_tick_are_one_event():
    log, card = fly(hover_case('simultaneous', [{'rotor': 2, 'loss': 0.3, 'onset_s': 4.0},
                                                {'rotor': 3, 'loss': 0.2, 'onset_s': 4.0}]))
    (event,) = card['faults']
    assert event['kind'] == 'fault' and event['onset_s'] == 4.0
    assert event['rotors'] == [2, 3]
    assert event['losses'] == pytest.approx([0.3, 0.2], abs=1e-12)
    assert card['recovery_time_s'] is not None and card['outcome'] == 'recovered'


@pytest.mark.parametrize('onset_s, ramp_s', [(4.0, 1.0), (4.0, 0.01), (0.0, 0.5)])
def test_a_ramped_fault_has_its_onset_and_its_full_loss(onset_s, ramp_s):
    log, card = fly(hover_case('ramp', [{'rotor': 2, 'loss': 0.5, 'onset_s': onset_s,
                                         'ramp_s': ramp_s}]))
    (event,) = card['faults']
    assert event['onset_s'] == onset_s             # the schedule's, not one tick late
    assert event['losses'] == [pytest.approx(0.5, abs=1e-12)]   # the whole drop
    assert event['ramp_s'] == pytest.approx(ramp_s, abs=1e-9)
    k0 = int(round(onset_s / 0.002))
    assert np.all(log.effectiveness[:k0 + 1, 1] == 1.0)   # the ramp starts from no loss


def test_two_faults_a_tick_apart_do_not_make_an_instant_recovery():
    _, card = fly(hover_case('stagger', [{'rotor': 2, 'loss': 0.3, 'onset_s': 4.0},
                                         {'rotor': 3, 'loss': 0.3, 'onset_s': 4.002}]))
    first, second = card['faults']
    assert (first['onset_s'], second['onset_s']) == (4.0, 4.002)
    # The first event's window is one tick: too short to call anything settled.
    assert first['attitude_recovery_time_s'] is None
    # The headline runs from the first fault until the error settles after both.
    assert card['recovery_time_s'] == pytest.approx(
        0.002 + second['attitude_recovery_time_s'], abs=1e-9)
    assert card['recovery_time_s'] > 0.5


def test_a_fault_that_ends_is_an_event_and_masmc_pays_for_its_learned_bias():
    faults = [{'rotor': 2, 'loss': 0.3, 'onset_s': 3.0, 'end_s': 8.0}]
    cards = {law: fly(hover_case('ends', faults, duration_s=14.0), law)[1]
             for law in ('nasmc', 'masmc')}
    for card in cards.values():
        onset, removal = card['faults']
        assert (onset['kind'], removal['kind']) == ('fault', 'fault_end')
        assert removal['onset_s'] == 8.0 and removal['rotors'] == [2]
        assert removal['losses'] == [pytest.approx(0.3, abs=1e-12)]
        assert removal['attitude_recovery_time_s'] is not None
    # The finding: the network's learned fault estimate is wrong the moment the fault goes,
    # so MASMC's transient after the removal is larger and longer than NASMC's.
    n_end, m_end = cards['nasmc']['faults'][1], cards['masmc']['faults'][1]
    assert m_end['peak_attitude_error_deg'] > 1.1 * n_end['peak_attitude_error_deg']
    assert m_end['attitude_recovery_time_s'] > 2.0 * n_end['attitude_recovery_time_s']


def test_a_fault_at_t0_has_no_pre_fault_metrics():
    _, card = fly(hover_case('at_zero', [{'rotor': 2, 'loss': 0.3, 'onset_s': 0.0}]))
    assert card['faults'][0]['onset_s'] == 0.0
    for axis in ('roll', 'pitch', 'yaw'):
        assert card[f'{axis}_rmse_pre_fault_deg'] is None
        assert card[f'{axis}_peak_error_pre_fault_deg'] is None
    assert card['roll_rmse_post_fault_deg'] > 0.0
    strict_json(card)


def test_a_fault_after_the_end_of_the_flight_is_refused(tmp_path, capsys):
    case = tmp_path / 'late.yaml'
    case.write_text(yaml.safe_dump(hover_case('late', [{'rotor': 2, 'loss': 0.3,
                                                        'onset_s': 12.0}])))
    assert main(['sim', '--case', str(case)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert 'faults[0].onset_s' in err and 'not before the end of the flight' in err


def test_fault_events_of_a_synthetic_effectiveness_series():
    from types import SimpleNamespace
    eff = np.ones((20, 4))
    eff[5:, 0] = 0.5                        # step on rotor 1 at tick 5
    eff[10:, 1] = np.linspace(0.9, 0.6, 4).tolist() + [0.6] * 6   # ramp: 9 -> 13
    eff[15:, 0] = 1.0                       # rotor 1's fault ends at 15
    log = SimpleNamespace(effectiveness=eff, t_s=np.arange(20) * 0.002)
    events = fault_events(log)
    assert [(e['kind'], e['onset_k'], e['rotors']) for e in events] == [
        ('fault', 5, [1]), ('fault', 9, [2]), ('fault_end', 15, [1])]
    assert events[1]['losses'] == [pytest.approx(0.4)]
    assert events[1]['ramp_s'] == pytest.approx(4 * 0.002)
    assert events[2]['losses'] == [pytest.approx(0.5)]


def test_a_fault_and_a_fault_end_on_one_tick_are_scored_each_to_the_next_instant():
    # Found by the property test: rotor 1 at half effectiveness until 0.5 s while a total
    # loss ramps in on it from 0.25 s. At 0.5 s the product rises (one fault ends) and keeps
    # falling (the ramp): a fault and a fault end on one tick, whose window up to "the next
    # event" was empty (the scorer raised on its peak).
    log, card = fly(hover_case('same_tick', [
        {'rotor': 1, 'loss': 1.0, 'onset_s': 0.25, 'ramp_s': 0.5},
        {'rotor': 1, 'loss': 0.5, 'onset_s': 0.0, 'end_s': 0.5}], duration_s=1.0))
    events = card['faults']
    same = [e for e in events if e['onset_s'] == pytest.approx(0.5)]
    assert sorted(e['kind'] for e in same) == ['fault', 'fault_end']
    # Both are scored over [0.5 s, 1 s): the same window, so the same peak, a real number.
    peaks = {e['peak_attitude_error_deg'] for e in same}
    assert len(peaks) == 1 and math.isfinite(peaks.pop())
    strict_json(card)


def test_the_first_tilt_beyond_the_bound_is_found_in_chunks_as_in_one_pass():
    # flight_outcome looks for the first suspect tick beyond 60 deg in chunks doubling from
    # 64: the same tick and angle as one pass over every tick, since a tick's angle does not
    # depend on its chunk (to the bit). A px4_sitl flight of MASMC loses attitude early, and
    # every tick after is a suspect.
    from quad_ftc.core.model.vehicle import load_vehicle
    from quad_ftc.core.score.metrics import thrust_axis_error_deg
    from quad_ftc.core.sim.world import load_world
    vehicle = load_vehicle()
    log, wall_s = run_case(load_case('case2'), load_controller('masmc'), load_flight(),
                           vehicle, world=load_world('px4_sitl'), entropy=(1,))
    card = scorecard(log, vehicle, 'case2', 'masmc', wall_s)
    assert card['outcome'] == 'lost_attitude'
    tilt = thrust_axis_error_deg(log.state, log.attitude_ref_rad)
    difference = log.state[:, 3:6] - log.attitude_ref_rad   # wrapped the short way round
    difference = np.where(np.abs(difference) > np.pi,
                          np.mod(difference + np.pi, 2.0 * np.pi) - np.pi, difference)
    errors = np.abs(np.degrees(difference))
    suspect = np.flatnonzero(~(errors[:, 0] + errors[:, 1] + errors[:, 2] <= ATTITUDE_LOSS_DEG))
    first = suspect[np.flatnonzero(tilt[suspect] > ATTITUDE_LOSS_DEG)[0]]
    assert card['outcome_time_s'] == float(log.t_s[first])
    assert f'thrust axis {tilt[first]:.1f} deg' in card['outcome_reason']
    assert len(suspect) > 1000   # the chunks are many
    for start, stop in ((0, 64), (64, 192), (192, 448), (448, len(suspect))):
        part = suspect[start:stop]
        assert np.array_equal(thrust_axis_error_deg(log.state[part], log.attitude_ref_rad[part]),
                              tilt[part])
