"""A world flight's measured-vs-true errors: the compiled pass equals the NumPy expressions.

``metrics.measurement_errors`` takes the compiled pass in a process that flies and the
NumPy expressions in one that does not (the bag scorer, numba-free): one scorecard either
way, to the bit, on a px4_sitl flight and on values where an order of operations would show
(NaN, inf, -0.0, angles of many turns).
"""

import numpy as np
import pytest
from quad_ftc.core.jit import compiled_in_process, JIT_ENABLED
from quad_ftc.core.model.frames import quaternion_to_euler_arrays
from quad_ftc.core.model.rotation import euler_to_quaternion
from quad_ftc.core.model.vehicle import load_vehicle
from quad_ftc.core.score import metrics
from quad_ftc.core.sim.runner import run_case
from quad_ftc.core.sim.scenario import load_case, load_controller, load_flight
from quad_ftc.core.sim.world import load_world

pytestmark = pytest.mark.skipif(not JIT_ENABLED, reason='without numba only NumPy runs')


def _compiled_columns(*views):
    columns = np.empty((4, len(views[1])))
    metrics._measurement_error_pass(*views, columns)
    return columns


def _same_columns(*views):
    with np.errstate(all='ignore'):
        reference = metrics.measurement_error_columns(*views)
    compiled = _compiled_columns(*views)
    # To the bit, NaN where NaN (uint64 views: the sign of a zero and a NaN's bits count).
    return all(np.array_equal(np.asarray(reference[name]).view(np.uint64), row.view(np.uint64))
               for name, row in zip(metrics.MEASUREMENT_UNITS, compiled))


def _views(log):
    return (log.measured_state, log.state, log.measured_quaternion_xyzw,
            log.true_quaternion_xyzw)


@pytest.fixture(scope='module')
def px4_flight():
    log, _ = run_case(load_case('case2'), load_controller('masmc'), load_flight(),
                      load_vehicle(), world=load_world('px4_sitl'), entropy=(1,))
    return log


def test_a_px4_sitl_flight_scores_the_same_either_way(px4_flight):
    log = px4_flight
    assert compiled_in_process()   # this process flew: the scorecard took the kernel
    assert not log.state.flags.c_contiguous   # the kernel's log: views of one table
    assert _same_columns(*_views(log))
    assert _same_columns(*(np.ascontiguousarray(view) for view in _views(log)))
    card = metrics.measurement_errors(log)
    assert 0.0 < card['measured_attitude_error_rms_deg'] < card['measured_attitude_error_max_deg']


def test_the_quaternions_are_the_logged_attitudes(px4_flight):
    # The logged quaternions convert to the logged Euler angles, so their angle is the
    # rotation between the logged attitudes: the Euler angles' own quaternions give it too,
    # but for the round trip's last bits.
    log = px4_flight
    for xyzw, state in ((log.measured_quaternion_xyzw, log.measured_state),
                        (log.true_quaternion_xyzw, log.state)):
        assert np.allclose(np.linalg.norm(xyzw, axis=1), 1.0, rtol=0.0, atol=1e-15)
        roll, pitch, yaw = quaternion_to_euler_arrays(*xyzw.T)
        assert np.array_equal(np.column_stack([roll, pitch, yaw]), state[:, 3:6])
    from_euler = metrics.attitude_difference_deg(
        *(np.array([euler_to_quaternion(*angles) for angles in state[:, 3:6]])
          for state in (log.measured_state, log.state)))
    logged = metrics.attitude_difference_deg(log.measured_quaternion_xyzw,
                                             log.true_quaternion_xyzw)
    # A quaternion round trip moves an attitude by a few 1e-16 rad: 1e-13 deg is 20 of them.
    assert np.max(np.abs(from_euler - logged)) < 1e-13
    assert np.median(logged) > 1e-3   # the noise: degrees of 1e-2, far above that tolerance


def test_odd_values_give_the_same_errors():
    rng = np.random.default_rng(22)
    measured, true = rng.normal(0.0, 20.0, (2, 30_000, 12))
    measured_xyzw, true_xyzw = rng.normal(0.0, 1.0, (2, 30_000, 4))   # of any norm
    odd = np.array([np.nan, np.inf, -np.inf, -0.0, 0.0, 1e300, -1e-310])
    for array in (measured, true, measured_xyzw, true_xyzw):
        cells = rng.integers(0, array.size, 600)
        array.flat[cells] = odd[rng.integers(0, len(odd), 600)]
    assert _same_columns(measured, true, measured_xyzw, true_xyzw)
    assert _same_columns(np.zeros((0, 12)), np.zeros((0, 12)), np.zeros((0, 4)),
                         np.zeros((0, 4)))


def test_a_rotation_of_a_known_angle():
    # About x by 0.3 deg, from q and from -2 q (sign and norm do not count).
    half = np.radians(0.3) / 2.0
    a = np.array([[0.0, 0.0, 0.0, 1.0]] * 2)
    b = np.array([[np.sin(half), 0.0, 0.0, np.cos(half)],
                  [-2.0 * np.sin(half), 0.0, 0.0, -2.0 * np.cos(half)]])
    assert np.allclose(metrics.attitude_difference_deg(a, b), 0.3, rtol=1e-14, atol=0.0)
