"""A world's part of the tick: wind, sensors, delays and the plant with rotor speeds.

Tick k of a world flight (core/sim/runner.py writes the whole order; the compiled kernel and
plant_sim call these same functions in it):

  0. ``world_sense`` first: the air of tick k, steady plus Dryden row k, held over the tick;
  1. then, from the truth at t_k, the IMU sample (bias walk, then truth + bias +
     white noise) and the measured odometry: the pose drawn on pose ticks and held between,
     the body rates the gyro's (or the truth's), into the measurement ring; the controllers
     read the row of tick max(k - N, 0) (N = the world's delay in ticks);
  2-3. the position loop, the detector and the attitude law, on the measured odometry;
  4. ``world_actuate``: the command into the command ring; what acts over the tick is the
     command of tick k - D (the initial command before tick D);
  5. faults, split by mode (propeller, motor: core/model/faults.py);
  6. ``world_advance``: the plant and its rotor speeds over [t_k, t_k+1).

The accelerometer at t_k reads the specific force of the state at t_k with the air of tick k
and the propeller effectiveness that acted over the tick before (the one plant_sim holds
when it publishes tick k: the fault injector answers after).

Everything a tick changes is in the WorldArrays bundle (advanced in place); its random
numbers come in as a row of streams.tick_normals, never drawn here.

``WorldPlant`` is steps 0-1 and 4-6 around a plant, for the two callers that take a tick at
a time, the offline ClosedLoop and the graph's plant_sim (which senses when it publishes
tick k and steps when the tick's rotor command arrives): one sequence of calls, so the two
fly the same numbers. The compiled kernel calls the same functions in its own loop.
"""

from typing import NamedTuple

import numpy as np
from quad_ftc.core.jit import jit
from quad_ftc.core.model.frames import pose_to_state
from quad_ftc.core.model.rotation import body_rates_to_euler_rates
# Step 4: the rotor command that acts over tick k (that of tick k - D); the detector's
# model of the delay is the same ring (core/control/detection.py).
from quad_ftc.core.model.rotors import (advance_in_world, body_to_world_matrix,
                                        delayed_command as world_actuate, rotor_constants,
                                        ROTOR_COUNT, SCRATCH_ROWS, specific_force_in_m_s2,
                                        WithRotors)
from quad_ftc.core.model.sensors import (imu_bias_start, imu_bias_walk, imu_constants,
                                         imu_measure, noisy_pose, pose_sigmas)
from quad_ftc.core.model.wind import (dryden_constants, dryden_gust_m_s, dryden_start,
                                      dryden_step)
from quad_ftc.core.sim.streams import (DRYDEN_AT, IMU_WALK_AT, IMU_WHITE_AT, POSE_AT,
                                       TickNoise, turn_on_normals)
from quad_ftc.core.sim.termination import end_of_flight
from quad_ftc.core.sim.world import World

ODOMETRY_FIELDS = 13   # frames.state_to_odometry's tuple
POSE_STATE_FIELDS = 10   # frames.pose_to_state's tuple
# A measurement's row: its odometry fields, then the pose's part of its state.
MEASURED_FIELDS = ODOMETRY_FIELDS + POSE_STATE_FIELDS
# WorldArrays.floats: the small arrays the sensing step reads, packed in one (the named
# fields are views of it), so that a tick binds one array, not seven (each array a call
# binds costs two reference counts, about 7 ns, measured).
STEADY_AT, WIND_AT, PROPELLER_AT, SAMPLE_AT, TURN_ON_AT, SIGMAS_AT, HOLD_AT = (
    0, 3, 6, 10, 16, 22, 25)
WORLD_FLOATS_SIZE = HOLD_AT + MEASURED_FIELDS
IDEAL = World('ideal', '<ideal>', 'name: ideal\n')   # config/worlds/ideal.yaml's content


