"""The fault detector: the measured wrench, the effectiveness fit, alarms and isolation."""

import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from quad_ftc.core.control.detection import DetectorParams, FaultDetector
from quad_ftc.core.model.dynamics import clamp_thrust, Plant
from quad_ftc.core.model.rigid_body import RigidBodyPlant

DT_S = 0.002      # the attitude tick: the detector's step
HOVER = [0.0, 0.0, 1.0] + [0.0] * 9
PLANTS = {'paper': Plant, 'rigid_body': RigidBodyPlant}


def _fly_open_loop(vehicle, model, commands, effectiveness, params=DetectorParams(),
                   start=HOVER):
    """Feed the detector a plant flown with ``commands(k)`` and ``effectiveness(k)``.

    Returns the detector and, per tick, (estimate, alarm, isolated, total_loss, delivered).
    """
    plant = PLANTS[model](vehicle, DT_S / 2, start)
    detector = FaultDetector(params, vehicle, DT_S, model)
    previous = (vehicle.hover_thrust_n / 4.0,) * 4
    rows = []
    for k in range(len(effectiveness)):
        detector.update(plant.odometry_fields(), plant.observed_state(), previous)
        rows.append((detector.estimate.copy(), detector.alarm.copy(), detector.isolated_rotor,
                     detector.total_loss_rotor, detector.delivered_n.copy()))
        previous = commands(k)
        plant.step(previous, effectiveness[k], substeps=2)
    return detector, rows


@pytest.mark.parametrize('model', tuple(PLANTS))
@settings(max_examples=25, deadline=None)
@given(rates=st.lists(st.floats(-4.0, 4.0), min_size=3, max_size=3),
       angles=st.lists(st.floats(-0.6, 0.6), min_size=3, max_size=3),
       forces=st.lists(st.floats(-0.5, 7.0), min_size=4, max_size=4),
       effectiveness=st.lists(st.floats(0.0, 1.0), min_size=4, max_size=4))
def test_one_tick_measures_what_each_rotor_delivered(vehicle, model, rates, angles, forces,
                                                     effectiveness):
    # The commands are held over the tick, so the mean acceleration is exact; the nonlinear
    # terms at mid-tick are off by O(dt^2 |w|^2), well under 5 mN at 4 rad/s.
    start = [0.0, 0.0, 1.0] + angles + [0.3, -0.2, 0.1] + rates
    plant = PLANTS[model](vehicle, DT_S / 2, start)
    detector = FaultDetector(DetectorParams(), vehicle, DT_S, model)
    detector.update(plant.odometry_fields(), plant.observed_state(), forces)
    plant.step(forces, effectiveness, substeps=2)
    detector.update(plant.odometry_fields(), plant.observed_state(), forces)
    delivered = [e * clamp_thrust(f, vehicle.rotor_thrust_max_n)
                 for e, f in zip(effectiveness, forces)]
    assert detector.delivered_n == pytest.approx(delivered, abs=5e-3)


