"""The rotation module, function by function: known rotations, round trips, singularities.

In the manner of PX4's AttitudeControlTest: named rotations whose answer is known (identity,
90 and 180 deg about each axis), the ZYX composition built from elementary matrices, round
trips, the gimbal-lock neighbourhood, and hypothesis properties over the whole sphere. The
compiled kernels and their plain source give the same bits (the graph and the bag scorer
rely on it).
"""

import math

from hypothesis import assume, given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from quad_ftc.core.jit import JIT_ENABLED, source
from quad_ftc.core.model import rotation as rot

HALF_PI = 0.5 * math.pi
S45 = math.sqrt(0.5)
angle = st.floats(-math.pi, math.pi)
pitch_away_from_lock = st.floats(-HALF_PI + 1e-3, HALF_PI - 1e-3)
rate = st.floats(-30.0, 30.0)
# A few units in the last place of a value of order 1: what a sum of three products rounds.
ROUNDING = 4e-15


def _rx(a):
    return np.array([[1.0, 0.0, 0.0], [0.0, math.cos(a), -math.sin(a)],
                     [0.0, math.sin(a), math.cos(a)]])


def _ry(a):
    return np.array([[math.cos(a), 0.0, math.sin(a)], [0.0, 1.0, 0.0],
                     [-math.sin(a), 0.0, math.cos(a)]])


def _rz(a):
    return np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0],
                     [0.0, 0.0, 1.0]])