class WorldArrays(NamedTuple):
    """A world as the tick functions take it: constants, and state advanced in place."""

    has_imu: bool
    has_pose: bool            # pose noise (an odometry section)
    gyro_rates: bool          # the odometry's body rates are the gyro sample
    has_wind: bool
    has_gusts: bool           # Dryden on
    measurement_delay: int    # N ticks
    pose_every: int           # attitude ticks per pose sample
    imu: np.ndarray           # (2, 4) sensors.imu_constants
    imu_bias: np.ndarray      # (6,) gyro, accel [rad/s, m/s^2]: the random walk (from 0)
    imu_turn_on: np.ndarray   # (6,) the turn-on bias, constant over the flight
    pose_sigmas: np.ndarray   # (3,) position m, velocity m/s, attitude rad (per sample)
    pose_hold: np.ndarray     # (MEASURED_FIELDS,) the last pose sample: odometry fields, then
    #                           frames.pose_to_state of them
    measured_ring: np.ndarray  # (N + 1, MEASURED_FIELDS), the same columns
    command_ring: np.ndarray   # (D + 1, 4) [N]: D = the command delay in ticks
    initial_forces_n: np.ndarray   # (4,) what acts before tick D
    dryden: np.ndarray        # wind.dryden_constants
    dryden_state: np.ndarray  # (5,)
    steady_wind_m_s: np.ndarray   # (3,) world
    wind_m_s: np.ndarray      # (3,) this tick's air velocity, world
    rotors: np.ndarray        # rotors.rotor_constants
    last_propeller: np.ndarray   # (4,) propeller effectiveness of the tick before
    imu_sample: np.ndarray    # (6,) this tick's gyro [rad/s] and accel [m/s^2]
    scratch: np.ndarray       # (SCRATCH_ROWS, plant state + 4) advance_in_world's work space
    floats: np.ndarray        # (WORLD_FLOATS_SIZE,): imu_turn_on, pose_sigmas, pose_hold,
    #                           steady_wind_m_s, wind_m_s, last_propeller, imu_sample (views)


def world_arrays(world, entropy, flight, vehicle, initial_forces_n, state_size):
    """Build a world's bundle for one flight (the turn-on bias drawn from ``entropy``)."""
    dt_s = 1.0 / flight.attitude_rate_hz
    scale = world.noise_scale
    imu = np.zeros((2, 4))
    turn_on = np.zeros(6)
    if world.imu is not None:
        imu = imu_constants(**world.imu, noise_scale=scale, dt_s=dt_s)
        # Gazebo's IMU: a turn-on bias that stays, plus a random walk from 0
        # (gazebo_imu_plugin.cpp:195-235), not a walk started at the turn-on draw.
        imu_bias_start(turn_on, turn_on_normals(entropy), imu)
    odometry = world.odometry
    sigmas = np.zeros(3)
    if odometry is not None:
        sigmas = pose_sigmas(odometry['position_noise_density_m_rthz'],
                             odometry['velocity_noise_density_m_s_rthz'],
                             odometry['attitude_noise_density_rad_rthz'],
                             flight.attitude_rate_hz / world.pose_every(flight.attitude_rate_hz),
                             scale)
    n_delay = world.measurement_delay_ticks(flight.attitude_rate_hz)
    d_delay = world.command_delay_ticks
    wind = world.wind
    gusts = wind is not None and any(s > 0.0 for s in wind['dryden_sigma_m_s'])
    dryden = (dryden_constants(wind['dryden_sigma_m_s'], wind['dryden_altitude_m'],
                               wind['dryden_airspeed_m_s'], dt_s) if gusts
              else dryden_constants((0.0, 0.0, 0.0), 2.0, 1.0, dt_s))
    rotors = world.rotors
    floats = np.zeros(WORLD_FLOATS_SIZE)
    floats[STEADY_AT:STEADY_AT + 3] = wind['steady_m_s'] if wind else (0.0, 0.0, 0.0)
    floats[PROPELLER_AT:PROPELLER_AT + ROTOR_COUNT] = 1.0
    floats[TURN_ON_AT:TURN_ON_AT + 6] = turn_on
    floats[SIGMAS_AT:SIGMAS_AT + 3] = sigmas
    return WorldArrays(
        world.imu is not None, odometry is not None,
        odometry is not None and odometry['body_rates'] == 'gyro', wind is not None, gusts,
        n_delay, world.pose_every(flight.attitude_rate_hz), imu, np.zeros(6),
        floats[TURN_ON_AT:TURN_ON_AT + 6], floats[SIGMAS_AT:SIGMAS_AT + 3],
        floats[HOLD_AT:HOLD_AT + MEASURED_FIELDS], np.zeros((n_delay + 1, MEASURED_FIELDS)),
        np.zeros((d_delay + 1, ROTOR_COUNT)), np.array(initial_forces_n, dtype=np.float64),
        dryden, np.zeros(5), floats[STEADY_AT:STEADY_AT + 3], floats[WIND_AT:WIND_AT + 3],
        rotor_constants('none') if rotors is None else rotor_constants(
            rotors['dynamics'], rotors['time_constant_up_s'], rotors['time_constant_down_s'],
            1.0 / flight.physics_rate_hz),
        floats[PROPELLER_AT:PROPELLER_AT + ROTOR_COUNT], floats[SAMPLE_AT:SAMPLE_AT + 6],
        np.zeros((SCRATCH_ROWS, state_size + ROTOR_COUNT)), floats)


