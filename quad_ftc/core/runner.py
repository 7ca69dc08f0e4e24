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
"""

from dataclasses import replace
import time

from quad_ftc.core.control.attitude import AttitudeController, CONTROL_LAWS
from quad_ftc.core.control.position import PositionController
from quad_ftc.core.dynamics import Plant, ROLL, VX, X, YAW
from quad_ftc.core.flight_log import FlightLogBuilder
from quad_ftc.core.frames import observed_angles, observed_state
from quad_ftc.core.scenario import check_run_length
from quad_ftc.core.termination import end_of_flight
from quad_ftc.core.timing import period_ns, stamp_to_s


def make_attitude_controller(controller, vehicle, flight):
    """Build the configured law (nominal vehicle: the controller never knows the mismatch)."""
    law = CONTROL_LAWS[controller.law](controller.params, vehicle.inertia_kg_m2,
                                       1.0 / flight.attitude_rate_hz)
    return AttitudeController(law, vehicle)


def make_position_controller(case, vehicle, flight):
    """Build the PID position loop for ``case`` (x, y unregulated in roll-profile cases)."""
    return PositionController(flight.position_gains, vehicle.mass_kg, vehicle.gravity_m_s2,
                              1.0 / flight.position_rate_hz, case.reference.regulates_xy)


def make_plant(case, vehicle, flight):
    """Build the simulated vehicle; the case's inertia and mass scales are the plant's only.

    (A scale of 1.0 leaves every value as it is, to the bit.)
    """
    plant_vehicle = vehicle.with_inertia_scale(case.inertia_scale)
    if case.mass_scale != 1.0:
        plant_vehicle = plant_vehicle.with_mass_scale(case.mass_scale)
    return Plant(plant_vehicle, 1.0 / flight.physics_rate_hz, case.initial_state)


def tick_count(case, flight):
    """Count the attitude ticks in the case's duration."""
    return int(round(case.duration_s * flight.attitude_rate_hz))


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

    def step(self, k):
        """Run tick ``k`` (see the module docstring); return (outcome, reason) if it ends."""
        t_s = stamp_to_s(k * self.tick_period_ns)
        x = observed_state(self.plant.state)                               # 1. sample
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


def run_case(case, controller, flight, vehicle, compiled=None):
    """Fly ``case`` offline; return (FlightLog, wall time [s]).

    ``compiled``: fly in one compiled call (core/flight_kernel.py; the default where it
    covers the flight) or tick by tick through ClosedLoop (False). Both give the same log,
    to the bit.
    """
    from quad_ftc.core import flight_kernel
    if compiled is None:
        compiled = flight_kernel.supports(controller, flight)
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
    from quad_ftc.core.dynamics import rotor_speeds_rad_s
    from quad_ftc.core.jit import JIT_ENABLED
    from quad_ftc.core.scenario import case_from_mapping, load_controller, load_flight
    from quad_ftc.core.vehicle import load_vehicle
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
    rotor_speeds_rad_s((vehicle.hover_thrust_n / 4.0,) * 4, vehicle.thrust_coefficient_n_s2,
                       vehicle.rotor_thrust_max_n)
