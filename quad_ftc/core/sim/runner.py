"""The offline closed loop: the one place the step order of a tick is written.

Each attitude-loop tick k (time t_k = k * T_att):
  1. sample the plant state at t_k (as the controllers see it through nav_msgs/Odometry:
     ``frames.observed_state``),
  2. run the position loop when due (every ``position_every`` ticks); its setpoint goes
     through the quaternion of its message (``frames.observed_angles``),
  3. run the attitude law (setpoint extrapolated to t_k) and allocate rotor thrusts,
  4. apply the actuator faults active at t_k,
  5. integrate the plant over [t_k, t_k+1) in ``physics_substeps`` RK4 steps, unless the
     flight ends at t_k (``termination.end_of_flight``: through the ground plane, or a
     non-finite state or command); tick k is logged either way.
The node graph follows the same order over topics (plant_sim publishes 1 and does 4-5,
position_controller does 2, attitude_controller 3), so both give the same numbers.

With active_ftc, step 2 is followed by the fault detector (the fault_detector node): it
fits the tick that has just ended, [t_k-1, t_k), from the state at t_k and the commands of
t_k-1, and its estimate feeds step 3, where the switch to the reduced-attitude law is.
"""

from dataclasses import replace
import time

from quad_ftc.core.control.active_ftc import ActiveFtc
from quad_ftc.core.control.attitude import CONTROL_LAWS
from quad_ftc.core.control.reduced_attitude import ReducedAttitude
from quad_ftc.core.jit import JIT_ENABLED
from quad_ftc.core.model.dynamics import ROLL, rotor_speeds_rad_s, VX, X, YAW
from quad_ftc.core.model.frames import observed_angles, odometry_to_state
from quad_ftc.core.model.vehicle import load_vehicle
from quad_ftc.core.sim import flight_kernel
from quad_ftc.core.sim.build import (make_attitude_controller, make_detector, make_plant,
                                     make_position_controller, tick_count)
from quad_ftc.core.sim.flight_log import FlightLogBuilder
from quad_ftc.core.sim.scenario import (case_from_mapping, check_run_length, load_controller,
                                        load_flight, plant_model_of)
from quad_ftc.core.sim.termination import end_of_flight
from quad_ftc.core.timing import period_ns, stamp_to_s


class ClosedLoop:
    """Plant, faults, position loop and attitude law wired in one process."""

    def __init__(self, case, controller, flight, vehicle):
        check_run_length(case, flight)
        self.case = case
        self.flight = flight
        self.plant = make_plant(case, vehicle, flight)
        self.position = make_position_controller(case, vehicle, flight)
        self.attitude = make_attitude_controller(controller, vehicle, flight)
        self.tick_period_ns = period_ns(flight.attitude_rate_hz)
        self.setpoint = None
        self.reference = None
        self.log = FlightLogBuilder(case.reference.regulates_xy, tick_count(case, flight))
        self.end = None   # (outcome, reason) once the flight has ended early
        if controller.law == ActiveFtc.name:
            self.detector = make_detector(controller, case, vehicle, flight)
            self.setpoint_yaw_rad = 0.0   # the yaw the position loop inverted with (eq. 33)
            self.step = self.step_active_ftc

    def step(self, k):
        """Run tick ``k`` (see the module docstring); return (outcome, reason) if it ends."""
        t_s = stamp_to_s(k * self.tick_period_ns)
        x = self.plant.observed_state()                                    # 1. sample
        if k % self.flight.position_every == 0:                            # 2. position
            self.reference = self.case.reference.sample(t_s)
            setpoint = self.position.update(t_s, x[X:X + 3], x[VX:VX + 3], x[YAW],
                                            self.reference)
            self.setpoint = replace(setpoint, angles_rad=observed_angles(setpoint.angles_rad))
        forces = self.attitude.update(t_s, x[ROLL:ROLL + 3], x[ROLL + 6:ROLL + 9],
                                      self.setpoint)                       # 3. attitude
        effectiveness = self.case.faults.effectiveness(t_s)                # 4. faults
        self.log.append(t_s, x, self.reference.position_m, self.attitude.reference[0], forces,
                        effectiveness, tuple(self.attitude.law.telemetry.tolist()))
        self.end = end_of_flight(self.plant.state, forces, x)
        if self.end is None:
            self.plant.step(forces, effectiveness, self.flight.physics_substeps)  # 5.
        return self.end

    def step_active_ftc(self, k):
        """Run tick ``k`` with active_ftc: the detector between steps 2 and 3."""
        t_s = stamp_to_s(k * self.tick_period_ns)
        fields = self.plant.odometry_fields()                              # 1. sample
        x = odometry_to_state(fields)
        if k % self.flight.position_every == 0:                            # 2. position
            self.reference = self.case.reference.sample(t_s)
            setpoint = self.position.update(t_s, x[X:X + 3], x[VX:VX + 3], x[YAW],
                                            self.reference)
            self.setpoint = replace(setpoint, angles_rad=observed_angles(setpoint.angles_rad))
            self.setpoint_yaw_rad = x[YAW]
        detector = self.detector                                           # 2b. detect
        estimate = detector.update(fields, x, self.attitude.forces_n)
        forces = self.attitude.update(t_s, x, fields, self.setpoint, self.setpoint_yaw_rad,
                                      estimate, detector.total_loss_rotor)  # 3. attitude
        effectiveness = self.case.faults.effectiveness(t_s)                # 4. faults
        self.log.append(t_s, x, self.reference.position_m, self.attitude.reference[0], forces,
                        effectiveness, tuple(self.attitude.law.telemetry.tolist()))
        self.log.append_detection(tuple(estimate.tolist()), tuple(detector.alarm.tolist()),
                                  self.attitude.active_law)
        self.end = end_of_flight(self.plant.state, forces, x)
        if self.end is None:
            self.plant.step(forces, effectiveness, self.flight.physics_substeps)  # 5.
        return self.end


