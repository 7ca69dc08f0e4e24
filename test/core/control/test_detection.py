"""The fault detector: the measured wrench, filters and fit, the threshold, alarms, isolation."""

import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from quad_ftc.core.control.detection import (butterworth2, DetectorParams, DetectorWorld,
                                             effectiveness_noise_sigma, FaultDetector)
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
                     detector.total_loss_rotor, detector.measured_n.copy()))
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
    assert detector.measured_n == pytest.approx(delivered, abs=5e-3)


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
    assert detector.measured_n == pytest.approx((2.1, 0.0, 2.1, 2.9), abs=0.02)


def _expected_estimate(params, remaining, n):
    """Compute the estimate after a step to ``remaining`` at a constant command, by hand.

    The delivered thrust steps, the Butterworth low-pass filters it (the modelled thrust is
    constant, its filter at rest), and the fit is the exponential mean of their ratio from
    a healthy prior (the small regularising weight aside).
    """
    b0, b1, b2, a1, a2 = butterworth2(params.filter_cutoff_hz, DT_S)
    lam = math.exp(-DT_S / params.time_constant_s)
    u = [1.0, 1.0] + [remaining] * n
    y = [1.0, 1.0]
    e = [1.0]
    for k in range(2, n + 2):
        y.append(b0 * u[k] + b1 * u[k - 1] + b2 * u[k - 2] - a1 * y[k - 1] - a2 * y[k - 2])
        e.append(lam * e[-1] + (1.0 - lam) * y[-1])
    return e[1:]


@pytest.mark.parametrize('model', tuple(PLANTS))
def test_the_fit_follows_a_loss_through_the_filter_and_its_time_constant(vehicle, model):
    # Open loop, constant hover commands, rotor 3 at 60 % from tick 10: the vehicle starts
    # to pitch (the measurement does not mind), and the estimate follows the low-pass and
    # the fit's exponential mean of the ratio (the regularising weight: under 0.01).
    hover = (vehicle.hover_thrust_n / 4.0,) * 4
    n = 10 + 150
    eff = [(1.0,) * 4] * 10 + [(1.0, 1.0, 0.6, 1.0)] * 150
    params = DetectorParams()
    _, rows = _fly_open_loop(vehicle, model, lambda k: hover, eff, params)
    expected = _expected_estimate(params, 0.6, 150)
    # Row k holds the fit up to the tick [k-1, k): the loss shows from row 11 on, which is
    # expected[0].
    for ticks in (2, 5, 10, 20, 40):
        assert rows[10 + ticks][0][2] == pytest.approx(expected[ticks - 1], abs=0.01)
    assert rows[n - 1][0][2] == pytest.approx(0.6, abs=2e-3)
    assert max(abs(rows[n - 1][0][i] - 1.0) for i in (0, 1, 3)) < 1e-3


def test_alarm_isolation_and_total_loss_with_their_persistence(vehicle):
    hover = (vehicle.hover_thrust_n / 4.0,) * 4
    params = DetectorParams()
    eff = [(1.0,) * 4] * 10 + [(1.0, 0.0, 1.0, 1.0)] * 60
    detector, rows = _fly_open_loop(vehicle, 'rigid_body', lambda k: hover, eff, params)
    n = round(params.persistence_s / DT_S)
    alarm_at = next(k for k, r in enumerate(rows) if r[1][1])
    total_at = next(k for k, r in enumerate(rows) if r[3])
    # The estimate by hand crosses 1 - alarm_loss, then total_loss_effectiveness; each
    # condition is held for the persistence (the ideal world: the floor is the threshold).
    expected = _expected_estimate(params, 0.0, 60)
    below_alarm = next(j for j, e in enumerate(expected) if e < 1.0 - params.alarm_loss)
    below_total = next(j for j, e in enumerate(expected)
                       if e < params.total_loss_effectiveness)
    assert alarm_at == pytest.approx(11 + below_alarm + n - 1, abs=1.5)
    assert total_at == pytest.approx(11 + below_total + n - 1, abs=1.5)
    assert (total_at - 10) * DT_S < 0.05   # well inside the 50 ms median
    assert rows[-1][2] == 2 and rows[-1][3] == 2 and list(rows[-1][1]) == [0, 1, 0, 0]
    assert all(r[2] == 0 and r[3] == 0 for r in rows[:alarm_at])


