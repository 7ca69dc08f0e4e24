"""One compiled flight: the runner's whole tick loop in one numba call.

The offline ClosedLoop (core/sim/runner.py) calls the compiled per-tick functions from Python,
about 10 us a tick, most of it Python calling small kernels. ``fly`` runs the same tick
order (the runner's docstring) inside one compiled function that calls the very same
per-tick functions (frames, position_step, through_message, smc_command,
schedule_effectiveness, write_row, end_code, advance_with) on the same bundles, so its log is
bit-identical to ClosedLoop's (tests on cases 1-4 and on generated cases) at well under a
microsecond a tick. Campaigns and ``quad-ftc sim`` fly through it; the graph nodes keep
calling the per-tick functions one at a time.

Covered: either plant (eq. 1, or the rigid body of core/model/rigid_body.py) with a
sliding-mode law (NASMC or MASMC, or an outside law with a compiled ``command``:
``law_kernel``), or with active_ftc (the fault detector's ``detector_step`` and
``active_ftc_command``: MASMC, the switch and the reduced-attitude law, on the bundles the
fault_detector and attitude_controller nodes advance), and the PID position loop, any case,
flight, vehicle and world file (the world's steps are core/sim/world_tick.py's functions,
as ClosedLoop calls them; its noise, TICK_NORMALS floats a tick, is drawn by the kernel
itself a CHUNK_TICKS chunk of ticks at a time, as it reaches each: streams.fill_chunk). An
outside position law, or a plain Python attitude law, flies through ClosedLoop
(``supports``).
"""

from contextlib import contextmanager
import functools
import hashlib
import inspect
import os
from pathlib import Path
import sys
import threading
from typing import NamedTuple

import numpy as np
from quad_ftc.core.control.active_ftc import active_ftc_command, ActiveFtc, ActiveFtcParams
from quad_ftc.core.control.attitude import Airframe, smc_command, SMC_LAWS, SmcLaw
from quad_ftc.core.control.detection import detector_output, detector_step, FaultDetector
from quad_ftc.core.control.external import import_file, is_compiled, resolve_law
from quad_ftc.core.control.position import (AttitudeSetpoint, position_step, PositionLoop,
                                            ReferenceSample, through_message)
from quad_ftc.core.jit import borrowed, cache_dir, jit, JIT_ENABLED
from quad_ftc.core.model.dynamics import advance_with, plant_constants
from quad_ftc.core.model.faults import schedule_effectiveness
from quad_ftc.core.model.frames import (odometry_to_state, state_to_odometry,
                                        state_to_odometry_trig)
from quad_ftc.core.model.rigid_body import advance_rigid_with, rigid_state_to_odometry
from quad_ftc.core.model.rotation import euler_matrix, euler_trig, quaternion_to_matrix
from quad_ftc.core.model.rotors import WithRotors
from quad_ftc.core.model.vehicle import load_vehicle
from quad_ftc.core.sim.build import (make_attitude_controller, make_detector, make_plant,
                                     make_position_controller, tick_count)
from quad_ftc.core.sim.flight_log import (attach_detection_columns, attach_world_columns,
                                          DETECTION_FLOATS, ROW_FLOATS, table_to_log,
                                          WORLD_FLOATS, write_detection_row, write_row,
                                          write_world_row)
from quad_ftc.core.sim.reference import filter_sample, RollProfileReference
from quad_ftc.core.sim.scenario import check_run_length, PID
from quad_ftc.core.sim.streams import (CHUNK_TICKS, compiled_draws, entropy_words, fill_chunk,
                                       RESUME_SHAPE, streams_on, TICK_NORMALS)
from quad_ftc.core.sim.termination import end_code, FLYING
from quad_ftc.core.sim.world_tick import (flight_entropy, flight_world, IDEAL, SAMPLE_AT,
                                          sense_flags, streams_used, WIND_AT, world_actuate,
                                          world_advance, world_arrays, world_measured_fields,
                                          world_measured_state, world_sense_in, WorldArrays)
from quad_ftc.core.timing import NS_PER_S, period_ns


class Ticks(NamedTuple):
    """The flight's clock: how many ticks, how long, and what runs on which."""

    count: int               # attitude ticks in the flight
    period_ns: int           # of the attitude loop
    position_every: int      # the position loop runs on every this many ticks
    physics_substeps: int    # RK4 steps a tick
    physics_dt_s: float      # each of them