def flight_world(world, case, flight):
    """Return the world a flight of ``case`` flies by the world path (None: the ideal loop).

    A world with every part off is the ideal world, flown by today's code to the bit,
    unless the case has a motor fault (``mode: motor``), which needs the rotor speeds:
    it then flies the world path in that ideal world. The world's rates are checked
    against the flight's.
    """
    if world is None:
        if not case.faults.has_motor_faults:
            return None
        world = IDEAL
    if world.ideal and not case.faults.has_motor_faults:
        return None
    world.check_rates(flight.attitude_rate_hz)
    return world


def streams_used(arrays):
    """Return the noise streams (streams.STREAMS ids) a world's tick reads."""
    used = set()
    if arrays.has_imu:
        used |= {1, 2, 3, 4}
    if arrays.has_pose:
        used.add(6)
    if arrays.has_gusts:
        used.add(7)
    return frozenset(used)


def flight_entropy(case, entropy=None):
    """Return the entropy of a flight's noise: ``entropy`` as ints, or (case.seed,) if empty.

    ``quad-ftc sim --seed S`` gives (S,); a campaign row (seed, grid point, sample,
    replicate); plant_sim's ``world_entropy`` parameter, empty by default.
    """
    return (case.seed,) if entropy is None or len(entropy) == 0 else tuple(
        int(e) for e in entropy)


class WorldPlant:
    """A plant flown in a world: the truth with rotor speeds, the world's state, its noise.

    Tick k is ``sense(k)`` (steps 0-1, at t_k) and then, on the tick's rotor command,
    ``step(k, ...)`` (steps 4 and 6, with the end of the flight between): ClosedLoop calls
    them in one go, plant_sim when it publishes tick k and when its inputs are in.
    ``plant``: the plant as ``build.make_plant`` makes it (its state becomes a view of
    ``full_state``); ``initial_forces_n``: the rotor command before the first one (the
    attitude law's initial command: hover), at whose steady speeds the rotors start.
    """

    def __init__(self, plant, world, entropy, flight, vehicle, initial_forces_n):
        self.plant = WithRotors(plant, initial_forces_n)
        self.arrays = world_arrays(world, entropy, flight, vehicle, initial_forces_n,
                                   len(plant.state))
        self.noise = TickNoise(entropy, self.arrays.pose_every, streams_used(self.arrays))
        self.substeps = flight.physics_substeps

    @property
    def full_state(self):
        """Return the plant's state and the rotor speeds [rad/s] (the array advanced)."""
        return self.plant.full_state

    def sense(self, k):
        """Run steps 0-1 of tick k (air, IMU, odometry); return (truth, measured).

        Both are Odometry field tuples (13): the truth at t_k, and what the controllers read
        at t_k (world_sense). Called once per tick, in tick order (the walks advance).
        """
        truth = self.plant.odometry_fields()
        normals, row = self.noise.rows(k)
        measured = world_sense(k, self.plant.full_state, truth, self.arrays, normals, row,
                               self.plant.constants)
        return truth, measured

    def step(self, k, forces_cmd_n, propeller, motor, measured_state):
        """Run steps 4-6 of tick k; return (outcome, reason) if the flight ends here, else None.

        ``forces_cmd_n``: the tick's rotor command (into the command delay); ``propeller``,
        ``motor``: the effectiveness of each fault mode over the tick; ``measured_state``:
        the 12-state the controllers saw (termination checks it is finite). The end of the
        flight is judged on the truth and the command that acts (core/sim/termination.py).
        """
        arrays = self.arrays
        applied = world_actuate(k, forces_cmd_n, arrays.command_ring, arrays.initial_forces_n)
        end = end_of_flight(self.plant.state, applied, measured_state)
        if end is None:
            world_advance(self.plant.full_state, applied, propeller, motor, arrays.floats,
                          self.plant.dt_s, self.substeps, self.plant.constants, arrays.rotors,
                          arrays.scratch)
        return end


