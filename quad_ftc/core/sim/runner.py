"""The offline closed loop: the one place the step order of a tick is written.

Each attitude-loop tick k (time t_k = k * T_att):
  1. sample the plant state at t_k (as the controllers see it through nav_msgs/Odometry:
     the Observation, core/control/interface.py),
  2. run the position loop when due (every ``position_every`` ticks); its setpoint goes
     through the quaternion of its message (``position.through_message``),
  3. run the attitude law (setpoint extrapolated to t_k) and allocate rotor thrusts,
  4. apply the actuator faults active at t_k,
  5. integrate the plant over [t_k, t_k+1) in ``physics_substeps`` RK4 steps, unless the
     flight ends at t_k (``termination.end_of_flight``: through the ground plane, or a
     non-finite state or command); tick k is logged either way.
The node graph follows the same order over topics (plant_sim publishes 1 and does 4-5,
position_controller does 2, attitude_controller 3), so both give the same numbers. The
compiled kernel (flight_kernel.py) is this loop for every built-in law on either plant (and
an outside law with a compiled command), calling the same per-tick functions.

In a world (core/sim/world.py; not the ideal one) the world's steps enter this order as
core/sim/world_tick.py says: the air first, the sensors in step 1 (the controllers read the
measured, delayed odometry; the log keeps the truth and adds what they read), the command
delay before step 4, the faults split by mode, and the plant with rotor speeds in step 5.

For a law that uses the fault detector (active_ftc), step 2 is followed by the detector
(the fault_detector node): it fits the tick that has just ended, [t_k-1, t_k), from the
state at t_k and the commands of t_k-1, and its Detection is in step 3's observation,
where the switch to the reduced-attitude law is. Every other law's detector detects nothing
(``build.make_detector``): the loop is the same for all.
"""

import time

from quad_ftc.core.control.active_ftc import ActiveFtc
from quad_ftc.core.control.attitude import SMC_LAWS
from quad_ftc.core.control.interface import Observation
from quad_ftc.core.control.position import through_message_call
from quad_ftc.core.jit import compile_timer, JIT_ENABLED
from quad_ftc.core.model.dynamics import rotor_speeds_rad_s
from quad_ftc.core.model.frames import odometry_to_state
from quad_ftc.core.model.vehicle import load_vehicle
from quad_ftc.core.sim import flight_kernel
from quad_ftc.core.sim.build import (make_attitude_controller, make_detector, make_plant,
                                     make_position_controller, tick_count)
from quad_ftc.core.sim.flight_log import FlightLogBuilder, write_world_row
from quad_ftc.core.sim.scenario import (case_from_mapping, check_run_length, load_controller,
                                        load_flight, PID)
from quad_ftc.core.sim.termination import end_of_flight
from quad_ftc.core.sim.world_tick import flight_entropy, flight_world, WorldPlant
from quad_ftc.core.timing import period_ns, stamp_to_s


class ClosedLoop:
    """Plant, faults, position loop, detector and attitude law wired in one process.

    ``world``: a World (core/sim/world.py); None or one that ``flight_world`` finds ideal
    flies today's ideal loop. ``entropy``: the seed of the world's noise (default the
    case's ``seed``).
    """

    def __init__(self, case, controller, flight, vehicle, world=None, entropy=None):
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
        self.world = flight_world(world, case, flight)
        self.detector = make_detector(controller, case, vehicle, flight, self.world)
        if self.world is not None:
            self.in_world = WorldPlant(self.plant, self.world, flight_entropy(case, entropy),
                                       flight, vehicle, self.attitude.forces_n)
            self.plant = self.in_world.plant
            self.log.with_world()
        # The detector reads the IMU sample of the tick (world_sense writes it in place).
        self._imu = (self.in_world.arrays.imu_sample if self.world is not None
                     and self.world.imu is not None else None)

    def step(self, k):
        """Run tick ``k`` (see the module docstring); return (outcome, reason) if it ends."""
        t_s = stamp_to_s(k * self.tick_period_ns)
        truth = self.plant.odometry_fields()                              # 1. sample
        if self.world is None:
            odometry = truth
        else:
            truth, odometry = self.in_world.sense(k)
        state = odometry_to_state(odometry)
        if k % self.flight.position_every == 0:                           # 2. position
            self.reference = self.case.reference.sample(t_s)
            self.setpoint = through_message_call(self.position.update(
                t_s, Observation(odometry, state), self.reference))
        detection = self.detector.detect(odometry, state,                 # 2b. detect
                                         self.attitude.forces_n, self._imu)
        command = self.attitude.update(t_s, Observation(odometry, state, detection),
                                       self.setpoint)                     # 3. attitude
        if self.world is None:
            return self._ideal_end(k, t_s, state, command, detection)
        propeller, motor = self.case.faults.split_effectiveness(t_s)     # 5. faults
        effectiveness = tuple(a * b for a, b in zip(propeller, motor))
        arrays = self.in_world.arrays
        write_world_row(self.log.world_table, k, odometry, truth,
                        (state, arrays.imu_sample, arrays.wind_m_s), self.plant.full_state)
        self.log.append(t_s, odometry_to_state(truth), self.reference.position_m, command,
                        effectiveness, detection)
        # 4. the command delay, the end of the flight, 6. integrate (world_tick.WorldPlant)
        self.end = self.in_world.step(k, command.rotor_forces_n, propeller, motor, state)
        return self.end

    def _ideal_end(self, k, t_s, state, command, detection):
        """Run steps 4-5 in the ideal world: today's faults, log and integration."""
        effectiveness = self.case.faults.effectiveness(t_s)               # 4. faults
        self.log.append(t_s, state, self.reference.position_m, command, effectiveness,
                        detection)
        forces = command.rotor_forces_n
        self.end = end_of_flight(self.plant.state, forces, state)
        if self.end is None:
            self.plant.step(forces, effectiveness, self.flight.physics_substeps)  # 5.
        return self.end


