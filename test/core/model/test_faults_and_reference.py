"""Fault schedules (eq. 5) and the eq. 34 reference filter."""

import math

import numpy as np
import pytest

from quad_ftc.core.model.faults import FaultSchedule, RotorFault
from quad_ftc.core.sim.reference import FilteredSteps, WaypointReference


def test_a_step_fault_acts_from_its_onset():
    schedule = FaultSchedule([RotorFault(rotor=2, loss=0.5, onset_s=14.0)])
    assert schedule.effectiveness(13.999) == (1.0, 1.0, 1.0, 1.0)
    assert schedule.effectiveness(14.0) == (1.0, 0.5, 1.0, 1.0)
    assert schedule.effectiveness(1e6) == (1.0, 0.5, 1.0, 1.0)


def test_a_ramped_fault_with_an_end():
    fault = RotorFault(rotor=3, loss=0.8, onset_s=1.0, ramp_s=2.0, end_s=5.0)
    assert fault.loss_at(0.5) == 0.0
    assert fault.loss_at(2.0) == pytest.approx(0.4)
    assert fault.loss_at(3.0) == pytest.approx(0.8)
    assert fault.loss_at(4.999) == pytest.approx(0.8)
    assert fault.loss_at(5.0) == 0.0


def test_several_faults_at_once_and_on_one_rotor():
    schedule = FaultSchedule([RotorFault(1, 0.5, 1.0), RotorFault(3, 1.0, 2.0),
                              RotorFault(1, 0.5, 3.0)])
    assert schedule.effectiveness(2.5) == (0.5, 1.0, 0.0, 1.0)
    # Two independent 50 % losses on rotor 1 leave a quarter of its thrust.
    assert schedule.effectiveness(3.5) == (0.25, 1.0, 0.0, 1.0)
    assert schedule.onsets_s() == [1.0, 2.0, 3.0]


def test_filtered_steps_solve_eq34():
    # y'' + 3 y' + 4 y = 4 r; check the ODE with the closed-form derivatives at many t.
    ref = FilteredSteps(0.0, [(5.0, 0.1), (10.0, 0.0), (15.0, -0.1), (20.0, 0.0)])
    for t in np.linspace(0.0, 30.0, 601):
        y, dy, ddy = ref.sample(t)
        r = 0.1 if 5 <= t < 10 else (-0.1 if 15 <= t < 20 else 0.0)
        assert ddy + 3.0 * dy + 4.0 * y == pytest.approx(4.0 * r, abs=1e-12)
        # and dy is the derivative of y (central difference)
        h = 1e-6
        if all(abs(t - s) > 2 * h for s in (5, 10, 15, 20)):
            numeric = (ref.sample(t + h)[0] - ref.sample(t - h)[0]) / (2 * h)
            assert dy == pytest.approx(numeric, abs=1e-7)


def test_filtered_step_starts_at_rest_and_settles():
    ref = FilteredSteps(0.0, [(0.0, 1.0)])
    y, dy, ddy = ref.sample(0.0)
    assert (y, dy) == (0.0, 0.0) and ddy == pytest.approx(4.0)   # wn^2 * step
    y, dy, _ = ref.sample(20.0)
    assert y == pytest.approx(1.0, abs=1e-12) and dy == pytest.approx(0.0, abs=1e-12)
    # zeta = 0.75: overshoot exp(-pi zeta / sqrt(1 - zeta^2)) = 2.84 %
    peak = max(ref.sample(t)[0] for t in np.linspace(0, 10, 10001))
    assert peak - 1.0 == pytest.approx(math.exp(-math.pi * 0.75 / math.sqrt(1 - 0.5625)),
                                       rel=1e-4)


def test_waypoints_are_filtered_per_axis():
    ref = WaypointReference((0.0, 0.0, 0.0), [(0.0, (0.0, 0.0, 1.0)), (10.0, (2.0, 0.0, 1.0))])
    at_start = ref.sample(0.0)
    assert at_start.position_m == (0.0, 0.0, 0.0)
    assert at_start.acceleration_m_s2[2] == pytest.approx(4.0)
    late = ref.sample(40.0)
    assert late.position_m == pytest.approx((2.0, 0.0, 1.0), abs=1e-12)


def test_runtime_loss_changes_round_trip_exactly_and_bad_ones_are_one_line():
    from quad_ftc.core.config.parse import ConfigError
    from quad_ftc.core.model.faults import format_loss_changes, parse_loss_changes
    # Tick stamps in seconds (stamp_to_s of an integer ns): the text gives back the same
    # float, so a replayed change lands on the very tick it was recorded at.
    changes = ((25.19, 2, 0.3), (0.1 + 0.2, 4, 1.0), (25.19, 2, 0.0))
    text = format_loss_changes(changes)
    assert parse_loss_changes(text, 'x:') == tuple(sorted(changes, key=lambda c: c[0]))
    assert parse_loss_changes('', 'x:') == () and format_loss_changes(()) == ''
    for bad, words in (('[[1.0, 5, 0.3]]', 'x: runtime_losses[0][1]: expected one of'),
                       ('[[1.0, 2, 1.5]]', 'x: runtime_losses[0][2]: must be <= 1'),
                       ('[[1.0, 2]]', 'x: runtime_losses[0]: expected [t_s, rotor, loss]'),
                       ('{a: 1}', 'x: runtime_losses: expected a list')):
        with pytest.raises(ConfigError) as error:
            parse_loss_changes(bad, 'x: runtime_losses')
        assert str(error.value).startswith(words) and '\n' not in str(error.value)
