"""Rotor speeds with first-order dynamics, and the two ways a rotor is lost (fault ``mode``)."""

import math

import numpy as np
import pytest
from quad_ftc.core.model.dynamics import Plant, plant_constants
from quad_ftc.core.model.rigid_body import RigidBodyPlant
from quad_ftc.core.model.rotors import (advance_in_world, rotor_constants, SCRATCH_ROWS,
                                        specific_force_m_s2, WithRotors)
from quad_ftc.core.model.vehicle import load_vehicle
from quad_ftc.core.sim.runner import run_case
from quad_ftc.core.sim.scenario import case_from_mapping, load_case, load_controller, load_flight
from quad_ftc.core.sim.world import world_from_mapping

TAU_UP_S = 0.0125     # PX4 iris timeConstantUp
TAU_DOWN_S = 0.025    # timeConstantDown
ONE_E = 1.0 - math.exp(-1.0)   # 63.2 %


def _spin(plant_class, forces_from_n, forces_to_n, dt_s, steps, effectiveness=(1.0,) * 4,
          motor=(1.0,) * 4):
    """Rotor speeds after each of ``steps`` physics steps of a held command step."""
    vehicle = load_vehicle()
    plant = WithRotors(plant_class(vehicle, dt_s), forces_from_n)
    rotors = rotor_constants('first_order_speed', TAU_UP_S, TAU_DOWN_S, dt_s)
    scratch = np.empty((SCRATCH_ROWS, len(plant.full_state)))
    speeds = [plant.rotor_speeds_rad_s.copy()]
    for _ in range(steps):
        advance_in_world(plant.full_state, tuple(forces_to_n), effectiveness, motor,
                         np.zeros(3), dt_s, 1, plant.constants, rotors, scratch)
        speeds.append(plant.rotor_speeds_rad_s.copy())
    return vehicle, np.array(speeds)


def _speed(force_n, vehicle):
    return math.sqrt(force_n / vehicle.thrust_coefficient_n_s2)


@pytest.mark.parametrize('plant_class', [Plant, RigidBodyPlant])
@pytest.mark.parametrize('direction, tau_s, dt_s', [
    ('up', TAU_UP_S, 0.0005), ('down', TAU_DOWN_S, 0.001)])
def test_a_rotor_speed_step_is_first_order_with_its_time_constant(plant_class, direction,
                                                                  tau_s, dt_s):
    hover = load_vehicle().hover_rotor_thrust_n
    low, high = 0.5 * hover, 1.5 * hover
    start, end = (low, high) if direction == 'up' else (high, low)
    steps = round(3 * tau_s / dt_s)
    vehicle, speeds = _spin(plant_class, (start,) * 4, (end,) * 4, dt_s, steps)
    w0, w1 = _speed(start, vehicle), _speed(end, vehicle)
    t_s = dt_s * np.arange(steps + 1)
    exact = w1 + (w0 - w1) * np.exp(-t_s / tau_s)
    # The lag's exact solution, step by step: rounding only (a few ulps a step).
    assert np.max(np.abs(speeds[:, 0] - exact)) < 1e-12 * abs(w1 - w0)
    at_tau = round(tau_s / dt_s)   # tau is a whole number of steps here
    fraction = (speeds[at_tau, 0] - w0) / (w1 - w0)
    assert fraction == pytest.approx(ONE_E, abs=1e-12)
    assert (speeds[at_tau - 1, 0] - w0) / (w1 - w0) < ONE_E   # not one step early
    assert np.all(speeds == speeds[:, :1])   # four equal rotors stay equal


def test_thrust_and_the_accelerometer_follow_the_speed_not_the_command():
    vehicle = load_vehicle()
    hover = vehicle.hover_rotor_thrust_n
    plant = WithRotors(Plant(vehicle, 0.001), (hover,) * 4)
    rotors = rotor_constants('first_order_speed', TAU_UP_S, TAU_DOWN_S, 0.001)
    scratch = np.empty((SCRATCH_ROWS, 16))
    # At rest on the hover command: the accelerometer reads the thrust, 4 b w^2 / m = g.
    f0 = specific_force_m_s2(plant.full_state, (1.0,) * 4, np.zeros(3), plant.constants)
    assert f0 == pytest.approx((0.0, 0.0, vehicle.gravity_m_s2), abs=1e-12)
    advance_in_world(plant.full_state, (2 * hover,) * 4, (1.0,) * 4, (1.0,) * 4, np.zeros(3),
                     0.001, 1, plant.constants, rotors, scratch)
    w = plant.rotor_speeds_rad_s
    thrust_n = 4 * vehicle.thrust_coefficient_n_s2 * w[0] ** 2
    assert hover * 4 < thrust_n < 2 * hover * 4   # on its way: lagging the command
    p = plant.constants[0]
    v = plant.state[6:9]
    f1 = specific_force_m_s2(plant.full_state, (1.0,) * 4, np.zeros(3), plant.constants)
    assert f1[2] == pytest.approx((thrust_n - p['drag_z_n_s_m'] * v[2]) / vehicle.mass_kg,
                                  rel=1e-12)


def test_speeds_never_exceed_the_thrust_limit():
    vehicle = load_vehicle()
    _, speeds = _spin(Plant, (vehicle.hover_rotor_thrust_n,) * 4, (1e9,) * 4, 0.001, 200)
    limit = _speed(vehicle.rotor_thrust_max_n, vehicle)
    assert speeds.max() <= limit * (1 + 1e-12)
    assert speeds[-1, 0] == pytest.approx(limit, rel=1e-3)