def has_outside_law(controller, flight):
    """Tell whether an outside attitude or position law flies (docs/laws.md)."""
    return controller.external or flight.position_law != PID


def flown_by(case, controller, flight):
    """Say which path ``run_case`` flies this flight by: the compiled kernel or Python.

    A plain Python law (docs/laws.md) flies correctly at Python speed, tick by tick.
    """
    if flight_kernel.supports(controller, flight):
        return 'compiled: flown in the flight kernel'
    if flight.position_law != PID:
        return 'an outside position law: flown tick by tick in Python'
    if controller.external:
        return 'plain Python: flown tick by tick in Python (a CompiledLaw flies in the kernel)'
    return 'flown tick by tick in Python (numba is off or missing)'


def run_case(case, controller, flight, vehicle, compiled=None, world=None, entropy=None,
             timings=None):
    """Fly ``case`` offline; return (FlightLog, wall time [s]).

    ``world``, ``entropy``: as ClosedLoop's. The wall time is the flight's own: numba's
    import, compilation and cache loads during it are left out (``jit.compile_timer``),
    and ``timings`` (a dict), if given, receives them as ``compile_s``.

    ``compiled``: fly in one compiled call (core/sim/flight_kernel.py; the default where it
    covers the flight) or tick by tick through ClosedLoop (False). Both give the same log,
    to the bit.
    """
    if compiled is None:   # the kernel covers either plant
        compiled = flight_kernel.supports(controller, flight)
    start = time.perf_counter()   # before numba's import, which compile_s counts too
    with compile_timer() as compile_s:
        if compiled:
            log, _ = flight_kernel.fly(case, controller, flight, vehicle, world, entropy)
        else:
            loop = ClosedLoop(case, controller, flight, vehicle, world, entropy)
            for k in range(tick_count(case, flight)):
                if loop.step(k):
                    break
            log = loop.log.build()
        total_s = time.perf_counter() - start
        compiling_s = compile_s()
    if timings is not None:
        timings['compile_s'] = compiling_s
    return log, max(total_s - compiling_s, 0.0)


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
    # Tick by tick: the per-tick functions the nodes call. The paper's two laws cover every
    # type (weights (3, 0) and (3, K)); the robust laws are the same kernel on other values.
    for law in (name for name, smc in SMC_LAWS.items() if not smc.robust):
        run_case(hover, load_controller(law), flight, vehicle, compiled=False)
    rotor_speeds_rad_s((vehicle.hover_rotor_thrust_n,) * 4, vehicle.thrust_coefficient_n_s2,
                       vehicle.rotor_thrust_max_n)


def warm_up_active_ftc_kernels():
    """As ``warm_up_kernels``, for active_ftc and the rigid body (their nodes call this).

    A two-tick hover with active_ftc on the rigid-body plant (the detector and the rigid
    kernels), then the law's ``warm_up`` (the reduced-attitude law runs only after a switch,
    so the hover never reaches it): the first tick after a total loss is not the one that
    pays the cache load.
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
    loop.attitude.warm_up()