def test_in_spinning_flight_the_measurement_stays_within_a_percent(vehicle):
    # The relaxed hover of a lost rotor 2: 25 rad/s of yaw, body rates along a tilted axis.
    start = [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    plant = RigidBodyPlant(vehicle, DT_S / 2, start)
    plant.state[10:13] = (0.0, 3.4, 25.0)
    forces = (2.1, 0.0, 2.1, 2.9)
    detector = FaultDetector(DetectorParams(), vehicle, DT_S, 'rigid_body')
    detector.update(plant.odometry_fields(), plant.observed_state(), forces)
    plant.step(forces, (1.0, 0.0, 1.0, 1.0), substeps=2)
    detector.update(plant.odometry_fields(), plant.observed_state(), forces)
    assert detector.delivered_n == pytest.approx((2.1, 0.0, 2.1, 2.9), abs=0.02)


@pytest.mark.parametrize('model', tuple(PLANTS))
def test_the_fit_follows_a_loss_with_its_time_constant(vehicle, model):
    # Open loop, constant hover commands, rotor 3 at 60 % from tick 10: the vehicle starts
    # to pitch (the measurement does not mind), and the estimate falls as
    # 0.6 + 0.4 exp(-t / tau_e), the small regularising weight aside (tau_e = 2.5 ticks).
    hover = (vehicle.hover_thrust_n / 4.0,) * 4
    n = 10 + 100
    eff = [(1.0,) * 4] * 10 + [(1.0, 1.0, 0.6, 1.0)] * 100
    params = DetectorParams()
    _, rows = _fly_open_loop(vehicle, model, lambda k: hover, eff, params)
    # Row k holds the fit up to the tick [k-1, k): the loss shows from row 11 on.
    for ticks in (1, 2, 3):
        expected = 0.6 + 0.4 * math.exp(-ticks * DT_S / params.time_constant_s)
        assert rows[10 + ticks][0][2] == pytest.approx(expected, abs=0.01)
    assert rows[n - 1][0][2] == pytest.approx(0.6, abs=1e-3)
    assert max(abs(rows[n - 1][0][i] - 1.0) for i in (0, 1, 3)) < 1e-3


def test_alarm_isolation_and_total_loss_with_their_persistence(vehicle):
    hover = (vehicle.hover_thrust_n / 4.0,) * 4
    params = DetectorParams()
    eff = [(1.0,) * 4] * 10 + [(1.0, 0.0, 1.0, 1.0)] * 60
    detector, rows = _fly_open_loop(vehicle, 'rigid_body', lambda k: hover, eff, params)
    tau, n = params.time_constant_s, round(params.persistence_s / DT_S)
    alarm_at = next(k for k, r in enumerate(rows) if r[1][1])
    total_at = next(k for k, r in enumerate(rows) if r[3])
    # e = exp(-t / tau) after a total loss: below 1 - alarm_loss at tau ln(1 / 0.95), below
    # total_loss_effectiveness at tau ln(1 / 0.35); each held for the persistence.
    first = 11
    assert alarm_at == pytest.approx(first + tau * math.log(1 / 0.95) / DT_S + n - 1, abs=1.5)
    assert total_at == pytest.approx(first + tau * math.log(1 / 0.35) / DT_S + n - 1, abs=1.5)
    assert rows[-1][2] == 2 and rows[-1][3] == 2 and list(rows[-1][1]) == [0, 1, 0, 0]
    assert all(r[2] == 0 and r[3] == 0 for r in rows[:alarm_at])


def test_a_small_loss_raises_no_alarm_and_an_alarm_clears_with_hysteresis(vehicle):
    hover = (vehicle.hover_thrust_n / 4.0,) * 4
    eff = [(1.0, 1.0, 1.0, 0.97)] * 100    # 3 %: below the 5 % alarm
    _, rows = _fly_open_loop(vehicle, 'paper', lambda k: hover, eff)
    assert not any(r[1].any() for r in rows)
    assert rows[-1][0][3] == pytest.approx(0.97, abs=1e-3)
    # 10 % for 0.2 s, then healthy again: the alarm rises, and clears once the loss is
    # back under half the threshold for the persistence.
    eff = [(1.0, 1.0, 1.0, 0.9)] * 100 + [(1.0,) * 4] * 100
    _, rows = _fly_open_loop(vehicle, 'paper', lambda k: hover, eff)
    flags = [bool(r[1][3]) for r in rows]
    assert flags[99] and not flags[-1]
    assert flags.index(True) < 100 and flags[100:].index(False) > 0


def test_a_rotor_that_is_switched_off_keeps_its_estimate(vehicle):
    # The reduced-attitude law commands 0 to a rotor it has given up: the fit then has no
    # information on it and must not drift on measurement noise.
    def commands(k):
        f = vehicle.hover_thrust_n / 4.0
        return (f, f if k < 100 else 0.0, f, f)
    eff = [(1.0, 0.2, 1.0, 1.0)] * 600
    _, rows = _fly_open_loop(vehicle, 'rigid_body', commands, eff)
    assert rows[100][0][1] == pytest.approx(0.2, abs=1e-3)
    assert rows[-1][0][1] == pytest.approx(rows[101][0][1], abs=1e-6)


def test_bad_arguments_are_refused(vehicle):
    with pytest.raises(ValueError, match='detector step'):
        FaultDetector(DetectorParams(), vehicle, 0.0)
    with pytest.raises(ValueError, match='plant model'):
        FaultDetector(DetectorParams(), vehicle, DT_S, 'euler')
    assert np.all(FaultDetector(DetectorParams(), vehicle, DT_S).estimate == 1.0)
