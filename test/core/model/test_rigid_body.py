"""The rigid-body plant: closed forms, invariants, and where it agrees with eq. 1."""

from dataclasses import replace
import math

from conftest import offline_flight
from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from quad_ftc.core.model.dynamics import Plant, ROLL, STATE_SIZE, VZ, Z
from quad_ftc.core.model.frames import odometry_to_state, state_to_odometry
from quad_ftc.core.model.rigid_body import (rigid_state_from_euler, RIGID_STATE_SIZE,
                                            rigid_state_to_odometry, RigidBodyPlant)
from quad_ftc.core.model.rotation import body_z, euler_to_quaternion, quaternion_to_matrix
from quad_ftc.core.sim.runner import run_case
from quad_ftc.core.sim.scenario import load_case, load_controller, load_flight

HOVER = [0.0, 0.0, 1.0] + [0.0] * 9


def _rotation(quaternion):
    return np.array(quaternion_to_matrix(*quaternion))


def _body_z(quaternion):
    return body_z(quaternion_to_matrix(*quaternion))


def test_hover_stays_put_and_free_fall_is_the_paper_plants(vehicle):
    plant = RigidBodyPlant(vehicle, 1e-3, HOVER)
    assert plant.state.shape == (RIGID_STATE_SIZE,)
    for _ in range(2500):
        plant.step([vehicle.hover_thrust_n / 4.0] * 4, [1.0] * 4, substeps=2)
    assert np.max(np.abs(plant.observed_state() - np.array(HOVER))) < 1e-12
    # Translation is the same equation in both plants: free fall to the bit of RK4.
    rigid, paper = RigidBodyPlant(vehicle, 1e-3, HOVER), Plant(vehicle, 1e-3, HOVER)
    for _ in range(2000):
        rigid.step([0.0] * 4, [1.0] * 4)
        paper.step([0.0] * 4, [1.0] * 4)
    assert rigid.state[2] == pytest.approx(paper.state[Z], abs=1e-12)
    assert rigid.state[9] == pytest.approx(paper.state[VZ], abs=1e-12)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-1.2, 1.2), min_size=3, max_size=3),
       st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
       st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3))
def test_the_odometry_of_the_13_state_is_the_motion_of_the_12_state(angles, rates, velocity):
    # A 12-state and the 13-state made from it describe one motion: same Odometry.
    euler = np.array([0.1, -0.2, 1.0] + angles + velocity + rates)
    rigid = rigid_state_from_euler(euler)
    assert rigid_state_to_odometry(rigid) == pytest.approx(state_to_odometry(euler),
                                                           abs=1e-12)
    # The quaternion's rotation is the ZYX Euler rotation, and body z its third column.
    r = _rotation(euler_to_quaternion(*angles))
    assert _body_z(rigid[3:7]) == pytest.approx(r[:, 2], abs=1e-12)


@settings(max_examples=20, deadline=None)
@given(rates=st.lists(st.floats(-20.0, 20.0), min_size=3, max_size=3),
       angles=st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3))
def test_torque_free_spin_keeps_angular_momentum_and_energy(vehicle, rates, angles):
    # No drag, no rotor inertia, no thrust: I w' = -w x I w. The world angular momentum
    # R I w and the kinetic energy w.I w / 2 are invariants; RK4 at 1 kHz keeps them to
    # about (|w| dt)^4 relative over 1 s.
    free = replace(vehicle, rotational_drag_n_m_s=(0.0, 0.0, 0.0), rotor_inertia_kg_m2=0.0)
    plant = RigidBodyPlant(free, 1e-3, [0.0, 0.0, 1.0] + angles + [0.0] * 3 + [0.0] * 3)
    plant.state[10:13] = rates
    inertia = np.array(vehicle.inertia_kg_m2)

    def invariants():
        w = plant.state[10:13]
        return _rotation(plant.state[3:7]) @ (inertia * w), 0.5 * w @ (inertia * w)

    momentum_0, energy_0 = invariants()
    for _ in range(1000):
        plant.step([0.0] * 4, [1.0] * 4)
    momentum, energy = invariants()
    scale = max(np.linalg.norm(momentum_0), 1e-9)
    assert np.linalg.norm(momentum - momentum_0) <= 1e-6 * scale + 1e-15
    assert energy == pytest.approx(energy_0, rel=1e-6, abs=1e-15)
    assert np.linalg.norm(plant.state[3:7]) == pytest.approx(1.0, abs=1e-14)


