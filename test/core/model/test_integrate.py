"""The RK4 step: its order of accuracy, its one-step polynomial, and what it leaves alone.

ODEs with known solutions: x' = -x (x = e^-t), the harmonic oscillator (cos, sin), a
constant rate (exact). The plants' own RK4 tests (test_dynamics, test_rigid_body) check the
same order on the vehicle.
"""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from quad_ftc.core.jit import jit
from quad_ftc.core.model.dynamics import Plant
from quad_ftc.core.model.integrate import rk4_step
from quad_ftc.core.model.rigid_body import RigidBodyPlant


@jit
def _linear(x, inputs, stage, out):
    """Write x' = lambda x, lambda = inputs[0] (each component)."""
    for j in range(x.shape[0]):
        out[j] = inputs[0] * x[j]


@jit
def _oscillator(x, inputs, stage, out):
    """Write (position, velocity)' = (velocity, -omega^2 position), omega = inputs[0] [rad/s]."""
    out[0] = x[1]
    out[1] = -inputs[0] * inputs[0] * x[0]


@jit
def _constant(x, inputs, stage, out):
    """Write x' = inputs (a rate per component)."""
    for j in range(x.shape[0]):
        out[j] = inputs[j]


linear_step = rk4_step(_linear)
oscillator_step = rk4_step(_oscillator)
constant_step = rk4_step(_constant)


def _fly(step, x0, inputs, dt_s, t_end_s):
    x = np.array(x0, dtype=np.float64)
    scratch = np.empty((5, len(x)))
    for _ in range(round(t_end_s / dt_s)):
        step(x, dt_s, inputs, scratch)
    return x


@pytest.mark.parametrize('dt_s', [0.05, 0.02, 0.01])
def test_decay_error_falls_by_16_when_dt_halves(dt_s):
    def error(dt):
        return abs(_fly(linear_step, [1.0], (-1.0,), dt, 1.0)[0] - math.exp(-1.0))

    ratio = error(dt_s) / error(0.5 * dt_s)
    assert ratio == pytest.approx(16.0, rel=0.03)   # 2^4: fourth order


@pytest.mark.parametrize('dt_s', [0.05, 0.02])
def test_oscillator_error_falls_by_16_when_dt_halves(dt_s):
    omega = 2.0
    t_end = 2.0

    def error(dt):
        x = _fly(oscillator_step, [1.0, 0.0], (omega,), dt, t_end)
        return np.hypot(x[0] - math.cos(omega * t_end), x[1] + omega * math.sin(omega * t_end))

    assert error(dt_s) / error(0.5 * dt_s) == pytest.approx(16.0, rel=0.05)
    # At 1 kHz (the plant's step) the error after 2 s is far below anything flown.
    assert error(1e-3) < 1e-11


@settings(max_examples=100, deadline=None)
@given(st.floats(-50.0, 50.0), st.floats(1e-4, 0.1), st.floats(-10.0, 10.0))
def test_one_step_of_a_linear_ode_is_the_rk4_polynomial(rate, dt_s, x0):
    # x' = lambda x: one step multiplies x by 1 + z + z^2/2 + z^3/6 + z^4/24, z = lambda dt.
    x = np.array([x0])
    linear_step(x, dt_s, (rate,), np.empty((5, 1)))
    z = rate * dt_s
    growth = 1.0 + z + z * z / 2.0 + z ** 3 / 6.0 + z ** 4 / 24.0
    assert x[0] == pytest.approx(growth * x0, rel=1e-13, abs=1e-300)


def test_a_constant_rate_is_integrated_exactly():
    x = _fly(constant_step, [0.0, 1.0, -2.0], (0.5, -0.25, 2.0), 0.125, 1.0)
    assert list(x) == [0.5, 0.75, 0.0]   # every operation exact in binary


def test_the_scratch_is_only_work_space_and_each_component_is_its_own():
    # Whatever the scratch holds before, the step is the same; components do not mix.
    a = np.array([1.0, -3.0, 0.5])
    b = a.copy()
    linear_step(a, 0.01, (-2.0,), np.empty((5, 3)))
    linear_step(b, 0.01, (-2.0,), np.full((5, 3), np.nan))
    assert np.array_equal(a, b)
    single = np.array([-3.0])
    linear_step(single, 0.01, (-2.0,), np.empty((5, 1)))
    assert single[0] == a[1]


def test_a_zero_step_changes_nothing():
    x = np.array([0.3, -0.7])
    oscillator_step(x, 0.0, (5.0,), np.empty((5, 2)))
    assert list(x) == [0.3, -0.7]


@pytest.mark.parametrize('plant_class', [Plant, RigidBodyPlant])
def test_each_plant_through_the_one_rk4_step_is_fourth_order(vehicle, plant_class):
    # A tilted, spinning vehicle: compare the end state at dt and dt/2 against dt/8.
    start = [0.0, 0.0, 1.0, 0.3, -0.2, 0.1, 0.5, 0.0, 0.0, 2.0, -1.0, 3.0]
    forces = [1.2, 1.9, 1.5, 1.7]

    def end_state(dt):
        plant = plant_class(vehicle, dt, start)
        for _ in range(round(1.0 / dt)):
            plant.step(forces, [1.0] * 4)
        return plant.state.copy()

    ref = end_state(1e-3 / 8)
    err_1 = np.max(np.abs(end_state(1e-3) - ref))
    err_2 = np.max(np.abs(end_state(5e-4) - ref))
    assert 10.0 < err_1 / err_2 < 22.0   # 2^4 = 16
