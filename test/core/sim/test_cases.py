"""The paper's four cases offline, both controllers: its claims, with this vehicle."""

from conftest import offline_flight
import numpy as np
import pytest

from quad_ftc.core.model.dynamics import Z
from quad_ftc.core.score.metrics import fault_onsets, true_fault_term
from quad_ftc.core.sim.runner import run_case
from quad_ftc.core.sim.scenario import load_case, load_controller, load_flight

CASES = ('case1', 'case2', 'case3', 'case4')
CONTROLLERS = ('nasmc', 'masmc')


@pytest.mark.parametrize('case', CASES)
@pytest.mark.parametrize('controller', CONTROLLERS)
def test_every_case_flies_without_nan(case, controller):
    log, card = offline_flight(case, controller)
    assert np.all(np.isfinite(log.state)) and card['finite']
    expected_ticks = round(load_case(case).duration_s * 500)
    assert len(log) == expected_ticks
    assert card['sim_time_s'] == pytest.approx(load_case(case).duration_s)
    # The paper models no rotor limits; the plant clamps thrust to [0, 6 N]. Cases 1-2 never
    # reach the clamp; in cases 3-4 the eq. 34 waypoint steps (a jump in the reference
    # acceleration) make the attitude loop ask for it during a few ticks only.
    clamped = np.mean(np.any((log.rotor_force_cmd_n < 0.0) | (log.rotor_force_cmd_n > 6.0),
                             axis=1))
    assert clamped == 0.0 if case in ('case1', 'case2') else clamped < 1e-3


@pytest.mark.parametrize('case', ('case1', 'case2'))
@pytest.mark.parametrize('controller', CONTROLLERS)
def test_roll_tracking_before_the_fault_is_below_005_deg_rms(case, controller):
    _, card = offline_flight(case, controller)
    assert card['roll_rmse_pre_fault_deg'] < 0.05


@pytest.mark.parametrize('case', ('case1', 'case2'))
def test_masmc_halves_the_post_fault_roll_error_and_recovers_sooner(case):
    _, nasmc = offline_flight(case, 'nasmc')
    _, masmc = offline_flight(case, 'masmc')
    assert masmc['roll_rmse_post_fault_deg'] <= 0.5 * nasmc['roll_rmse_post_fault_deg']
    assert masmc['roll_peak_error_post_fault_deg'] < nasmc['roll_peak_error_post_fault_deg']
    assert masmc['recovery_time_s'] is not None
    # NASMC's Gamma_hat sat(s) leaves a residual error that only shrinks as Gamma_hat grows:
    # within the flight it never settles in the band (None), or later than MASMC.
    assert nasmc['recovery_time_s'] is None or masmc['recovery_time_s'] < \
        nasmc['recovery_time_s']


def test_case2_is_harder_than_case1():
    for controller in CONTROLLERS:
        assert (offline_flight('case2', controller)[1]['roll_peak_error_post_fault_deg']
                > 3 * offline_flight('case1', controller)[1]['roll_peak_error_post_fault_deg'])


@pytest.mark.parametrize('case', ('case3', 'case4'))
@pytest.mark.parametrize('controller', CONTROLLERS)
def test_altitude_dips_at_each_fault_and_recovers(case, controller):
    log, card = offline_flight(case, controller)
    assert [f['onset_s'] for f in card['faults']] == [50.0, 70.0]
    for fault in card['faults']:
        # Half a rotor is lost thrust until the PID integral catches up: a dip, then back.
        assert 0.05 < fault['altitude_drop_m'] <= 0.6
        k = int(round((fault['onset_s'] + 20.0) * 500))
        error = abs(log.position_ref_m[k, Z] - log.state[k, Z])
        assert error <= 0.03, f'{fault["onset_s"]} s fault: {error:.3f} m off after 20 s'


@pytest.mark.parametrize('case', ('case3', 'case4'))
def test_masmc_deviates_less_horizontally_at_the_first_fault(case):
    nasmc = offline_flight(case, 'nasmc')[1]['faults'][0]['horizontal_deviation_m']
    masmc = offline_flight(case, 'masmc')[1]['faults'][0]['horizontal_deviation_m']
    assert masmc < nasmc


def test_masmc_fault_estimate_tracks_the_true_fault_term(vehicle):
    # Case 1: 10 % loss of rotor 2 (on -y) is a positive roll fault term. Once compensated,
    # 0.9 F2 = hover thrust, so the term is L (0.1 / 0.9) (m g / 4) / Ix = 5.43 rad/s^2.
    log, card = offline_flight('case1', 'masmc')
    f = true_fault_term(log, vehicle)[:, 0]
    late = log.t_s > 25.0
    assert f[late].mean() == pytest.approx(0.1 / 0.9 * vehicle.hover_thrust_n / 4
                                           * vehicle.arm_length_m / 7.5e-3, rel=0.02)
    assert log.fault_estimate[late, 0].mean() == pytest.approx(f[late].mean(), rel=0.1)
    assert card['roll_fault_estimate_rmse_rad_s2'] < 1.0
    assert offline_flight('case1', 'nasmc')[1]['roll_fault_estimate_rmse_rad_s2'] is None


def test_faults_are_found_in_the_log_itself():
    log, _ = offline_flight('case4', 'masmc')
    assert fault_onsets(log) == [(25000, 1), (35000, 3)]


def test_the_same_scenario_twice_is_bit_identical(vehicle):
    first, _ = offline_flight('case2', 'masmc')
    again, _ = run_case(load_case('case2'), load_controller('masmc'), load_flight(), vehicle)
    assert first.equals(again)
