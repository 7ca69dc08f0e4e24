"""The tick's parts: one controller interface for every law, one table of log columns."""

from dataclasses import fields

import numpy as np
import pytest
from quad_ftc.core.control.interface import AttitudeCommand, Detection, Observation
from quad_ftc.core.control.position import AttitudeSetpoint, through_message
from quad_ftc.core.model.frames import observed_angles, odometry_to_state, state_to_odometry
from quad_ftc.core.model.vehicle import load_vehicle
from quad_ftc.core.sim.build import make_attitude_controller, make_detector
from quad_ftc.core.sim.flight_log import (DETECTION_COLUMNS, FlightLog, FlightLogBuilder,
                                          LOG_COLUMNS, ROW_FLOATS, WORLD_COLUMNS)
from quad_ftc.core.sim.scenario import load_case, load_controller, load_flight

LAWS = ('nasmc', 'masmc', 'active_ftc')
HEALTHY = Detection((1.0,) * 4, (0.0,) * 4, 0)


def _observation(detection=None, roll_rad=0.0):
    state = (0.0, 0.0, 1.0, roll_rad) + (0.0,) * 8
    odometry = state_to_odometry(np.array(state))
    return Observation(odometry, odometry_to_state(odometry), detection)


@pytest.mark.parametrize('law', LAWS)
def test_every_attitude_controller_answers_the_one_interface(law):
    # The same call for every law: what the runner and the node do, never asking which.
    vehicle, flight = load_vehicle(), load_flight()
    controller = make_attitude_controller(load_controller(law), vehicle, flight)
    setpoint = AttitudeSetpoint(0.0, (0.05, 0.0, 0.0), (0.0,) * 3, (0.0,) * 3,
                                vehicle.hover_thrust_n)
    command = controller.update(0.0, _observation(HEALTHY), setpoint)
    assert isinstance(command, AttitudeCommand)
    assert len(command.rotor_forces_n) == 4 and len(command.telemetry) == 9
    assert command.attitude_ref_rad == setpoint.angles_rad
    assert sum(command.rotor_forces_n) == pytest.approx(vehicle.hover_thrust_n, rel=1e-12)
    assert command.rotor_forces_n[3] > command.rotor_forces_n[1]   # roll up: F4 > F2
    # Only a switching controller names the law in force.
    assert (command.active_law is None) == (law != 'active_ftc')


def test_active_ftc_switches_on_the_detection_in_its_observation():
    vehicle, flight = load_vehicle(), load_flight()
    controller = make_attitude_controller(load_controller('active_ftc'), vehicle, flight)
    assert controller.uses_detector
    setpoint = AttitudeSetpoint(0.0, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, vehicle.hover_thrust_n,
                                0.3)
    assert controller.update(0.0, _observation(HEALTHY), setpoint).active_law == 0
    lost = Detection((1.0, 0.0, 1.0, 1.0), (0.0, 1.0, 0.0, 0.0), 2)
    command = controller.update(0.002, _observation(lost), setpoint)
    assert (command.active_law, command.abandoned_rotor) == (1, 2)
    assert command.rotor_forces_n[1] == 0.0   # the abandoned rotor is commanded off
    # The thrust axis is scored about the yaw the position loop inverted with (eq. 33).
    assert command.attitude_ref_rad[2] == 0.3


def test_a_law_without_a_detector_observes_none():
    vehicle, flight = load_vehicle(), load_flight()
    case = load_case('case2')
    assert make_detector(load_controller('masmc'), case, vehicle, flight).detect(
        _observation().odometry, _observation().euler_state, (1.0,) * 4) is None
    detection = make_detector(load_controller('active_ftc'), case, vehicle, flight).detect(
        _observation().odometry, _observation().euler_state, (1.0,) * 4)
    assert detection == HEALTHY   # the first tick has nothing to fit: the healthy prior


def test_the_setpoint_goes_through_its_message_as_frames_says():
    setpoint = AttitudeSetpoint(0.5, (0.3, -0.2, 1.0), (0.1, 0.0, 0.0), (0.2, 0.0, 0.0), 6.0,
                                0.7)
    sent = through_message(setpoint)
    assert sent.angles_rad == observed_angles(setpoint.angles_rad)
    assert sent._replace(angles_rad=setpoint.angles_rad) == setpoint


def test_the_log_columns_are_the_flight_logs_fields_in_order():
    names = [f.name for f in fields(FlightLog) if f.name != 'regulates_xy']
    table = [name for name, _ in LOG_COLUMNS + DETECTION_COLUMNS + WORLD_COLUMNS]
    assert table == names
    assert ROW_FLOATS == sum(width for _, width in LOG_COLUMNS) == 36


def test_a_row_comes_back_as_it_went_in():
    # Distinct values in every column: a wrong offset in the table would swap two.
    builder = FlightLogBuilder(True, 3)
    rows = []
    for k in range(2):
        value = iter(float(100 * k + i) for i in range(ROW_FLOATS + 9))
        take = [tuple(next(value) for _ in range(w)) for w in (1, 12, 3, 3, 4, 4, 9, 4, 4)]
        command = AttitudeCommand(take[4], take[3], take[6], active_law=k)
        builder.append(take[0][0], take[1], take[2], command, take[5],
                       Detection(take[7], take[8], 0))
        rows.append(take)
    log = builder.build()
    assert len(log) == 2
    for k, take in enumerate(rows):
        assert log.t_s[k] == take[0][0] and tuple(log.state[k]) == take[1]
        assert tuple(log.position_ref_m[k]) == take[2]
        assert tuple(log.attitude_ref_rad[k]) == take[3]
        assert tuple(log.rotor_force_cmd_n[k]) == take[4]
        assert tuple(log.effectiveness[k]) == take[5]
        assert tuple(log.surface[k]) + tuple(log.switching_gain[k]) + \
            tuple(log.fault_estimate[k]) == take[6]
        assert tuple(log.effectiveness_estimate[k]) == take[7]
        assert tuple(log.detector_alarm[k]) == take[8] and log.active_law[k] == k


def test_the_specialised_per_tick_call_is_the_kernel():
    # jit.specialised skips numba's dispatch, not its arithmetic; an int where a float was
    # is converted exactly (identity without numba).
    from quad_ftc.core.control.attitude import smc_command, smc_command_call
    vehicle, flight = load_vehicle(), load_flight()
    a, b = (make_attitude_controller(load_controller('masmc'), vehicle, flight)
            for _ in range(2))
    state = _observation(roll_rad=0.01).euler_state
    for k in range(3):
        ints = AttitudeSetpoint(0, (0, 0, 0), (0, 0, 0), (0, 0, 0), 6, 0)
        floats = AttitudeSetpoint(0.0, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, 6.0, 0.0)
        first = smc_command_call(k, state, ints, a.forces_n, a.smc.bundle, a.airframe)
        second = smc_command(k * 1.0, state, floats, b.forces_n, b.smc.bundle, b.airframe)
        assert first == second
        assert np.array_equal(a.smc.telemetry, b.smc.telemetry)
        a.forces_n, b.forces_n = first[0], second[0]
