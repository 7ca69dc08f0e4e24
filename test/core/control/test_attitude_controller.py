"""AttitudeController as PX4 tests AttitudeControl: a setpoint in, rotor thrusts out.

PX4's AttitudeControlTest feeds its controller an attitude setpoint and the current attitude
and checks the output (rate setpoints) and that iterating it converges. Here the output is
the four rotor thrusts, so the checks are the vehicle's: at the setpoint the rotors share
the collective thrust equally; an attitude error gives the torque that reduces it, on the
rotors the mixer says; and flown on the plant from an error the attitude converges to the
setpoint at the rate the sliding surface sets.
"""

import math

import numpy as np
import pytest

from quad_ftc.core.control.attitude import AttitudeController, Masmc, Nasmc, SmcParams
from quad_ftc.core.control.interface import AttitudeCommand, Observation
from quad_ftc.core.control.position import AttitudeSetpoint
from quad_ftc.core.model.dynamics import Plant, ROLL, YAW
from quad_ftc.core.model.frames import state_to_odometry
from quad_ftc.core.model.vehicle import load_vehicle

DT_S = 0.002   # the attitude loop at 500 Hz
LAWS = [Nasmc, Masmc]


def _controller(law_class, vehicle):
    return AttitudeController(law_class(SmcParams(), vehicle.inertia_kg_m2, DT_S), vehicle)


def _observation(angles, rates):
    """Build the Observation of a vehicle at the origin with these Euler angles and rates."""
    state = (0.0, 0.0, 0.0) + tuple(angles) + (0.0, 0.0, 0.0) + tuple(rates)
    return Observation(state_to_odometry(np.array(state)), state)


def _setpoint(vehicle, angles=(0.0, 0.0, 0.0), thrust_n=None):
    return AttitudeSetpoint(0.0, angles, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                            vehicle.hover_thrust_n if thrust_n is None else thrust_n)


@pytest.mark.parametrize('law_class', LAWS)
def test_at_the_setpoint_the_rotors_share_the_thrust_equally(law_class):
    vehicle = load_vehicle()
    controller = _controller(law_class, vehicle)
    for thrust_n in (vehicle.hover_thrust_n, 2.0, 9.0):
        command = controller.update(0.0, _observation((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
                                    _setpoint(vehicle, thrust_n=thrust_n))
        assert isinstance(command, AttitudeCommand) and command.active_law is None
        forces = command.rotor_forces_n
        # No error, no rate: no torque, and the mixer's inverse splits U1 four ways.
        assert forces == pytest.approx((thrust_n / 4.0,) * 4, rel=1e-12)


@pytest.mark.parametrize('law_class', LAWS)
@pytest.mark.parametrize('axis', [0, 1, 2])
def test_an_attitude_error_commands_the_torque_that_reduces_it(law_class, axis):
    # The setpoint 5 deg above the attitude on one axis (FLU body, plus configuration:
    # rotor 1 front, 2 right, 3 rear, 4 left; 1 and 3 spin CCW): positive roll torque lifts
    # the right side less than the left (F4 > F2), positive pitch (nose down in FLU) pushes
    # the rear up (F3 > F1), positive yaw torque comes from the CCW pair (F1 + F3 > F2 + F4).
    vehicle = load_vehicle()
    controller = _controller(law_class, vehicle)
    angles = [0.0, 0.0, 0.0]
    angles[axis] = math.radians(5.0)
    command = controller.update(0.0, _observation((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
                                _setpoint(vehicle, tuple(angles)))
    f1, f2, f3, f4 = command.rotor_forces_n
    assert command.attitude_ref_rad == tuple(angles)   # the setpoint, at its own stamp
    assert f1 + f2 + f3 + f4 == pytest.approx(vehicle.hover_thrust_n, rel=1e-12)
    torques = controller.torques_n_m
    assert torques[axis] > 0.0
    assert [t for i, t in enumerate(torques) if i != axis] == pytest.approx([0.0, 0.0],
                                                                            abs=1e-15)
    # First step, Gamma_hat(0) = 0, W(0) = 0: u = I (-beta s), s = c e (eq. 13, 23).
    params = SmcParams()
    expected = vehicle.inertia_kg_m2[axis] * params.beta[axis] * params.c[axis] * \
        math.radians(5.0)
    assert torques[axis] == pytest.approx(expected, rel=1e-12)
    if axis == 0:
        assert f4 > f2 and f1 == pytest.approx(f3, rel=1e-12)
        assert vehicle.arm_length_m * (f4 - f2) == pytest.approx(torques[0], rel=1e-9)
    elif axis == 1:
        assert f3 > f1 and f2 == pytest.approx(f4, rel=1e-12)
        assert vehicle.arm_length_m * (f3 - f1) == pytest.approx(torques[1], rel=1e-9)
    else:
        assert f1 + f3 > f2 + f4


@pytest.mark.parametrize('law_class', LAWS)
def test_flown_on_the_plant_the_attitude_converges_to_the_setpoint(law_class):
    # From 2 deg off on every axis, at rest, hover thrust (the commands stay inside the
    # rotors' limits, so the plant's clamp plays no part). On the sliding surface the error
    # obeys e' = -c e (c = 5/s: a 0.2 s time constant), reached at the rate beta = 50/s
    # sets: after 1 s it is within a few times 2 deg e^(-5), after 2 s within a few times
    # 2 deg e^(-10) (9e-5 deg), and it never grows past the start.
    vehicle = load_vehicle()
    controller = _controller(law_class, vehicle)
    setpoint_rad = np.radians([4.0, -3.0, 20.0])
    offset_deg = 2.0
    plant = Plant(vehicle, DT_S / 2)
    plant.state[2] = 10.0   # high up: the altitude is not what is tested
    plant.state[ROLL:YAW + 1] = setpoint_rad + np.radians(offset_deg)
    setpoint = _setpoint(vehicle, tuple(setpoint_rad))
    errors = []
    for k in range(1000):   # 2 s
        x = plant.state
        forces = controller.update(k * DT_S, _observation(x[ROLL:YAW + 1], x[9:12]),
                                   setpoint).rotor_forces_n
        assert all(0.0 <= f <= vehicle.rotor_thrust_max_n for f in forces)
        plant.step(forces, (1.0,) * 4, 2)
        errors.append(np.degrees(np.max(np.abs(plant.state[ROLL:YAW + 1] - setpoint_rad))))
    assert max(errors) <= offset_deg
    assert errors[499] < 3.0 * offset_deg * math.exp(-5.0), errors[499]
    assert errors[-1] < 3.0 * offset_deg * math.exp(-10.0), errors[-1]