class PlantArrays(NamedTuple):
    """The plant (eq. 1, or the rigid body) as the kernel advances it."""

    state: np.ndarray        # the 12-state (13: the rigid body's), advanced in place
    constants: np.ndarray    # ``dynamics.plant_constants``
    scratch: np.ndarray      # (5, state size) RK4 work space
    full_state: np.ndarray   # in a world: the state then the rotor speeds (``state`` is
    #                          its view); in the ideal world ``state`` itself
    rigid: bool              # the rigid body (core/model/rigid_body.py), else eq. 1


class ActiveLoop(NamedTuple):
    """active_ftc's detector and switch (``on``), or an inert pair (every other law)."""

    on: bool
    detector: tuple          # FaultDetector.bundle: (model, limits, arrays)
    law: tuple               # ActiveFtc.bundle
    nominal: SmcLaw          # its MASMC's bundle and airframe (AttitudeLoop's are an outside
    airframe: Airframe       # law's in a law_kernel: of other types)
    table: np.ndarray        # (DETECTION_FLOATS, ticks): the log's detection columns


class WorldFlight(NamedTuple):
    """The world of a flight, or an inert one (``on`` False: the ideal world's code)."""

    on: bool
    arrays: WorldArrays
    normals: np.ndarray      # (CHUNK_TICKS, TICK_NORMALS): a chunk's (streams.fill_chunk)
    entropy_words: np.ndarray   # (n,) uint32: streams.entropy_words of the flight's entropy
    streams_on: np.ndarray   # (6,) bool: streams.streams_on of the streams the world reads
    noise_resume: np.ndarray   # RESUME_SHAPE uint64: where fill_chunk's generators stopped
    table: np.ndarray        # (ticks, WORLD_FLOATS): the log's world columns
    propeller: tuple         # FaultColumns of the propeller faults
    motor: tuple             # and of the motor faults


class AttitudeLoop(NamedTuple):
    """The attitude law's bundle, airframe, initial command (hover) and telemetry array.

    The telemetry is what the log's s, Gamma_hat and W^T V columns are written from.
    """

    law: SmcLaw              # an outside compiled law's own bundle in its kernel (law_kernel)
    airframe: Airframe
    initial_forces_n: tuple
    telemetry: np.ndarray


# The law's one tick, (t_s, state, setpoint, forces_prev_n, law, airframe) -> (forces_n,
# angles_d): NASMC and MASMC's here. ``law_kernel`` compiles a copy of this module where it
# is an outside law's ``command`` (a global, not an argument: numba inlines a global and
# caches the kernel that calls it; it can do neither for a function passed in).
attitude_command = smc_command


class PositionPid(NamedTuple):
    """The position loop's constants and its error integral (advanced in place)."""

    loop: PositionLoop
    error_integral_m_s: np.ndarray


class ReferenceFilters(NamedTuple):
    """The case's reference as eq. 34 filters: roll profile (cases 1-2) or waypoints."""

    has_roll: bool           # RollProfileReference: hold ``position_m``, filter the roll
    position_m: tuple
    initial: np.ndarray      # (4,): each filter's start, x y z roll
    jump_t_s: np.ndarray     # (4, J): jump times, the first ``count[i]`` valid
    jump_size: np.ndarray    # (4, J)
    count: np.ndarray        # (4,) int64
    constants: np.ndarray    # (3,): wn^2, zeta wn, damped frequency (``filter_sample``)


class FaultColumns(NamedTuple):
    """The case's faults as FaultSchedule.arrays (rotor index 0..3, gamma, times)."""

    rotor: np.ndarray
    loss: np.ndarray         # gamma (eq. 5)
    onset_s: np.ndarray
    ramp_s: np.ndarray
    end_s: np.ndarray


@jit
def _filter(filters, i, t_s):
    """Sample filter ``i`` of ``filters`` at ``t_s``: (y, y', y'')."""
    n = filters.count[i]
    c = filters.constants
    return filter_sample(t_s, filters.initial[i], filters.jump_t_s[i, :n],
                         filters.jump_size[i, :n], c[0], c[1], c[2])


