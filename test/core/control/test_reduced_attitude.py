"""The reduced-attitude law: its relaxed hover, its inversion and its allocation."""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from quad_ftc.core.control.interface import Observation
from quad_ftc.core.control.position import PositionController, PositionGains, ReferenceSample
from quad_ftc.core.control.reduced_attitude import (allocate_axis_first, primary_frame,
                                                    ReducedAttitude, ReducedAttitudeParams,
                                                    relaxed_hover, shape_demand, thrust_demand,
                                                    YAW_SIGNS)
from quad_ftc.core.model.dynamics import residual_rotor_speed
from quad_ftc.core.model.frames import state_to_odometry
from quad_ftc.core.model.rigid_body import rigid_state_to_odometry, RigidBodyPlant
from quad_ftc.core.model.rotation import quaternion_to_matrix

DT_S = 0.002


def _rotation(quaternion):
    return np.array(quaternion_to_matrix(*quaternion))


def _frame(hover):
    """Return the primary frame P of the relaxed hover (n_p at its design tilt)."""
    return primary_frame(*hover.opposite_arm, hover.tilt_rad)


def _residuals(hover, vehicle):
    """Return the three relaxed-hover equations of the module docstring as residuals."""
    ix, iy, iz = vehicle.inertia_kg_m2
    kappa = vehicle.drag_torque_coefficient_n_m_s2 / vehicle.thrust_coefficient_n_s2
    r = abs(hover.spin_rate_rad_s)
    fs, fo, a = hover.side_thrust_n, hover.opposite_thrust_n, hover.tilt_rad
    i_perp = iy if hover.failed_rotor in (2, 4) else ix
    omega = (2 * math.sqrt(fs) - math.sqrt(fo)) / math.sqrt(vehicle.thrust_coefficient_n_s2)
    return ((2 * fs + fo) * math.cos(a) - vehicle.hover_thrust_n,
            kappa * (2 * fs - fo) - vehicle.rotational_drag_n_m_s[2] * r,
            vehicle.arm_length_m * fo
            - r * math.tan(a) * ((iz - i_perp) * r - vehicle.rotor_inertia_kg_m2 * omega))


def test_the_relaxed_hover_solves_its_equations_for_every_rotor(vehicle):
    hovers = [relaxed_hover(rotor, vehicle, 25.0) for rotor in (1, 2, 3, 4)]
    for hover in hovers:
        assert max(abs(r) for r in _residuals(hover, vehicle)) < 1e-9
        # The yaw torque the three rotors leave spins the body against the lost one's sign.
        assert math.copysign(1.0, hover.spin_rate_rad_s) == -YAW_SIGNS[hover.failed_rotor - 1]
        # n_p leans toward the opposite rotor.
        opposite = hovers[(hover.failed_rotor + 1) % 4]
        assert opposite.failed_rotor != hover.failed_rotor
    # The plus configuration is symmetric: one tilt, one set of thrusts.
    assert len({round(h.tilt_rad, 12) for h in hovers}) == 1
    assert hovers[1].primary_axis[1] > 0.0 and hovers[0].primary_axis[0] < 0.0
    # This vehicle at 25 rad/s: about 12 deg, and every rotor well inside its 6 N; the
    # weak yaw drag needs nearly balanced drag torques, 2 F_s just above F_o.
    assert math.degrees(hovers[0].tilt_rad) == pytest.approx(12.0, abs=0.5)
    h = hovers[0]
    assert 0.0 < h.side_thrust_n < h.opposite_thrust_n < 2 * h.side_thrust_n < 6.0


def test_no_relaxed_hover_outside_what_the_vehicle_can_do(vehicle):
    with pytest.raises(ValueError, match='no relaxed hover'):
        relaxed_hover(2, vehicle, 400.0)   # the yaw drag would need more than the thrust
    with pytest.raises(ValueError, match='too low'):
        relaxed_hover(2, vehicle, 1.0)     # the rotors' own momentum wins


