"""active_ftc offline: the issue's targets on cases 5-6, and the detector on cases 1-4."""

import functools

from conftest import offline_flight
import numpy as np
import pytest
from quad_ftc.core.model.vehicle import load_vehicle
from quad_ftc.core.score.metrics import LOSS_OUTCOMES, scorecard
from quad_ftc.core.sim.runner import run_case
from quad_ftc.core.sim.scenario import case_from_mapping, config_dir, load_controller, load_flight
import yaml


@functools.lru_cache(maxsize=None)
def _hover_loss(rotor, loss, law):
    """Case 5 with another fault: ``loss`` on ``rotor`` at 5 s, 20 s of flight."""
    data = yaml.safe_load((config_dir() / 'cases' / 'case5.yaml').read_text())
    data.update(name=f'hover_{rotor}_{loss}', duration_s=20.0,
                faults=[{'rotor': rotor, 'loss': loss, 'onset_s': 5.0}])
    vehicle = load_vehicle()
    log, wall_s = run_case(case_from_mapping(data, '<test>'), load_controller(law),
                           load_flight(), vehicle)
    return log, scorecard(log, vehicle, data['name'], law, wall_s,
                          has_network=law != 'nasmc')


@pytest.mark.slow
@pytest.mark.parametrize('case', ('case5', 'case6'))
def test_active_ftc_survives_the_total_loss_of_a_rotor(case):
    log, card = offline_flight(case, 'active_ftc')
    assert card['outcome'] in ('recovered', 'degraded'), card['outcome_reason']
    (fault,) = card['faults']
    # Never more than 1 m below the reference; back within 0.3 m (3-D) 10 s after the fault
    # and there to the end (the recovery time is to the end of the flight).
    assert fault['altitude_drop_m'] < 1.0
    assert fault['position_recovery_time_s'] is not None
    assert card['position_recovery_time_s'] <= 10.0
    t, onset = log.t_s, fault['onset_s']
    error = np.linalg.norm(log.state[:, 0:3] - log.position_ref_m, axis=1)
    assert np.max(error[t >= onset + 10.0]) < 0.3
    # The detector isolated the right rotor within a few ticks, and the law switched.
    assert fault['isolated_rotor'] == fault['rotors'][0] and fault['isolated_correctly']
    assert fault['detection_delay_s'] <= 0.01
    assert card['reduced_attitude_from_s'] - onset <= 0.02
    assert card['false_alarms'] == 0
    # It flies by spinning: the yaw rate ends near the relaxed hover's 25 rad/s.
    assert 20.0 < abs(log.state[-1, 11]) < 35.0


@pytest.mark.parametrize('case', ('case5', 'case6'))
@pytest.mark.parametrize('law', ('nasmc', 'masmc'))
def test_the_paper_laws_alone_are_lost(case, law):
    _, card = offline_flight(case, law)
    assert card['outcome'] in LOSS_OUTCOMES, card['outcome_reason']
    assert card['outcome_time_s'] - card['faults'][0]['onset_s'] < 1.0


@pytest.mark.slow
@pytest.mark.parametrize('case', ('case1', 'case2', 'case3', 'case4'))
def test_on_the_paper_cases_the_detector_watches_and_masmc_flies(case):
    active, card = offline_flight(case, 'active_ftc')
    masmc, _ = offline_flight(case, 'masmc')
    # No partial loss of the paper is near total: MASMC flies throughout, to the bit.
    assert card['reduced_attitude_from_s'] is None
    assert np.array_equal(active.state, masmc.state)
    assert np.array_equal(active.rotor_force_cmd_n, masmc.rotor_force_cmd_n)
    # No false alarm, the waypoint steps of cases 3-4 (26 deg attitude errors) included.
    assert card['false_alarms'] == 0
    for fault in card['faults']:
        assert fault['isolated_rotor'] == fault['rotors'][0]
        assert fault['detection_delay_s'] <= 0.01
        # Partial losses to within 0.2 % of effectiveness, 0.5 s after the onset on (case 2
        # flies a 1.2x inertia the detector does not know: its torques read 1/1.2 low, which
        # shows during manoeuvres only).
        assert fault['effectiveness_estimate_error'] < 2e-3
    assert card['effectiveness_estimate_rmse'] < (5e-3 if case == 'case2' else 1e-4)


@pytest.mark.slow
@pytest.mark.parametrize('loss', (0.75, 0.85, 0.95))
def test_beyond_what_masmc_holds_active_ftc_keeps_the_vehicle(loss):
    # With 6 N rotors MASMC cannot balance the yaw torque once a rotor keeps less than
    # (m g / 4) / 6 N = 27 % of its thrust: from a 0.75 loss on it is lost; active_ftc
    # isolates the rotor as near total loss, gives it up and spins.
    _, masmc = _hover_loss(2, loss, 'masmc')
    _, active = _hover_loss(2, loss, 'active_ftc')
    assert masmc['outcome'] in LOSS_OUTCOMES
    assert active['outcome'] in ('recovered', 'degraded'), active['outcome_reason']
    assert active['altitude_drop_m'] < 0.5
    assert active['position_recovery_time_s'] < 5.0
    assert active['faults'][0]['isolated_rotor'] == 2


@pytest.mark.slow
def test_a_partial_loss_is_estimated_and_left_to_masmc():
    # 50 % of rotor 3 in hover: MASMC holds it (the paper's claim); the detector raises an
    # alarm, estimates the loss to within 0.1 % and does not switch.
    log, card = _hover_loss(3, 0.5, 'active_ftc')
    assert card['reduced_attitude_from_s'] is None
    assert card['faults'][0]['effectiveness_estimate_error'] < 1e-3
    assert card['faults'][0]['isolated_rotor'] == 3
    assert np.all(log.detector_alarm[-1] == (0.0, 0.0, 1.0, 0.0))