@jit
def world_sense(k, x, truth, world, normals, row, constants):
    """Run steps 0-1 of tick k (``world_sense_in``); return the measured odometry (13-tuple).

    For a caller that takes a tick at a time (WorldPlant): the attitude's matrix from ``x``.
    """
    world_sense_in((k, row), x, (body_to_world_matrix(x), truth), normals, constants,
                   sense_flags(world), world.dryden, world.dryden_state, world.imu,
                   world.imu_bias, world.floats, world.measured_ring)
    return world_measured(k, world)


@jit(inline=True)
def sense_flags(world):
    """Return the sensing step's switches and counts (a tuple of scalars: no array to bind).

    (has_wind, has_gusts, has_imu, has_pose, gyro_rates, pose_every, measurement_delay).
    """
    return (world.has_wind, world.has_gusts, world.has_imu, world.has_pose, world.gyro_rates,
            world.pose_every, world.measurement_delay)


@jit(inline=True)
def world_sense_in(tick, x, seen, normals, constants, flags, dryden, dryden_state, imu,
                   imu_bias, floats, ring):
    """Run steps 0-1: tick k's air, IMU sample and the measured odometry the controllers read.

    ``tick``: (k, row), tick k's normals are row ``row`` of ``normals``; ``x``: the plant
    state with rotor speeds; ``seen``: (body_to_world, truth), its attitude's matrix
    (rotors.body_to_world_matrix) and its odometry fields (13-tuple), tuples of floats
    packed so that no array is bound twice; ``flags``: ``sense_flags``; the rest are
    WorldArrays' (``floats`` packs the small ones, at the ``*_AT`` offsets). The air of
    tick k goes into the wind (steady plus Dryden row k, held over the tick), the
    measurement into the ring, whose row of tick max(k - N, 0) the controllers read
    (``world_measured``, ``world_measured_state``).

    Inlined into the flight kernel, with the bundle's arrays, not the bundle: binding an
    array to a parameter costs two reference counts (the 17 of WorldArrays, passed twice a
    tick, were about 0.25 us, measured). So it makes no view (numba freed a view made in a
    function inlined with ``inline='always'`` twice: "double free"): the normals go to the
    models as tuples, and the arrays are read and written element by element.
    """
    k, row = tick
    body_to_world, truth = seen
    has_wind, has_gusts, has_imu, has_pose, gyro_rates, pose_every, delay = flags
    if has_wind:
        gust_u = 0.0
        gust_v = 0.0
        gust_w = 0.0
        if has_gusts:
            gust_normals = (normals[row, DRYDEN_AT], normals[row, DRYDEN_AT + 1],
                            normals[row, DRYDEN_AT + 2], normals[row, DRYDEN_AT + 3],
                            normals[row, DRYDEN_AT + 4])
            if k == 0:
                dryden_start(dryden_state, gust_normals, dryden)
            else:
                dryden_step(dryden_state, gust_normals, dryden)
            gust_u, gust_v, gust_w = dryden_gust_m_s(dryden_state, dryden)
        floats[WIND_AT] = floats[STEADY_AT] + gust_u
        floats[WIND_AT + 1] = floats[STEADY_AT + 1] + gust_v
        floats[WIND_AT + 2] = floats[STEADY_AT + 2] + gust_w
    accel = specific_force_in_m_s2(
        x, body_to_world, (floats[PROPELLER_AT], floats[PROPELLER_AT + 1],
                           floats[PROPELLER_AT + 2], floats[PROPELLER_AT + 3]),
        (floats[WIND_AT], floats[WIND_AT + 1], floats[WIND_AT + 2]), constants)
    gyro = (truth[10], truth[11], truth[12])
    if has_imu:
        if k > 0:
            imu_bias_walk(imu_bias, (
                normals[row, IMU_WALK_AT], normals[row, IMU_WALK_AT + 1],
                normals[row, IMU_WALK_AT + 2], normals[row, IMU_WALK_AT + 3],
                normals[row, IMU_WALK_AT + 4], normals[row, IMU_WALK_AT + 5]), imu)
        on = TURN_ON_AT
        measured = imu_measure((gyro[0] + floats[on], gyro[1] + floats[on + 1],
                                gyro[2] + floats[on + 2]),
                               (accel[0] + floats[on + 3], accel[1] + floats[on + 4],
                                accel[2] + floats[on + 5]),
                               imu_bias, (
                                   normals[row, IMU_WHITE_AT], normals[row, IMU_WHITE_AT + 1],
                                   normals[row, IMU_WHITE_AT + 2],
                                   normals[row, IMU_WHITE_AT + 3],
                                   normals[row, IMU_WHITE_AT + 4],
                                   normals[row, IMU_WHITE_AT + 5]), imu)
        for j in range(6):
            floats[SAMPLE_AT + j] = measured[j]
    else:
        for j in range(3):
            floats[SAMPLE_AT + j] = gyro[j]
            floats[SAMPLE_AT + 3 + j] = accel[j]
    if k % pose_every == 0:
        if has_pose:
            pose = noisy_pose(truth, (
                normals[row, POSE_AT], normals[row, POSE_AT + 1], normals[row, POSE_AT + 2],
                normals[row, POSE_AT + 3], normals[row, POSE_AT + 4],
                normals[row, POSE_AT + 5], normals[row, POSE_AT + 6],
                normals[row, POSE_AT + 7], normals[row, POSE_AT + 8]),
                (floats[SIGMAS_AT], floats[SIGMAS_AT + 1], floats[SIGMAS_AT + 2]))
        else:
            pose = truth
        for j in range(ODOMETRY_FIELDS):
            floats[HOLD_AT + j] = pose[j]
        # The pose's part of the state (Euler angles, world velocity), once a sample.
        converted = pose_to_state(pose)
        for j in range(POSE_STATE_FIELDS):
            floats[HOLD_AT + ODOMETRY_FIELDS + j] = converted[j]
    slot = k % (delay + 1)
    for j in range(10):
        ring[slot, j] = floats[HOLD_AT + j]
    for j in range(3):
        ring[slot, 10 + j] = floats[SAMPLE_AT + j] if gyro_rates else truth[10 + j]
    for j in range(ODOMETRY_FIELDS, MEASURED_FIELDS):
        ring[slot, j] = floats[HOLD_AT + j]