def _hamilton(a, b):
    """Return a (x) b of quaternions (x, y, z, w), written from the definition."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz])


def _skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _unit_quaternion(values):
    q = np.array(values, dtype=np.float64)
    return q / np.linalg.norm(q)


def _matrix(m):
    return np.array(m, dtype=np.float64)


unit_quaternion = st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4).filter(
    lambda v: np.linalg.norm(v) > 0.1).map(_unit_quaternion)


# Named rotations: (roll, pitch, yaw) [rad], quaternion (x, y, z, w), body -> world matrix.
KNOWN = {
    'identity': ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), np.eye(3)),
    'roll 90': ((HALF_PI, 0.0, 0.0), (S45, 0.0, 0.0, S45),
                [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),
    'pitch 90': ((0.0, HALF_PI, 0.0), (0.0, S45, 0.0, S45),
                 [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]),
    'yaw 90': ((0.0, 0.0, HALF_PI), (0.0, 0.0, S45, S45),
               [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
    'roll 180': ((math.pi, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), np.diag([1.0, -1.0, -1.0])),
    'yaw 180': ((0.0, 0.0, math.pi), (0.0, 0.0, 1.0, 0.0), np.diag([-1.0, -1.0, 1.0])),
    'yaw -90': ((0.0, 0.0, -HALF_PI), (0.0, 0.0, -S45, S45),
                [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
}


@pytest.mark.parametrize('name', KNOWN)
def test_known_rotations_have_their_quaternion_and_matrix(name):
    angles, quaternion, matrix = KNOWN[name]
    assert rot.euler_to_quaternion(*angles) == pytest.approx(quaternion, abs=1e-15)
    assert _matrix(rot.euler_to_matrix(*angles)) == pytest.approx(np.array(matrix), abs=1e-15)
    assert _matrix(rot.quaternion_to_matrix(*quaternion)) == pytest.approx(
        np.array(matrix), abs=1e-15)
    if name != 'pitch 90':   # at the gimbal lock roll and yaw split as atan2 likes (below)
        assert rot.quaternion_to_euler(*quaternion) == pytest.approx(angles, abs=1e-15)


def test_the_identity_is_exact():
    assert rot.euler_to_quaternion(0.0, 0.0, 0.0) == (0.0, 0.0, 0.0, 1.0)
    assert rot.quaternion_to_euler(0.0, 0.0, 0.0, 1.0) == (0.0, 0.0, 0.0)
    identity = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    assert rot.quaternion_to_matrix(0.0, 0.0, 0.0, 1.0) == identity
    assert rot.euler_to_matrix(0.0, 0.0, 0.0) == identity
    assert rot.euler_trig(0.0, 0.0, 0.0) == (0.0, 1.0, 0.0, 1.0, 0.0, 1.0)
    v = (0.3, -1.5, 2.0)
    assert rot.rotate(identity, v) == v and rot.rotate_transposed(identity, v) == v
    assert rot.body_z(identity) == (0.0, 0.0, 1.0)
    assert rot.quaternion_normalized(0.0, 0.0, 0.0, 1.0) == (0.0, 0.0, 0.0, 1.0)
    assert rot.euler_rates_to_body_rates(rot.euler_trig(0.0, 0.0, 0.0), v) == v
    assert rot.body_rates_to_euler_rates(rot.euler_trig(0.0, 0.0, 0.0), v) == v


def test_a_quarter_turn_moves_the_axes_where_the_right_hand_says():
    yaw_90 = rot.euler_to_matrix(0.0, 0.0, HALF_PI)
    assert rot.rotate(yaw_90, (1.0, 0.0, 0.0)) == pytest.approx((0.0, 1.0, 0.0), abs=1e-15)
    assert rot.rotate_transposed(yaw_90, (0.0, 1.0, 0.0)) == pytest.approx((1.0, 0.0, 0.0),
                                                                           abs=1e-15)
    # Roll +90 deg (FLU): the left-pointing body y goes up, body z points right (-y).
    roll_90 = rot.quaternion_to_matrix(S45, 0.0, 0.0, S45)
    assert rot.rotate(roll_90, (0.0, 1.0, 0.0)) == pytest.approx((0.0, 0.0, 1.0), abs=1e-15)
    assert rot.body_z(roll_90) == pytest.approx((0.0, -1.0, 0.0), abs=1e-15)
    # Pitch +90 deg: the nose goes down (ENU z up), body z points forward.
    pitch_90 = rot.euler_to_matrix(0.0, HALF_PI, 0.0)
    assert rot.rotate(pitch_90, (1.0, 0.0, 0.0)) == pytest.approx((0.0, 0.0, -1.0), abs=1e-15)
    assert rot.body_z(pitch_90) == pytest.approx((1.0, 0.0, 0.0), abs=1e-15)


@settings(max_examples=200, deadline=None)
@given(angle, angle, angle)
def test_the_euler_matrix_is_rz_ry_rx(roll, pitch, yaw):
    want = _rz(yaw) @ _ry(pitch) @ _rx(roll)
    assert _matrix(rot.euler_to_matrix(roll, pitch, yaw)) == pytest.approx(want, abs=ROUNDING)
    assert _matrix(rot.euler_matrix(rot.euler_trig(roll, pitch, yaw))) == pytest.approx(
        want, abs=ROUNDING)
    # The quaternion of the same angles is the same rotation.
    q = rot.euler_to_quaternion(roll, pitch, yaw)
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=ROUNDING)
    assert _matrix(rot.quaternion_to_matrix(*q)) == pytest.approx(want, abs=ROUNDING)


@settings(max_examples=200, deadline=None)
@given(unit_quaternion)
def test_a_quaternion_matrix_is_a_rotation(q):
    matrix = rot.quaternion_to_matrix(*q)
    r = _matrix(matrix)
    assert r @ r.T == pytest.approx(np.eye(3), abs=ROUNDING)
    assert np.linalg.det(r) == pytest.approx(1.0, abs=ROUNDING)
    # q and -q are one rotation.
    assert _matrix(rot.quaternion_to_matrix(*(-q))) == pytest.approx(r, abs=0.0)
    # It is the sandwich q (v, 0) q*, and body_z is R e3.
    v = np.array([0.3, -0.7, 1.1])
    conjugate = np.array([-q[0], -q[1], -q[2], q[3]])
    sandwich = _hamilton(_hamilton(q, np.append(v, 0.0)), conjugate)
    assert rot.rotate(matrix, tuple(v)) == pytest.approx(sandwich[:3], abs=1e-14)
    assert rot.body_z(matrix) == pytest.approx(r[:, 2], abs=0.0)
    back = rot.rotate_transposed(matrix, rot.rotate(matrix, tuple(v)))
    assert back == pytest.approx(v, abs=1e-14)


@settings(max_examples=300, deadline=None)
@given(angle, pitch_away_from_lock, angle)
def test_euler_quaternion_euler_round_trips(roll, pitch, yaw):
    back = rot.quaternion_to_euler(*rot.euler_to_quaternion(roll, pitch, yaw))
    # +-pi are one angle: compare on the circle.
    for got, want in zip(back, (roll, pitch, yaw)):
        assert math.remainder(got - want, 2.0 * math.pi) == pytest.approx(0.0, abs=1e-12)


@settings(max_examples=300, deadline=None)
@given(unit_quaternion)
def test_quaternion_euler_quaternion_round_trips_up_to_sign(q):
    angles = rot.quaternion_to_euler(*q)
    assert -HALF_PI <= angles[1] <= HALF_PI
    assume(math.cos(angles[1]) > 1e-3)   # the lock's neighbourhood: next two tests
    back = np.array(rot.euler_to_quaternion(*angles))
    sign = 1.0 if np.dot(back, q) >= 0.0 else -1.0
    assert sign * back == pytest.approx(q, abs=1e-12)
    assert _matrix(rot.euler_to_matrix(*angles)) == pytest.approx(
        _matrix(rot.quaternion_to_matrix(*q)), abs=1e-12)


@pytest.mark.parametrize('roll, yaw', [(0.4, -1.1), (-2.9, 3.0)])
@pytest.mark.parametrize('offset', [1e-9, 1e-6, 1e-4, 1e-3])
@pytest.mark.parametrize('sign', [1.0, -1.0])
def test_near_the_gimbal_lock_the_round_trip_loses_what_cos_pitch_divides(roll, yaw, offset,
                                                                          sign):
    # Roll and yaw come from atan2 of arguments of the order of cos(pitch): their rounding
    # (1e-16) becomes an error of 1e-16 / cos(pitch) in the rotation, and no more.
    pitch = sign * (HALF_PI - offset)
    q = rot.euler_to_quaternion(roll, pitch, yaw)
    angles = rot.quaternion_to_euler(*q)
    error = np.abs(_matrix(rot.euler_to_matrix(*angles))
                   - _matrix(rot.quaternion_to_matrix(*q))).max()
    assert error <= 1e-15 / math.cos(pitch)
    assert angles[1] == pytest.approx(pitch, abs=1e-7)   # asin near 1: sqrt(eps)


@pytest.mark.parametrize('sign', [1.0, -1.0])
def test_at_the_gimbal_lock_pitch_and_the_nose_survive(sign):
    # Exactly at |pitch| = 90 deg both atan2 arguments are rounding noise: the roll - yaw
    # split is arbitrary (there is no lock branch, as PX4's Euler-from-DCM has one: adding it
    # would change the flights' numbers). Pitch is exact and so is the body x axis, the
    # only direction the lock leaves defined: R e1 = (0, 0, -sin(pitch)).
    q = rot.euler_to_quaternion(0.4, sign * HALF_PI, -1.1)
    angles = rot.quaternion_to_euler(*q)
    assert angles[1] == sign * HALF_PI
    assert all(math.isfinite(a) for a in angles)
    nose = _matrix(rot.euler_to_matrix(*angles))[:, 0]
    assert nose == pytest.approx(_matrix(rot.quaternion_to_matrix(*q))[:, 0], abs=1e-15)
    assert nose == pytest.approx((0.0, 0.0, -sign), abs=1e-15)


def test_sin_pitch_is_clamped_off_the_unit_sphere():
    # A quaternion a little too long at pitch 90 deg: sin(pitch) > 1 would be NaN.
    x, y, z, w = (1.0 + 1e-9) * np.array(rot.euler_to_quaternion(0.0, HALF_PI, 0.0))
    assert rot.quaternion_to_euler_arguments(x, y, z, w)[2] > 1.0
    assert rot.quaternion_to_euler(x, y, z, w)[1] == HALF_PI
    assert rot.quaternion_to_euler(-x, -y, -z, -w)[1] == HALF_PI
    assert rot.quaternion_to_euler(math.nan, 0.0, 0.0, 1.0)[1] == -HALF_PI   # as documented


@settings(max_examples=200, deadline=None)
@given(angle, pitch_away_from_lock, angle, rate, rate, rate)
def test_the_euler_rate_map_is_the_kinematics(roll, pitch, yaw, droll, dpitch, dyaw):
    # R^T R' = [omega_body]x: differentiate R(phi, theta, psi) along the Euler rates.
    h = 1e-6
    angles = np.array([roll, pitch, yaw])
    rates = np.array([droll, dpitch, dyaw])
    r = _matrix(rot.euler_to_matrix(*angles))
    r_dot = (_matrix(rot.euler_to_matrix(*(angles + h * rates)))
             - _matrix(rot.euler_to_matrix(*(angles - h * rates)))) / (2.0 * h)
    trig = rot.euler_trig(roll, pitch, yaw)
    omega = rot.euler_rates_to_body_rates(trig, tuple(rates))
    assert r.T @ r_dot == pytest.approx(_skew(omega), abs=1e-6 * (1.0 + np.abs(rates).max()))
    # W^-1 W = 1 away from the lock.
    back = rot.body_rates_to_euler_rates(trig, omega)
    scale = 1.0 + np.abs(rates).max() / math.cos(pitch)
    assert back == pytest.approx(tuple(rates), abs=1e-12 * scale)


@pytest.mark.parametrize('pitch', [HALF_PI, -HALF_PI, HALF_PI - 1e-12, HALF_PI + 1e-12,
                                   -HALF_PI + 1e-12])
def test_at_the_gimbal_lock_the_euler_rates_stay_finite(pitch):
    # W is singular there: |cos(pitch)| is held at MIN_COS_PITCH, its sign kept.
    trig = rot.euler_trig(0.2, pitch, 0.3)
    droll, dpitch, dyaw = rot.body_rates_to_euler_rates(trig, (0.0, 1.0, 1.0))
    assert all(math.isfinite(v) for v in (droll, dpitch, dyaw))
    bound = (abs(trig[0]) + abs(trig[1])) / rot.MIN_COS_PITCH
    assert abs(dyaw) <= bound * (1.0 + 1e-15)
    # Pitch just short of +90 deg (cos > 0) and just past it (cos < 0) turn yaw both ways.
    assert math.copysign(1.0, dyaw) == math.copysign(1.0, (trig[0] + trig[1]) * trig[3])


@settings(max_examples=200, deadline=None)
@given(unit_quaternion, rate, rate, rate)
def test_the_quaternion_derivative_is_half_q_times_omega(q, wx, wy, wz):
    q_dot = np.array(rot.quaternion_derivative(*q, wx, wy, wz))
    assert q_dot == pytest.approx(0.5 * _hamilton(q, (wx, wy, wz, 0.0)), abs=1e-14)
    assert np.dot(q, q_dot) == pytest.approx(0.0, abs=1e-13)   # it keeps |q| = 1
    # And R' = R [omega]x (the body rates are body-frame).
    h = 1e-7
    r_dot = (_matrix(rot.quaternion_to_matrix(*(q + h * q_dot)))
             - _matrix(rot.quaternion_to_matrix(*(q - h * q_dot)))) / (2.0 * h)
    r = _matrix(rot.quaternion_to_matrix(*q))
    scale = 1.0 + abs(wx) + abs(wy) + abs(wz)
    assert r_dot == pytest.approx(r @ _skew((wx, wy, wz)), abs=1e-6 * scale)


def test_a_spin_about_z_turns_the_quaternion_about_z():
    q_dot = rot.quaternion_derivative(0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 2.0)
    assert q_dot == (0.0, 0.0, 1.0, -0.0)   # d/dt (0, 0, sin(t), cos(t)) at t = 0


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-10.0, 10.0), min_size=4, max_size=4).filter(
    lambda v: np.linalg.norm(v) > 1e-3))
def test_normalising_keeps_the_direction_and_makes_the_norm_one(values):
    q = np.array(rot.quaternion_normalized(*values))
    # Each component rounds (half an ulp) and so does the norm's own sum and root: a few
    # eps, e.g. 1 - 3.3e-16 for (5.38, 6.36, 2.38, 2.38).
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=2 * np.finfo(float).eps)
    assert q * np.linalg.norm(values) == pytest.approx(values, rel=1e-15, abs=1e-15)


@pytest.mark.skipif(not JIT_ENABLED, reason='numba not in use: one implementation only')
@settings(max_examples=100, deadline=None)
@given(angle, angle, angle, unit_quaternion, rate, rate, rate)
def test_compiled_and_plain_give_the_same_bits(roll, pitch, yaw, q, wx, wy, wz):
    trig = rot.euler_trig(roll, pitch, yaw)
    matrix = rot.quaternion_to_matrix(*q)
    v = (wx, wy, wz)
    calls = [(rot.euler_trig, (roll, pitch, yaw)), (rot.euler_matrix, (trig,)),
             (rot.euler_to_matrix, (roll, pitch, yaw)),
             (rot.euler_to_quaternion, (roll, pitch, yaw)),
             (rot.quaternion_to_euler_arguments, tuple(q)), (rot.quaternion_to_euler, tuple(q)),
             (rot.quaternion_to_matrix, tuple(q)), (rot.body_z, (matrix,)),
             (rot.rotate, (matrix, v)), (rot.rotate_transposed, (matrix, v)),
             (rot.quaternion_normalized, tuple(2.0 * q)),
             (rot.quaternion_derivative, tuple(q) + v),
             (rot.euler_rates_to_body_rates, (trig, v)),
             (rot.body_rates_to_euler_rates, (trig, v))]
    for function, args in calls:
        compiled = np.array(function(*args), dtype=np.float64)
        plain = np.array(source(function)(*args), dtype=np.float64)
        assert np.array_equal(compiled.view(np.int64), plain.view(np.int64)), function.__name__


def test_the_arithmetic_functions_take_arrays_element_by_element():
    rng = np.random.default_rng(5)
    angles = rng.uniform(-3.0, 3.0, (3, 50))
    trig = tuple(f(a) for a in angles for f in (np.sin, np.cos))
    columns = source(rot.euler_matrix)(trig)
    v = tuple(rng.normal(size=(3, 50)))
    rotated = np.array(source(rot.rotate)(columns, v))
    for k in range(50):
        scalar_trig = tuple(float(t[k]) for t in trig)
        want = rot.rotate(rot.euler_matrix(scalar_trig), tuple(float(c[k]) for c in v))
        assert np.array_equal(rotated[:, k], want)
