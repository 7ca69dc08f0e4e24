"""Plant and allocation: closed-form checks and properties (docs/model.md §1)."""

import math

import numpy as np
import pytest
from quad_ftc.core.model.dynamics import (allocate, mix, PITCH, Plant, ROLL, STATE_SIZE, VZ, X,
                                          YAW, Z)

HOVER_STATE = [0.0, 0.0, 1.0] + [0.0] * 9


def _geometry(vehicle):
    return (vehicle.arm_length_m, vehicle.thrust_coefficient_n_s2,
            vehicle.drag_torque_coefficient_n_m_s2)


def test_allocation_inverts_the_mixer_to_1e12(vehicle):
    rng = np.random.default_rng(7)
    for _ in range(1000):
        wrench = (rng.uniform(0.0, 20.0), *rng.uniform(-0.5, 0.5, size=3))
        forces = allocate(*wrench, *_geometry(vehicle))
        back = mix(*forces, *_geometry(vehicle))
        assert np.max(np.abs(np.subtract(back, wrench))) < 1e-12
        again = allocate(*back, *_geometry(vehicle))
        assert np.max(np.abs(np.subtract(again, forces))) < 1e-12


def test_mixer_signs_follow_the_plus_configuration(vehicle):
    # Rotor 4 is on +y (left): more thrust there rolls right side up, positive roll torque.
    _, roll, pitch, yaw = mix(0.0, 0.0, 0.0, 1.0, *_geometry(vehicle))
    assert roll == pytest.approx(vehicle.arm_length_m) and pitch == 0.0
    _, roll, pitch, yaw = mix(0.0, 0.0, 1.0, 0.0, *_geometry(vehicle))
    assert pitch == pytest.approx(vehicle.arm_length_m) and roll == 0.0


def test_hover_stays_put(vehicle):
    plant = Plant(vehicle, 1e-3, HOVER_STATE)
    forces = [vehicle.hover_thrust_n / 4.0] * 4
    for _ in range(5000):   # 10 s in 2 ms control periods
        plant.step(forces, [1.0] * 4, substeps=2)
    assert np.max(np.abs(plant.state - HOVER_STATE)) < 1e-12


def test_free_fall_matches_the_linear_drag_solution(vehicle):
    # z'' = -g - (Kz/m) z'  =>  z' = -(g/k)(1 - e^{-kt}),  z = z0 - (g/k) (t - (1 - e^{-kt})/k)
    plant = Plant(vehicle, 1e-3, HOVER_STATE)
    for _ in range(2000):
        plant.step([0.0] * 4, [1.0] * 4)
    k = vehicle.translational_drag_n_s_m[2] / vehicle.mass_kg
    g, t = vehicle.gravity_m_s2, 2.0
    z = 1.0 - g / k * (t - (1.0 - math.exp(-k * t)) / k)
    vz = -g / k * (1.0 - math.exp(-k * t))
    # RK4 is exact to ~dt^4 on this linear ODE: 1e-9 m is generous.
    assert plant.state[Z] == pytest.approx(z, abs=1e-9)
    assert plant.state[VZ] == pytest.approx(vz, abs=1e-9)
    assert plant.state[X] == 0.0 and plant.state[ROLL] == 0.0


def test_pure_thrust_climbs_as_the_closed_form(vehicle):
    thrust = 1.5 * vehicle.hover_thrust_n
    plant = Plant(vehicle, 1e-3, HOVER_STATE)
    for _ in range(3000):
        plant.step([thrust / 4.0] * 4, [1.0] * 4)
    k = vehicle.translational_drag_n_s_m[2] / vehicle.mass_kg
    a = thrust / vehicle.mass_kg - vehicle.gravity_m_s2   # z'' = a - k z'
    t = 3.0
    z = 1.0 + a / k * (t - (1.0 - math.exp(-k * t)) / k)
    assert plant.state[Z] == pytest.approx(z, abs=1e-9)
    assert np.all(plant.state[ROLL:YAW + 1] == 0.0)


def test_a_fault_scales_the_rotor_thrust(vehicle):
    # gamma_2 = 0.5 on hover thrust: roll torque -L F/2 acts (rotor 2 is on -y).
    plant = Plant(vehicle, 1e-3, HOVER_STATE)
    hover = vehicle.hover_thrust_n / 4.0
    plant.step([hover] * 4, [1.0, 0.5, 1.0, 1.0])
    u1, roll, pitch, _ = plant.last_wrench
    assert u1 == pytest.approx(3.5 * hover, rel=1e-12)
    assert roll == pytest.approx(0.5 * hover * vehicle.arm_length_m, rel=1e-12)
    assert pitch == 0.0


def test_total_loss_of_one_rotor_does_not_crash_the_simulator(vehicle):
    plant = Plant(vehicle, 1e-3, HOVER_STATE)
    hover = vehicle.hover_thrust_n / 4.0
    for _ in range(20000):   # 20 s tumbling open loop
        plant.step([hover] * 4, [1.0, 0.0, 1.0, 1.0])
    assert plant.state.shape == (STATE_SIZE,)
    assert np.all(np.isfinite(plant.state))
    assert abs(plant.state[ROLL]) > 10.0   # it did tumble


def test_gyroscopic_and_cross_terms_couple_the_axes(vehicle):
    # Pitch and yaw rates with Iy != Iz drive roll: (Iy - Iz) q r / Ix (eq. 1).
    plant = Plant(vehicle, 1e-4, [0.0, 0.0, 1.0, 0, 0, 0, 0, 0, 0, 0.0, 1.0, 1.0])
    hover = vehicle.hover_thrust_n / 4.0
    plant.step([hover] * 4, [1.0] * 4)
    ix, iy, iz = vehicle.inertia_kg_m2
    expected_roll_rate = 1e-4 * (iy - iz) / ix   # q = r = 1 rad/s, Omega = 0
    assert plant.state[ROLL + 6] == pytest.approx(expected_roll_rate, rel=1e-3)
    assert plant.state[PITCH] == pytest.approx(1e-4, rel=1e-3)