@jit(inline=True)
def world_measured(k, world):
    """Return the odometry the controllers read at tick k: the ring's row of max(k - N, 0)."""
    return world_measured_fields(k, world.measured_ring, world.measurement_delay)


@jit(inline=True)
def world_measured_fields(k, r, delay):
    """Return ``world_measured(k, world)`` from the world's measured_ring ``r`` and delay."""
    m = max(k - delay, 0) % (delay + 1)
    return (r[m, 0], r[m, 1], r[m, 2], r[m, 3], r[m, 4], r[m, 5], r[m, 6], r[m, 7], r[m, 8],
            r[m, 9], r[m, 10], r[m, 11], r[m, 12])


@jit(inline=True)
def world_measured_state(k, r, delay):
    """Return ``frames.odometry_to_state(world_measured(k, world))``, to the bit, as a tuple.

    ``r``: the world's measured_ring, ``delay`` its measurement_delay. The pose's part comes
    converted from the ring (``frames.pose_to_state`` of the sample); only the body rates,
    new each tick, are converted here.
    """
    m = max(k - delay, 0) % (delay + 1)
    at = ODOMETRY_FIELDS
    droll, dpitch, dyaw = body_rates_to_euler_rates(
        (r[m, at + 6], r[m, at + 7], r[m, at + 8], r[m, at + 9]),
        (r[m, 10], r[m, 11], r[m, 12]))
    return (r[m, 0], r[m, 1], r[m, 2], r[m, at], r[m, at + 1], r[m, at + 2], r[m, at + 3],
            r[m, at + 4], r[m, at + 5], droll, dpitch, dyaw)


@jit(inline=True)
def world_advance(x, applied_n, propeller, motor, floats, dt_s, n_steps, constants, rotors,
                  scratch):
    """Step 6: integrate the plant with rotor speeds over the tick, in the tick's air.

    The bundle's arrays it needs, not the bundle (WorldArrays: ``floats``, whose wind it
    reads and whose last_propeller keeps ``propeller`` for the next accelerometer sample,
    ``rotors``, ``scratch``): a call pays two reference counts for each array it is passed.
    Inlined (it makes no view; advance_in_world, which does, is called, with the wind as
    a tuple).
    """
    advance_in_world(x, applied_n, propeller, motor,
                     (floats[WIND_AT], floats[WIND_AT + 1], floats[WIND_AT + 2]), dt_s,
                     n_steps, constants, rotors, scratch)
    for j in range(ROTOR_COUNT):
        floats[PROPELLER_AT + j] = propeller[j]
