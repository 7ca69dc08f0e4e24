"""A world flight's measured-vs-true errors: the compiled pass equals the NumPy expressions.

``metrics.measurement_errors`` takes the compiled pass in a process that flies and the
NumPy expressions in one that does not (the bag scorer, numba-free): one scorecard either
way, to the bit, on a px4_sitl flight and on values where an order of operations would show
(NaN, inf, -0.0, angles of many turns).
"""

import numpy as np
import pytest
from quad_ftc.core.jit import compiled_in_process, JIT_ENABLED
from quad_ftc.core.model.vehicle import load_vehicle
from quad_ftc.core.score import metrics
from quad_ftc.core.sim.runner import run_case
from quad_ftc.core.sim.scenario import load_case, load_controller, load_flight
from quad_ftc.core.sim.world import load_world

pytestmark = pytest.mark.skipif(not JIT_ENABLED, reason='without numba only NumPy runs')


def _compiled_columns(measured, true):
    columns = np.empty((4, len(true)))
    metrics._measurement_error_pass(measured, true, columns)
    return columns


def _same_columns(measured, true):
    with np.errstate(all='ignore'):
        reference = metrics.measurement_error_columns(measured, true)
    compiled = _compiled_columns(measured, true)
    # To the bit, NaN where NaN (uint64 views: the sign of a zero and a NaN's bits count).
    return all(np.array_equal(np.asarray(reference[name]).view(np.uint64), row.view(np.uint64))
               for name, row in zip(metrics.MEASUREMENT_UNITS, compiled))


def test_a_px4_sitl_flight_scores_the_same_either_way():
    log, _ = run_case(load_case('case2'), load_controller('masmc'), load_flight(),
                      load_vehicle(), world=load_world('px4_sitl'), entropy=(1,))
    assert compiled_in_process()   # this process flew: the scorecard took the kernel
    assert not log.state.flags.c_contiguous   # the kernel's log: views of one table
    assert _same_columns(log.measured_state, log.state)
    assert _same_columns(np.ascontiguousarray(log.measured_state),
                         np.ascontiguousarray(log.state))
    card = metrics.measurement_errors(log.measured_state, log.state)
    assert 0.0 < card['measured_attitude_error_rms_deg'] < card['measured_attitude_error_max_deg']


def test_odd_values_give_the_same_errors():
    rng = np.random.default_rng(22)
    measured, true = rng.normal(0.0, 20.0, (2, 30_000, 12))   # angles of several turns
    odd = np.array([np.nan, np.inf, -np.inf, -0.0, 0.0, 1e300, -1e-310])
    for array in (measured, true):
        cells = rng.integers(0, array.size, 600)
        array.flat[cells] = odd[rng.integers(0, len(odd), 600)]
    assert _same_columns(measured, true)
    assert _same_columns(np.zeros((0, 12)), np.zeros((0, 12)))