@jit
def sample_reference(t_s, filters):
    """Sample the case's reference at ``t_s`` (as RollProfileReference, WaypointReference)."""
    if filters.has_roll:
        hold_m = filters.position_m
        return ReferenceSample((hold_m[0], hold_m[1], hold_m[2]), (0.0, 0.0, 0.0),
                               (0.0, 0.0, 0.0), 0.0, True, _filter(filters, 3, t_s))
    x, vx, ax = _filter(filters, 0, t_s)
    y, vy, ay = _filter(filters, 1, t_s)
    z, vz, az = _filter(filters, 2, t_s)
    return ReferenceSample((x, y, z), (vx, vy, vz), (ax, ay, az), 0.0, False, (0.0, 0.0, 0.0))


@jit
def fly_kernel(log, ticks, plant, attitude, position, reference, faults, world, active, first,
               last, carry):
    """Fly ticks [first, last) into ``log`` (ROW_FLOATS x ticks.count).

    Return (ticks written, end code, carry): ``carry`` is what the next tick reads of the
    ones before (the rotor command, the attitude setpoint and the reference sample), for
    the call that flies on from ``last``; the first call's is ``start_carry``'s. The bundles
    are this module's; the plant's state, the law's adaptive state and the position loop's
    integral advance in place (and, in a world, ``world``'s arrays). A world flight draws
    its normals a CHUNK_TICKS chunk at a time into ``world.normals`` as it reaches each chunk
    (streams.fill_chunk), so a flight that ends early draws no further.
    """
    # Every array the loop passes on, without reference counting (jit.borrowed: the call's
    # arguments own them for its length, and none leaves it).
    log, plant, attitude, position, reference, faults, world, active = borrowed(
        (log, plant, attitude, position, reference, faults, world, active))
    # The bundles' parts, named once before the loop: the loop then holds the arrays
    # themselves (with smc_command inlined, about 7 % less a tick than reading them out of
    # the bundles every tick; an in-process A/B on case 3).
    x = plant.state
    full = plant.full_state
    constants = plant.constants
    scratch = plant.scratch
    law = attitude.law
    airframe = attitude.airframe
    telemetry = attitude.telemetry
    loop = position.loop
    integral = position.error_integral_m_s
    rigid = plant.rigid
    active_on = active.on
    detector_model, detector_limits, detector_arrays = active.detector
    switch = active.law[0]
    detection_table = active.table
    rotor, loss, onset_s, ramp_s, end_s = faults
    in_world = world.on
    w = world.arrays
    command_ring = w.command_ring
    initial_forces = w.initial_forces_n
    rotors = w.rotors
    world_scratch = w.scratch
    p_rotor, p_loss, p_onset, p_ramp, p_end = world.propeller
    m_rotor, m_loss, m_onset, m_ramp, m_end = world.motor
    # No fault of a mode: its effectiveness is 1.0 (schedule_effectiveness's of no faults).
    has_propeller = len(p_rotor) > 0
    has_motor = len(m_rotor) > 0
    forces, setpoint, sample = carry
    normals = world.normals
    words = world.entropy_words
    drawn = world.streams_on
    noise_resume = world.noise_resume
    chunk_start = first
    flags = sense_flags(w)
    delay = w.measurement_delay
    dryden = w.dryden
    dryden_state = w.dryden_state
    imu = w.imu
    imu_bias = w.imu_bias
    floats = w.floats
    ring = w.measured_ring
    for k in range(first, last):
        t_s = (k * ticks.period_ns) / NS_PER_S                         # timing.stamp_to_s
        if in_world:                                                   # 1. sample
            if k == first or k % CHUNK_TICKS == 0:   # the chunk's normals, as it starts
                chunk_start = k
                fill_chunk(normals, words, k, min(k - k % CHUNK_TICKS + CHUNK_TICKS, last),
                           w.pose_every, drawn, noise_resume)
            if rigid:
                matrix = quaternion_to_matrix(x[3], x[4], x[5], x[6])
                truth = rigid_state_to_odometry(x)
            else:   # the truth's sines and cosines once, for its Odometry and the IMU
                trig = euler_trig(x[3], x[4], x[5])
                matrix = euler_matrix(trig)
                truth = state_to_odometry_trig(x, trig)
            world_sense_in((k, k - chunk_start), full, (matrix, truth), normals, constants, flags,
                           dryden, dryden_state, imu, imu_bias, floats, ring)
            state = world_measured_state(k, ring, delay)
            # The tick's IMU sample (without an IMU: the truth's rates and specific force).
            sampled = (floats[SAMPLE_AT], floats[SAMPLE_AT + 1], floats[SAMPLE_AT + 2],
                       floats[SAMPLE_AT + 3], floats[SAMPLE_AT + 4], floats[SAMPLE_AT + 5])
            measured = world_measured_fields(k, ring, delay)
            # The detector and the reduced-attitude law read the Odometry.
            seen = measured if active_on else truth
        else:
            truth = rigid_state_to_odometry(x) if rigid else state_to_odometry(x)
            state = odometry_to_state(truth)
            seen = truth
            sampled = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        if k % ticks.position_every == 0:                              # 2. position loop
            sample = sample_reference(t_s, reference)
            setpoint = through_message(position_step(t_s, state, sample, loop, integral))
        if active_on:   # 2b. the detector fits [t_k-1, t_k); 3. the switch and the law
            # Without an IMU the detector reads none (ClosedLoop's: zeros).
            sensed = sampled if flags[2] else (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            detector_step(detector_model, detector_limits, detector_arrays, seen, state,
                          forces, sensed)
            estimate, alarm, total_loss_rotor = detector_output(detector_arrays)
            forces, angles_d = active_ftc_command(t_s, seen, state, setpoint, forces,
                                                  (estimate, total_loss_rotor),
                                                  active.nominal, active.airframe,
                                                  active.law)
            write_detection_row(detection_table, k, estimate, alarm, switch[0])
        else:
            forces, angles_d = attitude_command(t_s, state, setpoint,  # 3. attitude law
                                                forces, law, airframe)
        if in_world:
            applied = world_actuate(k, forces, command_ring, initial_forces)   # 4. delay
            propeller = (1.0, 1.0, 1.0, 1.0)                          # 5. faults by mode
            if has_propeller:
                propeller = schedule_effectiveness(t_s, p_rotor, p_loss, p_onset, p_ramp,
                                                   p_end)
            motor = (1.0, 1.0, 1.0, 1.0)
            if has_motor:
                motor = schedule_effectiveness(t_s, m_rotor, m_loss, m_onset, m_ramp, m_end)
            eff = (propeller[0] * motor[0], propeller[1] * motor[1], propeller[2] * motor[2],
                   propeller[3] * motor[3])
            write_row(log, k, t_s, odometry_to_state(truth), sample.position_m, angles_d,
                      forces, eff, telemetry)
            write_world_row(world.table, k, measured, truth, (
                state, sampled, (floats[WIND_AT], floats[WIND_AT + 1], floats[WIND_AT + 2])),
                full)
            code = end_code(x, applied, state)
            if code != FLYING:
                return k + 1, code, (forces, setpoint, sample)
            world_advance(full, applied, propeller, motor, floats,             # 6.
                          ticks.physics_dt_s, ticks.physics_substeps, constants, rotors,
                          world_scratch)
            continue
        eff = schedule_effectiveness(t_s, rotor, loss, onset_s, ramp_s,   # 4. faults
                                     end_s)
        write_row(log, k, t_s, state, sample.position_m, angles_d, forces, eff, telemetry)
        code = end_code(x, forces, state)
        if code != FLYING:
            return k + 1, code, (forces, setpoint, sample)
        if rigid:                                                      # 5. integrate
            advance_rigid_with(x, forces, eff, ticks.physics_dt_s, ticks.physics_substeps,
                               constants, scratch)
        else:
            advance_with(x, forces, eff, ticks.physics_dt_s, ticks.physics_substeps,
                         constants, scratch)
    return last, FLYING, (forces, setpoint, sample)


def start_carry(initial_forces_n):
    """Return ``fly_kernel``'s carry before tick 0: the initial command, zero setpoints."""
    return (initial_forces_n,
            AttitudeSetpoint(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0),
            ReferenceSample((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, False,
                            (0.0, 0.0, 0.0)))


def supports(controller, flight=None):
    """Tell whether ``fly`` covers this flight (else ClosedLoop flies it).

    Either plant with a sliding-mode law, active_ftc, or an outside law that has a compiled
    ``command`` (core/control/external.py's CompiledLaw), with the PID position loop.
    """
    if not JIT_ENABLED or getattr(flight, 'position_law', PID) != PID:   # an outside
        return False                                                       # one: Python
    if not compiled_draws():   # the kernel draws its noise: numba's ziggurat tables
        return False
    if controller.external:
        return is_compiled(resolve_law(controller.law))
    return controller.law in SMC_LAWS or controller.law == ActiveFtc.name


@functools.lru_cache(maxsize=1)
def _inert_active():
    """Return an ActiveLoop that is off: the kernel's types for a law without a detector.

    Built once a process, on the default vehicle (never advanced).
    """
    vehicle = load_vehicle()
    params = ActiveFtcParams()
    dt_s = 0.002
    law = ActiveFtc(params, vehicle, dt_s)
    return ActiveLoop(False, FaultDetector(params.detector, vehicle, dt_s).bundle, law.bundle,
                      law.nominal.smc.bundle, law.nominal.airframe,
                      np.zeros((DETECTION_FLOATS, 1)))


def _law_sources_digest(law):
    """SHA-256 of the Python files beside the law's module: its kernel's part of the key.

    numba checks only the timestamp of the file a kernel is defined in (see core/jit.py):
    an edit of the law, or of a helper module beside it, must name a new kernel file.
    """
    digest = hashlib.sha256()
    source = inspect.getsourcefile(law)
    for path in sorted(Path(source).resolve().parent.glob('*.py')):
        digest.update(path.name.encode() + b'\0' + path.read_bytes() + b'\0')
    return digest.hexdigest()


@functools.lru_cache(maxsize=None)
def law_kernel(reference):
    """Return ``fly_kernel`` compiled with the outside law ``reference``'s ``command``.

    A copy of this module's source, where ``attitude_command`` is that law's, is written
    once to numba's cache folder (named by this source, the reference and the law's files)
    and imported: its kernel is then compiled once on a machine and loaded from numba's
    cache in every later process, as the built-in laws' is.
    """
    law = resolve_law(reference)
    own = Path(__file__).read_text()
    key = hashlib.sha256('\0'.join((own, reference, _law_sources_digest(law))).encode())
    name = f'quad_ftc_law_kernel_{key.hexdigest()[:16]}'
    if name in sys.modules:
        return sys.modules[name].fly_kernel
    folder = cache_dir() / 'law_kernels'
    path = folder / f'{name}.py'
    if not path.is_file():
        folder.mkdir(parents=True, exist_ok=True)
        text = (f'{own}\n\n# Generated by quad_ftc.core.sim.flight_kernel.law_kernel: this '
                f'module, flying the\n# outside law {reference!r}.\n'
                f'from quad_ftc.core.control.external import resolve_law as _resolve_law\n'
                f'attitude_command = _resolve_law({reference!r}).command\n')
        partial = path.with_suffix(f'.{os.getpid()}.tmp')
        partial.write_text(text)
        os.replace(partial, path)   # whole or absent: another process may be writing it
    return import_file(path, name).fly_kernel


def _filters(reference):
    """Pack the reference's eq. 34 filters as a ReferenceFilters."""
    if isinstance(reference, RollProfileReference):
        filters = [None, None, None, reference.roll]
        position = tuple(float(v) for v in reference.position_m)
    else:
        filters = list(reference.axes) + [None]
        position = (0.0, 0.0, 0.0)
    jumps = max([len(f.jump_t_s) for f in filters if f is not None] + [1])
    initial = np.zeros(4)
    t = np.zeros((4, jumps))
    size = np.zeros((4, jumps))
    n = np.zeros(4, dtype=np.int64)
    consts = np.zeros(3)
    for i, f in enumerate(filters):
        if f is None:
            continue
        initial[i] = f.initial
        n[i] = len(f.jump_t_s)
        t[i, :n[i]] = f.jump_t_s
        size[i, :n[i]] = f.jump_size
        consts[:] = f.constants
    return ReferenceFilters(isinstance(reference, RollProfileReference), position, initial, t,
                            size, n, consts)


# A world flight draws its normals a CHUNK_TICKS chunk of ticks at a time, as the kernel
# reaches each: a flight that ends early draws no further (the paper's laws lose attitude
# in px4_sitl within seconds: drawing the whole duration first cost more than flying), and
# the chunk's array is one per process, refilled from chunk to chunk and flight to flight
# (a new one cost its page faults, a third of the draw, measured). A flight flown while
# another thread's holds it gets its own.
_normals_lock = threading.Lock()
_reused = np.zeros((CHUNK_TICKS, TICK_NORMALS))


@contextmanager
def _chunk_normals(world):
    """Yield the array a world flight's chunks of normals go into, for the flight."""
    if world is None:
        yield np.zeros((1, 1))
    elif not _normals_lock.acquire(blocking=False):
        yield np.zeros((CHUNK_TICKS, TICK_NORMALS))
    else:
        try:
            yield _reused
        finally:
            _normals_lock.release()


def _world_flight(world, case, flight, vehicle, entropy, initial_forces_n, shape, normals):
    """Build the WorldFlight of a flight: the world's bundle and its chunk's noise, or inert.

    ``shape``: (the plant's state size, the flight's ticks); ``normals``: the array ``fly``
    fills with each chunk's (``_chunk_normals``).
    """
    on = world is not None
    state_size, n_ticks = shape
    arrays = world_arrays(world or IDEAL, entropy, flight, vehicle, initial_forces_n,
                          state_size)
    table = np.empty((n_ticks if on else 1, WORLD_FLOATS))
    # Cells a chunk does not write (pose columns off pose ticks, streams not used) keep an
    # earlier chunk's or flight's numbers: the kernel reads none of them.
    return WorldFlight(on, arrays, normals,
                       entropy_words(entropy) if on else np.zeros(0, dtype=np.uint32),
                       streams_on(streams_used(arrays) if on else ()),
                       np.zeros(RESUME_SHAPE, dtype=np.uint64), table,
                       FaultColumns(*case.faults.propeller_arrays),
                       FaultColumns(*case.faults.motor_arrays))


def fly(case, controller, flight, vehicle, world=None, entropy=None):
    """Fly ``case`` in one compiled call; return (FlightLog, end code).

    The plant, law and position loop are built by the runner's own constructors, so their
    initial state is ClosedLoop's; ``world``, ``entropy`` are as ClosedLoop's.
    """
    check_run_length(case, flight)
    compiled_draws()   # the ziggurat's tables in place before the kernel compiles
    plant = make_plant(case, vehicle, flight)
    attitude = make_attitude_controller(controller, vehicle, flight)
    position = make_position_controller(case, vehicle, flight)
    n_ticks = tick_count(case, flight)
    table = np.empty((ROW_FLOATS, n_ticks))
    world = flight_world(world, case, flight)
    entropy = flight_entropy(case, entropy)
    full = plant.state
    if world is not None:
        full = WithRotors(plant, attitude.forces_n).full_state
    kernel = fly_kernel
    active = _inert_active()
    if controller.external:   # a CompiledLaw: its bundle, in its own kernel
        law = attitude.law
        kernel = law_kernel(controller.law)
        loop = AttitudeLoop(law.bundle, law.airframe, attitude.forces_n, law.telemetry)
    elif controller.law == ActiveFtc.name:   # MASMC, the detector and the switch
        nominal = attitude.nominal
        loop = AttitudeLoop(nominal.smc.bundle, nominal.airframe, attitude.forces_n,
                            nominal.smc.telemetry)
        detector = make_detector(controller, case, vehicle, flight, world).fault_detector
        active = ActiveLoop(True, detector.bundle, attitude.bundle, nominal.smc.bundle,
                            nominal.airframe, np.empty((DETECTION_FLOATS, n_ticks)))
    else:
        loop = AttitudeLoop(attitude.smc.bundle, attitude.airframe, attitude.forces_n,
                            attitude.smc.telemetry)
    bundles = (
        Ticks(n_ticks, period_ns(flight.attitude_rate_hz), flight.position_every,
              flight.physics_substeps, plant.dt_s),
        PlantArrays(plant.state, plant_constants(plant.vehicle, plant.integrator),
                    np.empty((5, len(plant.state))), full, plant.model == 'rigid_body'),
        loop,
        PositionPid(position.loop, position.error_integral_m_s),
        _filters(case.reference), FaultColumns(*case.faults.arrays))
    carry = start_carry(attitude.forces_n)
    with _chunk_normals(world) as normals:
        in_world = _world_flight(world, case, flight, vehicle, entropy, attitude.forces_n,
                                 (len(plant.state), n_ticks), normals)
        written, code, _ = kernel(table, *bundles, in_world, active, 0, n_ticks, carry)
    log = table_to_log(table[:, :written], case.reference.regulates_xy, column_major=True)
    if active.on:
        attach_detection_columns(log, active.table[:, :written])
    if world is not None:
        attach_world_columns(log, in_world.table[:written])
    return log, code