def run_case(case, controller, flight, vehicle, compiled=None):
    """Fly ``case`` offline; return (FlightLog, wall time [s]).

    ``compiled``: fly in one compiled call (core/sim/flight_kernel.py; the default where it
    covers the flight) or tick by tick through ClosedLoop (False). Both give the same log,
    to the bit.
    """
    if compiled is None:   # the plant is the case's if it names one (cases 5-6)
        compiled = flight_kernel.supports(
            controller, replace(flight, plant_model=plant_model_of(case, flight)))
    start = time.perf_counter()
    if compiled:
        log, _ = flight_kernel.fly(case, controller, flight, vehicle)
        return log, time.perf_counter() - start
    loop = ClosedLoop(case, controller, flight, vehicle)
    for k in range(tick_count(case, flight)):
        if loop.step(k):
            break
    wall_s = time.perf_counter() - start
    return loop.log.build(), wall_s


def warm_up_kernels():
    """Compile (or load from numba's disk cache) every kernel a flight calls, now.

    Flies a two-tick hover with each law and converts one rotor command, on the default
    vehicle and rates (kernels are specialised on argument types, not values). A node calls
    this before it says "ready": otherwise its first tick pays the cache load, about 0.2 s
    and more on a loaded machine, which in a free-running flight is control lost.
    """
    if not JIT_ENABLED:
        return
    vehicle, flight = load_vehicle(), load_flight()
    hover = case_from_mapping({
        'name': 'warm-up', 'duration_s': 2.0 / flight.attitude_rate_hz,
        'reference': {'kind': 'roll_profile', 'position_m': [0.0, 0.0, 1.0],
                      'roll_steps_deg': [[0.0, 0.0]]},
        'initial_state': {'position_m': [0.0, 0.0, 1.0]}, 'faults': []}, '<warm-up>')
    for law in CONTROL_LAWS:   # tick by tick: the per-tick functions the nodes call
        run_case(hover, load_controller(law), flight, vehicle, compiled=False)
    rotor_speeds_rad_s((vehicle.hover_rotor_thrust_n,) * 4, vehicle.thrust_coefficient_n_s2,
                       vehicle.rotor_thrust_max_n)


def warm_up_active_ftc_kernels():
    """As ``warm_up_kernels``, for active_ftc and the rigid body (their nodes call this).

    A two-tick hover with active_ftc on the rigid-body plant (the detector and the rigid
    kernels), then one reduced-attitude step (it runs only after a switch, so the hover
    never reaches it): the first tick after a total loss is not the one that pays the cache
    load.
    """
    if not JIT_ENABLED:
        return
    vehicle, flight = load_vehicle(), load_flight()
    hover = case_from_mapping({
        'name': 'warm-up', 'duration_s': 2.0 / flight.attitude_rate_hz,
        'plant_model': 'rigid_body',
        'reference': {'kind': 'waypoints', 'waypoints': [[0.0, 0.0, 0.0, 1.0]]},
        'initial_state': {'position_m': [0.0, 0.0, 1.0]}, 'faults': []}, '<warm-up>')
    controller = load_controller(ActiveFtc.name)
    loop = ClosedLoop(hover, controller, flight, vehicle)
    for k in range(tick_count(hover, flight)):
        loop.step(k)
    law = ReducedAttitude(controller.active_ftc.reduced, vehicle, 1.0 / flight.attitude_rate_hz,
                          2)
    fields = loop.plant.odometry_fields()
    for spin in (0.0, 30.0):   # both branches: spinning up, and the inversion
        law.update(fields[:12] + (spin,), (0.0, 0.0, 1.0), vehicle.hover_thrust_n,
                   (vehicle.hover_rotor_thrust_n,) * 4, (1.0, 0.0, 1.0, 1.0))