def test_gyroscopic_and_cross_terms_are_newton_euler(vehicle):
    # Body rates q = r = 1 rad/s, no torque: Ix p' = -(Iz - Iy) q r (Euler's equations),
    # with the sign of eq. 1's (Iy - Iz) theta' psi' at zero attitude.
    plant = RigidBodyPlant(vehicle, 1e-5, HOVER)
    plant.state[10:13] = (0.0, 1.0, 1.0)
    plant.step([vehicle.hover_thrust_n / 4.0] * 4, [1.0] * 4)
    ix, iy, iz = vehicle.inertia_kg_m2
    assert plant.state[10] == pytest.approx(-1e-5 * (iz - iy) / ix, rel=1e-3)


@pytest.mark.slow
def test_near_hover_the_rigid_body_is_eq_1():
    # Closed loop, MASMC, case 1 (roll steps of 5 deg, 10 % loss) on both plants: at small
    # angles and yaw rates the Euler-rate map W is the identity to first order, so the two
    # agree far below anything the scorecard resolves.
    case, flight = load_case('case1'), load_flight()
    paper, _ = offline_flight('case1', 'masmc')
    rigid, _ = run_case(case, load_controller('masmc'), replace(flight, plant_model='rigid_body'),
                        load_vehicle_default())
    assert np.max(np.abs(rigid.state[:, 0:3] - paper.state[:, 0:3])) < 1e-6          # m
    assert np.degrees(np.max(np.abs(rigid.state[:, 3:6] - paper.state[:, 3:6]))) < 1e-4


def load_vehicle_default():
    """Load the default vehicle (a plain function: the fixture is not usable inside)."""
    from quad_ftc.core.model.vehicle import load_vehicle
    return load_vehicle()


def _coning_gap_deg(vehicle, yaw_rate_rad_s, tilt_rad=math.radians(5.0), duration_s=1.0):
    """Largest angle [deg] between the two plants' thrust axes, torque-free, from one state.

    Both start tilted by ``tilt_rad`` in pitch and yawing at ``yaw_rate_rad_s``; thrust
    balances gravity on each rotor so that no torque acts.
    """
    start = [0.0, 0.0, 1.0, 0.0, tilt_rad, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, yaw_rate_rad_s]
    paper, rigid = Plant(vehicle, 1e-3, start), RigidBodyPlant(vehicle, 1e-3, start)
    worst = 0.0
    forces = [vehicle.hover_thrust_n / 4.0] * 4
    for _ in range(round(duration_s / 2e-3)):
        paper.step(forces, [1.0] * 4, substeps=2)
        rigid.step(forces, [1.0] * 4, substeps=2)
        a = _body_z(state_to_odometry(paper.state)[3:7])
        b = _body_z(rigid.state[3:7])
        worst = max(worst, math.degrees(math.acos(min(1.0, float(np.dot(a, b))))))
    return worst


def test_eq_1_stops_being_valid_at_high_yaw_rate(vehicle):
    # From one tilted, yawing state with no torque, eq. 1 keeps the tilt and turns (psi''
    # = 0); the rigid body cones about its angular momentum. At a slow yaw both stay within
    # a tenth of a degree for a second; at a spinning flight's tens of rad/s they part by
    # the whole tilt (docs/active_ftc.md gives the table).
    assert _coning_gap_deg(vehicle, 0.1) < 0.1
    assert _coning_gap_deg(vehicle, 25.0) > 4.0


def test_a_plant_state_is_what_odometry_carries(vehicle):
    plant = Plant(vehicle, 1e-3, HOVER)
    assert plant.odometry_fields() == state_to_odometry(plant.state)
    assert plant.observed_state() == odometry_to_state(state_to_odometry(plant.state))
    assert STATE_SIZE == 12 and ROLL == 3