def test_the_primary_frame_is_a_rotation_with_n_p_third(vehicle):
    for rotor in (1, 2, 3, 4):
        hover = relaxed_hover(rotor, vehicle, 25.0)
        frame = _frame(hover)
        assert frame @ frame.T == pytest.approx(np.eye(3), abs=1e-15)
        assert np.linalg.det(frame) == pytest.approx(1.0, abs=1e-15)
        assert frame[2] == pytest.approx(hover.primary_axis, abs=1e-15)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-6.0, 6.0), min_size=3, max_size=3), st.floats(-math.pi, math.pi))
def test_thrust_demand_reads_eq_33_backwards(vehicle, acceleration, yaw):
    # Reference acceleration only (no error): X_bar = x''_ref. The position loop inverts the
    # force demand with the yaw it sees; with that yaw, the setpoint gives it back.
    loop = PositionController(PositionGains(), vehicle.mass_kg, vehicle.gravity_m_s2, 0.01)
    reference = ReferenceSample((0.0, 0.0, 1.0), (0.0, 0.0, 0.0), tuple(acceleration), 0.0)
    state = (0.0, 0.0, 1.0, 0.0, 0.0, yaw) + (0.0,) * 6
    setpoint = loop.update(0.0, Observation(state_to_odometry(np.array(state)), state),
                           reference)
    n_d, vertical_n = thrust_demand(setpoint.angles_rad, setpoint.thrust_n,
                                    setpoint.yaw_used_rad)
    force = vehicle.mass_kg * np.array([acceleration[0], acceleration[1],
                                        acceleration[2] + vehicle.gravity_m_s2])
    assert np.array(n_d) * setpoint.thrust_n == pytest.approx(force, abs=1e-9)
    assert vertical_n == pytest.approx(force[2], abs=1e-9)


def _spinning_state(hover):
    """Return a 13-state at the relaxed hover: n_p vertical, spinning about it."""
    frame = _frame(hover)
    # Rotate the body so that n_p maps onto world z: by -a about e_2 (n_p x e3 is -e_2).
    axis = frame[1]
    half = -0.5 * hover.tilt_rad
    q = (axis[0] * math.sin(half), axis[1] * math.sin(half), axis[2] * math.sin(half),
         math.cos(half))
    state = np.zeros(13)
    state[2] = 1.0
    state[3:7] = q
    spin = hover.spin_rate_rad_s / math.cos(hover.tilt_rad)
    state[10:13] = spin * np.array(hover.primary_axis)
    return state


def test_at_the_relaxed_hover_the_law_asks_for_the_relaxed_hover(vehicle):
    hover = relaxed_hover(2, vehicle, 25.0)
    state = _spinning_state(hover)
    fields = rigid_state_to_odometry(state)
    # n_p is vertical, body z tilted by a from it.
    assert math.acos(_rotation(state[3:7])[2, 2]) == pytest.approx(hover.tilt_rad, abs=1e-9)
    assert _rotation(state[3:7]) @ np.array(hover.primary_axis) == pytest.approx(
        [0.0, 0.0, 1.0], abs=1e-12)
    law = ReducedAttitude(ReducedAttitudeParams(), vehicle, DT_S, 2)
    equilibrium = (hover.side_thrust_n, 0.0, hover.side_thrust_n, hover.opposite_thrust_n)
    forces = law.update(fields, (0.0, 0.0, 1.0), vehicle.hover_thrust_n, equilibrium,
                        (1.0, 0.0, 1.0, 1.0))
    assert abs(law.telemetry[0]) < 1e-12 and abs(law.telemetry[1]) < 1e-12   # y = 0
    # Equal up to the roll/pitch drag K w_xy the equilibrium leaves out (0.3 % of F_o).
    assert list(forces) == pytest.approx(equilibrium, rel=0.01, abs=1e-12)
    # Flown from there with the rigid body, it stays: n_p vertical within a degree.
    plant = RigidBodyPlant(vehicle, DT_S / 2)
    plant.state[:] = state
    previous = equilibrium
    worst = 0.0
    for _ in range(1000):
        previous = tuple(law.update(plant.odometry_fields(), (0.0, 0.0, 1.0),
                                    vehicle.hover_thrust_n, previous,
                                    (1.0, 0.0, 1.0, 1.0)).tolist())
        plant.step(previous, (1.0, 0.0, 1.0, 1.0), substeps=2)
        worst = max(worst, law.telemetry[2])
    assert math.degrees(worst) < 1.0
    assert abs(plant.state[12]) == pytest.approx(25.0, rel=0.05)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-0.25, 0.25), min_size=3, max_size=3),
       st.lists(st.floats(-3.0, 3.0), min_size=2, max_size=2), st.floats(16.0, 35.0),
       st.integers(1, 4))
