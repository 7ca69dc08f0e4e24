"""NASMC, MASMC and the position loop as objects: explicit dt, state and step()/update()."""

import math

import numpy as np
import pytest

from quad_ftc.core.control.attitude import Masmc, Nasmc, sat, SmcParams
from quad_ftc.core.control.interface import Observation
from quad_ftc.core.control.position import AttitudeSetpoint, PositionController, \
    PositionGains, ReferenceSample

INERTIA = (7.5e-3, 7.5e-3, 1.3e-2)
ZERO = (0.0, 0.0, 0.0)


def test_sat_is_the_boundary_layer():
    assert [sat(v) for v in (-3.0, -1.0, -0.2, 0.0, 0.7, 1.0, 9.0)] == \
        [-1.0, -1.0, -0.2, 0.0, 0.7, 1.0, 1.0]


def test_on_the_reference_the_law_gives_the_feedforward_only():
    law = Nasmc(SmcParams(), INERTIA, 0.002)
    torques = law.step(ZERO, ZERO, ZERO, ZERO, (1.0, -2.0, 0.5), (0.1, 0.0, 0.0))
    # u = I (x''_d - d): e = e' = s = 0
    assert list(torques) == pytest.approx([INERTIA[0] * 0.9, INERTIA[1] * -2.0,
                                           INERTIA[2] * 0.5], abs=1e-15)
    assert list(law.switching_gain) == [0.0, 0.0, 0.0]


def test_nasmc_terms_and_gamma_hat_update_by_explicit_euler():
    params = SmcParams()
    law = Nasmc(params, INERTIA, 0.002)
    e, e_dot = 0.01, 0.02
    s = e_dot + 5.0 * e
    torques = law.step((e, 0.0, 0.0), (e_dot, 0.0, 0.0), ZERO, ZERO, ZERO, ZERO)
    # Gamma_hat(0) = 0, so u = I (-c e' - beta s)
    assert torques[0] == pytest.approx(INERTIA[0] * (-5.0 * e_dot - 50.0 * s), rel=1e-12)
    assert law.surface[0] == pytest.approx(s)
    assert law.switching_gain[0] == pytest.approx(0.002 * 150.0 * s)   # eq. 17
    second = law.step((e, 0.0, 0.0), (e_dot, 0.0, 0.0), ZERO, ZERO, ZERO, ZERO)
    assert second[0] == pytest.approx(
        INERTIA[0] * (-5.0 * e_dot - 50.0 * s - 0.002 * 150.0 * s * s), rel=1e-12)


def test_masmc_network_is_the_paper_rbf():
    params = SmcParams()
    law = Masmc(params, INERTIA, 0.002)
    e, e_dot = 0.01, 0.02
    s = e_dot + 5.0 * e
    law.step((e, 0.0, 0.0), (e_dot, 0.0, 0.0), ZERO, ZERO, ZERO, ZERO)
    v = np.array([math.exp(-((e - c) ** 2 + (e_dot - c) ** 2) / (2.0 * b * b))
                  for c, b in zip(params.rbf_centres, params.rbf_widths)])
    assert law.weights[0] == pytest.approx(0.002 * 50.0 * s * v, rel=1e-12)   # eq. 28
    assert law.fault_estimate[0] == 0.0   # W(0) = 0: the first estimate is zero
    law.step((e, 0.0, 0.0), (e_dot, 0.0, 0.0), ZERO, ZERO, ZERO, ZERO)
    assert law.fault_estimate[0] == pytest.approx(0.002 * 50.0 * s * float(v @ v), rel=1e-12)


@pytest.mark.parametrize('law_class', [Nasmc, Masmc])
def test_a_constant_disturbance_on_a_double_integrator(law_class):
    # phi'' = u / I + f with f = 20 rad/s^2 (a 50 % rotor loss is about 24).
    dt, f = 0.002, 20.0
    law = law_class(SmcParams(), INERTIA, dt)
    phi = rate = 0.0
    errors = []
    for _ in range(10000):   # 20 s
        u = law.step((phi, 0.0, 0.0), (rate, 0.0, 0.0), ZERO, ZERO, ZERO, ZERO)[0]
        accel = u / INERTIA[0] + f
        rate += dt * accel
        phi += dt * rate
        errors.append(phi)
    tail = np.abs(errors[-500:])
    if law_class is Masmc:
        # The network learns f: the error goes to zero, the estimate to f.
        assert tail.max() < 1e-4
        assert law.fault_estimate[0] == pytest.approx(f, rel=0.02)
    else:
        # Gamma_hat sat(s) is a growing proportional gain inside |s| < 1: a small
        # residual error f / ((beta + Gamma_hat) c) that shrinks as Gamma_hat grows.
        expected = f / ((50.0 + law.switching_gain[0]) * 5.0)
        assert tail[-1] == pytest.approx(expected, rel=0.05)


def test_masmc_refuses_mismatched_rbf_shapes():
    with pytest.raises(ValueError, match='same length'):
        Masmc(SmcParams(rbf_centres=(0.0, 1.0), rbf_widths=(1.0,)), INERTIA, 0.002)


def _observation(position_m, velocity_m_s, yaw_rad):
    state = tuple(position_m) + (0.0, 0.0, yaw_rad) + tuple(velocity_m_s) + ZERO
    return Observation((0.0,) * 13, state)   # the position loop reads the 12-state


def test_position_loop_hovers_at_the_reference():
    loop = PositionController(PositionGains(), 0.65, 9.81, 0.01)
    hold = ReferenceSample((1.0, 2.0, 3.0), ZERO, ZERO, 0.0)
    sp = loop.update(0.0, _observation((1.0, 2.0, 3.0), ZERO, 0.0), hold)
    assert sp.thrust_n == pytest.approx(0.65 * 9.81) and sp.angles_rad == (0.0, 0.0, 0.0)


def test_position_loop_inversion_eq33():
    loop = PositionController(PositionGains(kp=(1.0, 1.0, 1.0), kd=ZERO, ki=ZERO),
                              0.65, 9.81, 0.01)

    offset = ReferenceSample((1.0, -0.5, 0.0), ZERO, ZERO, 0.0)   # X_bar = 1, Y_bar = -0.5
    sp = loop.update(0.0, _observation(ZERO, ZERO, 0.3), offset)
    assert sp.yaw_used_rad == 0.3   # the yaw eq. 33 inverted with travels with the setpoint
    u1 = 0.65 * math.sqrt(1.0 + 0.25 + 9.81 ** 2)
    assert sp.thrust_n == pytest.approx(u1)
    assert sp.angles_rad[0] == pytest.approx(
        math.asin(0.65 * (1.0 * math.sin(0.3) + 0.5 * math.cos(0.3)) / u1))
    assert sp.angles_rad[1] == pytest.approx(
        math.atan2(math.cos(0.3) - 0.5 * math.sin(0.3), 9.81))
    # A negative X_bar must give a negative pitch (the paper's acos could not).
    back = loop.update(0.0, _observation((2.0, 0.0, 0.0), ZERO, 0.0), offset)
    assert back.angles_rad[1] < 0.0


def test_setpoint_extrapolates_along_its_derivatives():
    sp = AttitudeSetpoint(1.0, (0.1, 0.0, 0.0), (0.2, 0.0, 0.0), (0.4, 0.0, 0.0), 6.0)
    angles, rates, accels = sp.at(1.01)
    assert angles[0] == pytest.approx(0.1 + 0.01 * 0.2 + 0.5 * 0.4 * 0.01 ** 2)
    assert rates[0] == pytest.approx(0.2 + 0.4 * 0.01)
    assert sp.at(1.0)[0] == sp.angles_rad