def test_a_stopped_motor_spins_down_with_the_spin_down_time_constant():
    vehicle = load_vehicle()
    hover = vehicle.hover_rotor_thrust_n
    dt_s = 0.001
    # Motor mode, total loss on rotor 1: its speed command is sqrt(0 * F / b) = 0.
    _, speeds = _spin(Plant, (hover,) * 4, (hover,) * 4, dt_s, 100, motor=(0.0, 1.0, 1.0, 1.0))
    t_s = dt_s * np.arange(101)
    assert speeds[:, 0] == pytest.approx(_speed(hover, vehicle) * np.exp(-t_s / TAU_DOWN_S),
                                         rel=1e-12)
    assert np.all(speeds[:, 1:] == speeds[0, 1])   # the others hold the hover speed
    # A propeller fault: the speed follows the command, whatever the thrust lost.
    _, speeds = _spin(Plant, (hover,) * 4, (hover,) * 4, dt_s, 100,
                      effectiveness=(0.0, 1.0, 1.0, 1.0))
    assert np.all(speeds == speeds[0, 0])


def _world(**sections):
    return world_from_mapping({'name': 'test', **sections}, '<test>')


def _total_loss_case(mode):
    data = {'name': 'loss', 'duration_s': 2.0, 'plant_model': 'rigid_body',
            'reference': {'kind': 'waypoints', 'waypoints': [[0.0, 0.0, 0.0, 1.0]]},
            'initial_state': {'position_m': [0.0, 0.0, 1.0]},
            'faults': [{'rotor': 2, 'loss': 1.0, 'onset_s': 1.0, 'mode': mode}]}
    return case_from_mapping(data, '<test>')


@pytest.mark.parametrize('rotors', [None, {'dynamics': 'first_order_speed',
                                           'time_constant_up_s': TAU_UP_S,
                                           'time_constant_down_s': TAU_DOWN_S}])
def test_a_lost_motor_and_a_lost_propeller_fly_differently(rotors):
    # The same total loss of rotor 2 with MASMC, which keeps commanding the lost rotor: a
    # damaged propeller keeps its motor (and its gyroscopic torque) spinning, a stopped
    # motor does not.
    vehicle, flight = load_vehicle(), load_flight()
    controller = load_controller('masmc')
    world = _world(rotors=rotors) if rotors else None
    logs = {mode: run_case(_total_loss_case(mode), controller, flight, vehicle, world=world)[0]
            for mode in ('propeller', 'motor')}
    onset = int(1.0 * flight.attitude_rate_hz)
    motor, propeller = logs['motor'], logs['propeller']
    # Before the loss the same flight (in the ideal world the propeller fault flies the ideal
    # path, thrust F, and the motor fault the world path, thrust b (sqrt(F / b))^2: ulps).
    assert motor.state[:onset + 1] == pytest.approx(propeller.state[:onset + 1], abs=1e-12)
    lost = motor.rotor_speed_rad_s[onset + 1:, 1]
    if rotors is None:
        assert np.all(lost == 0.0)   # instant: stopped from the next tick
    else:
        ticks = np.arange(1, 6)
        w0 = motor.rotor_speed_rad_s[onset, 1]
        assert lost[:5] == pytest.approx(w0 * np.exp(-ticks * 0.002 / TAU_DOWN_S), rel=1e-12)
    speeds = propeller.rotor_speed_rad_s
    if speeds is None:   # the ideal path: the speeds are the commands'
        speeds = np.sqrt(np.clip(propeller.rotor_force_cmd_n, 0.0, vehicle.rotor_thrust_max_n)
                         / vehicle.thrust_coefficient_n_s2)
    # MASMC drives the lost rotor to its limit for the first 0.2 s (then, tumbling, to 0; it
    # crashes this vehicle about 0.5 s after the loss, either way).
    assert np.all(speeds[onset + 10:onset + 100, 1] > 200.0)   # rad/s (hover: 226): spinning
    ticks = min(len(motor), len(propeller), onset + 500)
    # Both lose the same thrust, so they differ through the gyroscope only: in body rates
    # (the issue measured 39 rad/s within 1 s against RotorPy's stopped rotor).
    rates_gap = np.abs(motor.state[:ticks, 9:12] - propeller.state[:ticks, 9:12]).max()
    assert rates_gap > 10.0   # rad/s
    assert motor.effectiveness[onset + 1, 1] == propeller.effectiveness[onset + 1, 1] == 0.0


def test_the_ideal_world_with_a_propeller_fault_is_todays_flight():
    vehicle, flight = load_vehicle(), load_flight()
    case, controller = load_case('case2'), load_controller('masmc')
    ideal = run_case(case, controller, flight, vehicle)[0]
    again = run_case(case, controller, flight, vehicle, world=_world())[0]
    assert again.equals(ideal) and again.rotor_speed_rad_s is None


def test_plant_constants_are_what_the_rotor_speeds_are_computed_from():
    vehicle = load_vehicle()
    plant = WithRotors(Plant(vehicle, 0.001), (vehicle.hover_rotor_thrust_n,) * 4)
    assert plant.constants.tobytes() == plant_constants(vehicle).tobytes()
    assert plant.state.base is plant.full_state   # the plant's state is the view