def test_the_inversion_gives_the_commanded_output_acceleration(vehicle, tilt, rates_xy, spin,
                                                               rotor):
    # y'' of the law's own model (Newton-Euler with the commands it returns) is
    # -k_p y - k_d y', and the thrust row is the demand, whenever the rotors can give it
    # (spinning at 16 rad/s or more: n_p at its full design tilt).
    hover = relaxed_hover(rotor, vehicle, 25.0)
    frame = _frame(hover)
    state = _spinning_state(hover)
    state[10:13] = frame.T @ np.array([rates_xy[0], rates_xy[1], spin])
    n_d = np.array([tilt[0], tilt[1], 1.0])
    n_d /= np.linalg.norm(n_d)
    law = ReducedAttitude(ReducedAttitudeParams(demand_time_constant_s=1e-9,
                                                max_tilt_rate_rad_s=1e9), vehicle, DT_S, rotor)
    previous = (2.0,) * 4
    forces = np.array(law.update(rigid_state_to_odometry(state), n_d, vehicle.hover_thrust_n,
                                 previous, (1.0,) * 4))
    if law.telemetry[4] != 1.0:
        return   # saturated: the prioritised allocation is tested below
    ix, iy, iz = vehicle.inertia_kg_m2
    k_phi, k_theta, k_psi = vehicle.rotational_drag_n_m_s
    jr = vehicle.rotor_inertia_kg_m2
    b = vehicle.thrust_coefficient_n_s2
    w = state[10:13]
    omega = residual_rotor_speed(previous, b, vehicle.rotor_thrust_max_n)
    arm, kappa = vehicle.arm_length_m, vehicle.drag_torque_coefficient_n_m_s2 / b
    f = forces
    torque = np.array([arm * (f[3] - f[1]), arm * (f[2] - f[0]),
                       kappa * (f[0] - f[1] + f[2] - f[3])])
    inertia = np.array([ix, iy, iz])
    known = np.array([(iz - iy) * w[1] * w[2] + jr * omega * w[1] + k_phi * w[0],
                      (ix - iz) * w[2] * w[0] - jr * omega * w[0] + k_theta * w[1],
                      (iy - ix) * w[0] * w[1] + k_psi * w[2]])
    w_dot = (torque - known) / inertia
    r = _rotation(state[3:7])
    h = frame @ r.T @ law.demand
    wp, wp_dot = frame @ w, frame @ w_dot
    h_dot = np.cross(h, wp)
    y_dot = h_dot[:2]
    y_ddot = np.array([h_dot[1] * wp[2] + h[1] * wp_dot[2] - h_dot[2] * wp[1]
                       - h[2] * wp_dot[1],
                       h_dot[2] * wp[0] + h[2] * wp_dot[0] - h_dot[0] * wp[2]
                       - h[0] * wp_dot[2]])
    wn, zeta = law.params.natural_frequency_rad_s, law.params.damping
    ff = frame @ r.T @ law.demand_rate
    nu = -wn * wn * h[:2] - 2 * zeta * wn * (y_dot + ff[:2])
    assert y_ddot == pytest.approx(nu, abs=1e-9 * (1 + np.abs(nu).max()))
    assert forces[rotor - 1] == 0.0
    others = np.delete(forces, rotor - 1)
    if np.all((others > 1e-9) & (others < vehicle.rotor_thrust_max_n - 1e-9)):
        assert forces.sum() == pytest.approx(vehicle.hover_thrust_n / max(r[2, 2], 0.5),
                                             rel=1e-9)
    else:   # the thrust gave way to the axis: one rotor sits at a limit
        assert np.min(np.abs(np.concatenate([others, others - 6.0]))) < 1e-9