def test_the_low_pass_is_a_unit_gain_butterworth(vehicle):
    # |H(e^jwT)| = 1 at 0 Hz and 1/sqrt(2) at the cutoff (prewarped bilinear transform).
    b0, b1, b2, a1, a2 = butterworth2(25.0, DT_S)
    for f_hz, gain in ((0.0, 1.0), (25.0, 1.0 / math.sqrt(2.0))):
        z = complex(math.cos(2 * math.pi * f_hz * DT_S), math.sin(2 * math.pi * f_hz * DT_S))
        h = (b0 + b1 / z + b2 / z ** 2) / (1.0 + a1 / z + a2 / z ** 2)
        assert abs(h) == pytest.approx(gain, rel=1e-9)
    with pytest.raises(ValueError, match='Nyquist'):
        butterworth2(250.0, DT_S)


def test_the_threshold_is_the_imu_noise_density_through_the_chain(vehicle):
    # A vehicle at rest on hover commands, the IMU's white noise alone (px4_sitl's
    # densities x 5, to be far above rounding): the fit's raw ratio scatters with the
    # sigma the formula gives from the densities, and the threshold is k of them.
    gyro_density, accel_density = 5 * 1.8665e-4, 5 * 1.86e-3
    world = DetectorWorld(has_imu=True, gyro_noise_density_rad_s_rthz=gyro_density,
                          accel_noise_density_m_s2_rthz=accel_density)
    params = DetectorParams()
    sigma = effectiveness_noise_sigma(params, vehicle, DT_S, gyro_density, accel_density)
    detector = FaultDetector(params, vehicle, DT_S, 'rigid_body', world)
    assert detector.noise_sigma == sigma
    assert detector.alarm_loss == max(params.alarm_loss, params.threshold_sigmas * sigma)
    rng = np.random.default_rng(7)
    n = 15000
    gyro = rng.standard_normal((n, 3)) * gyro_density / math.sqrt(DT_S)
    accel = rng.standard_normal((n, 3)) * accel_density / math.sqrt(DT_S)
    accel[:, 2] += vehicle.gravity_m_s2
    at_rest = (0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    hover = (vehicle.hover_rotor_thrust_n,) * 4
    ratios = np.empty((n, 4))
    for k in range(n):
        detector.update(at_rest, HOVER, hover, tuple(gyro[k]) + tuple(accel[k]))
        ratios[k] = detector.fit[0] / detector.fit[1]
    # Rotor 1's row of the mixer is every rotor's, up to signs: the same sigma for all.
    assert np.std(ratios[500:], axis=0) == pytest.approx([sigma] * 4, rel=0.1)
    assert sigma == pytest.approx(5 * effectiveness_noise_sigma(
        params, vehicle, DT_S, 1.8665e-4, 1.86e-3), rel=1e-12)


def test_the_rotor_model_is_the_worlds_lag_and_delay(vehicle):
    # Open loop at rest with a rotor lag and a two-tick command delay: a step of rotor 1's
    # command reaches the model's speed two ticks later and then as the plant's lag,
    # w = w_c + (w_0 - w_c) e^(-t / tau_up).
    tau_up = 0.0125
    world = DetectorWorld(rotor_time_constant_up_s=tau_up, rotor_time_constant_down_s=0.025,
                          command_delay_ticks=2)
    detector = FaultDetector(DetectorParams(), vehicle, DT_S, 'rigid_body', world)
    b = vehicle.thrust_coefficient_n_s2
    hover = vehicle.hover_rotor_thrust_n
    w0, w_cmd = math.sqrt(hover / b), math.sqrt(2.0 * hover / b)
    at_rest = (0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    speeds = []
    for k in range(8):
        command = (2.0 * hover if k >= 1 else hover, hover, hover, hover)
        detector.update(at_rest, HOVER, command)
        speeds.append(detector.speeds[0])
    # Update k is given the command of tick k-1 and fits tick k-1, over which the command
    # of tick k-1-2 acts (the plant's world_actuate): the step, tick 0's command (given
    # to update 1), acts over tick 2, fitted by update 3.
    assert speeds[:3] == pytest.approx([w0] * 3, rel=1e-12)
    for k in range(3, 8):
        assert speeds[k] == pytest.approx(
            w_cmd + (w0 - w_cmd) * math.exp(-(k - 2) * DT_S / tau_up), rel=1e-12)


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
    with pytest.raises(ValueError, match='Nyquist'):
        FaultDetector(DetectorParams(filter_cutoff_hz=300.0), vehicle, DT_S)
    with pytest.raises(ValueError, match='IMU'):
        FaultDetector(DetectorParams(), vehicle, DT_S, 'rigid_body',
                      DetectorWorld(has_imu=True)).update(HOVER + [0.0], HOVER, (1.0,) * 4)
    assert np.all(FaultDetector(DetectorParams(), vehicle, DT_S).estimate == 1.0)