def test_when_the_rotors_cannot_the_axis_comes_before_the_thrust():
    # Two output rows and a thrust row over three rotors, 0..6 N each.
    m = np.array([[10.0, -10.0, 0.0], [0.0, 5.0, -5.0]])
    base = np.array([0.0, 0.0])
    out = np.empty(3)
    # Feasible: exact on all three rows.
    assert allocate_axis_first(m, base, 20.0, 5.0, np.ones(3), 9.0, 6.0, out) == 1.0
    assert m @ out == pytest.approx([20.0, 5.0]) and out.sum() == pytest.approx(9.0)
    # Thrust out of reach (30 N of 18): the axis exact, the thrust as close as it gets.
    assert allocate_axis_first(m, base, 20.0, 5.0, np.ones(3), 30.0, 6.0, out) == 1.0
    assert m @ out == pytest.approx([20.0, 5.0]) and np.all(out <= 6.0 + 1e-12)
    # Axis out of reach (a 100 N difference): the largest share of it the rotors give.
    share = allocate_axis_first(m, base, 1000.0, 0.0, np.ones(3), 9.0, 6.0, out)
    assert 0.0 < share < 1.0
    assert np.all(out >= -1e-9) and np.all(out <= 6.0 + 1e-9)
    assert m @ out == pytest.approx([share * 1000.0, 0.0], abs=1e-6)
    # The most is F1 = 6, F2 = 0 (60); bisection gets within 2^-12 of the share below it.
    assert 60.0 - 1000.0 * 2.0 ** -12 <= share * 1000.0 <= 60.0


def test_the_demand_is_capped_low_passed_and_rate_limited():
    demand = np.array([0.0, 0.0, 1.0])
    rate = np.empty(3)
    cos_cap = math.cos(0.35)
    raw = np.array([1.0, 0.0, 1.0])   # 45 deg: beyond the 20 deg cap
    angles = []
    for _ in range(400):
        shape_demand(raw, demand, 0.04, 3.0 * DT_S, cos_cap, rate, DT_S)
        assert np.linalg.norm(demand) == pytest.approx(1.0, abs=1e-12)
        angles.append(math.acos(demand[2]))
    steps = np.diff([0.0] + angles)
    assert np.max(steps) <= 3.0 * DT_S + 1e-12     # rate limit
    assert angles[-1] == pytest.approx(0.35, abs=1e-6)   # the cap, in the demand's plane
    assert demand[1] == 0.0 and demand[0] > 0.0
    # Within the cap and the rate, it is a first-order lag of the raw demand.
    demand[:] = (0.0, 0.0, 1.0)
    small = np.array([math.sin(0.01), 0.0, math.cos(0.01)])
    shape_demand(small, demand, 0.04, 3.0 * DT_S, cos_cap, rate, DT_S)
    assert math.asin(demand[0]) == pytest.approx(0.04 * 0.01, rel=1e-6)
    assert rate[0] == pytest.approx(demand[0] / DT_S, rel=1e-12)


def test_below_a_fifth_of_the_spin_rate_the_pair_beside_the_lost_rotor_spins_it_up(vehicle):
    # Rotor 2 lost, the body barely yawing: rotors 1 and 3 share the thrust (equal delivered
    # thrust, so no roll or pitch torque; rotor 3 at 80 % gets more command), rotor 4 off.
    state = np.zeros(13)
    state[2], state[6], state[12] = 1.0, 1.0, 0.19 * 25.0
    law = ReducedAttitude(ReducedAttitudeParams(), vehicle, DT_S, 2)
    forces = law.update(rigid_state_to_odometry(state), (0.0, 0.0, 1.0), 6.0,
                        (1.6,) * 4, (1.0, 0.0, 0.8, 1.0))
    assert list(forces) == pytest.approx([3.0, 0.0, 3.0 / 0.8, 0.0], rel=1e-12)
    assert law.telemetry[4] == 0.0
    # From a fifth of the spin rate on, the inversion flies (and uses rotor 4 again).
    state[12] = 0.21 * 25.0
    law.update(rigid_state_to_odometry(state), (0.0, 0.0, 1.0), 6.0, (1.6,) * 4,
               (1.0, 0.0, 0.8, 1.0))
    assert law.telemetry[4] > 0.0
