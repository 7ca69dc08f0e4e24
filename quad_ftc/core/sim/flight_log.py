"""A flight's time series, one row per attitude-loop tick: what metrics are computed from.

The offline runner fills it directly; the bag scorer rebuilds it from recorded topics.
Both then go through the same ``quad_ftc.core.metrics.scorecard``.
"""

from dataclasses import dataclass, fields

import numpy as np
from quad_ftc.core.jit import jit, specialised
from quad_ftc.core.model.dynamics import mix


@dataclass
class FlightLog:
    """Arrays indexed by tick k (time t_s[k]); angles in rad, SI units throughout.

    Row k holds the state sampled at t_s[k] and the commands computed from it, which the
    plant then held over [t_s[k], t_s[k+1]).
    """

    t_s: np.ndarray                  # (n,)
    state: np.ndarray                # (n, 12): quad_ftc.core.model.dynamics layout
    position_ref_m: np.ndarray       # (n, 3)
    attitude_ref_rad: np.ndarray     # (n, 3): roll, pitch, yaw setpoint used by the law
    rotor_force_cmd_n: np.ndarray    # (n, 4): F1..F4 commanded (the wrench is derived)
    effectiveness: np.ndarray        # (n, 4): 1 - gamma per rotor, as applied
    surface: np.ndarray              # (n, 3): s_i
    switching_gain: np.ndarray       # (n, 3): Gamma_hat_i
    fault_estimate: np.ndarray       # (n, 3): W^T V [rad/s^2] (zeros for NASMC)
    regulates_xy: bool = True        # False in cases 1-2 (x, y not regulated)
    # active_ftc only (None otherwise): the fault detector's output at t_s[k] and the law
    # that computed row k's commands.
    effectiveness_estimate: np.ndarray = None   # (n, 4): estimated 1 - gamma per rotor
    detector_alarm: np.ndarray = None           # (n, 4): 1 where the rotor is in alarm
    active_law: np.ndarray = None               # (n,): index into ACTIVE_LAWS (0 MASMC)
    # World flights only (None in the ideal world; ``state`` is then still the truth): what
    # the controllers read at t_s[k] (after the delay), the IMU sample, the air, the rotors.
    measured_state: np.ndarray = None           # (n, 12): the dynamics layout
    imu: np.ndarray = None                      # (n, 6): gyro [rad/s], accel [m/s^2], body
    wind_m_s: np.ndarray = None                 # (n, 3): air velocity over the tick, world
    rotor_speed_rad_s: np.ndarray = None        # (n, 4): at t_s[k]
    # The attitudes as their Odometry messages carry them (x, y, z, w): the measured-vs-true
    # attitude error is their angle, with no sines and cosines of Euler angles a tick.
    measured_quaternion_xyzw: np.ndarray = None   # (n, 4): measured_state's (/quad/state)
    true_quaternion_xyzw: np.ndarray = None       # (n, 4): the truth's (/quad/state/truth)

    def __len__(self):
        return len(self.t_s)

    def commanded_wrench(self, vehicle):
        """(U1 [N], (n, 3) torques [N m]) the rotor commands ask for (mixer of eq. 1).

        Derived from the rotor commands rather than logged, so a bag needs no torque topic
        and the offline log and the bag agree to the bit.
        """
        f = self.rotor_force_cmd_n
        u1, roll, pitch, yaw = mix(f[:, 0], f[:, 1], f[:, 2], f[:, 3], vehicle.arm_length_m,
                                   vehicle.thrust_coefficient_n_s2,
                                   vehicle.drag_torque_coefficient_n_m_s2)
        return u1, np.column_stack([roll, pitch, yaw])

    def array_fields(self):
        """Names of the per-tick arrays this log has."""
        return [f.name for f in fields(self)
                if f.name != 'regulates_xy' and getattr(self, f.name) is not None]

    def equals(self, other, atol=0.0):
        """Tell whether every array matches ``other`` within ``atol`` (0: bit-identical)."""
        if self.array_fields() != other.array_fields():
            return False
        for name in self.array_fields():
            a, b = getattr(self, name), getattr(other, name)
            if a.shape != b.shape:
                return False
            if atol == 0.0:
                if not np.array_equal(a, b):
                    return False
            elif not np.allclose(a, b, rtol=0.0, atol=atol):
                return False
        return self.regulates_xy == other.regulates_xy


# The columns of a flat row, in FlightLog field order: (field, width). The one table of log
# columns: the row offsets below, the builder, ``table_to_log`` and the flight kernel's writes
# all come from it.
LOG_COLUMNS = (('t_s', 1), ('state', 12), ('position_ref_m', 3), ('attitude_ref_rad', 3),
               ('rotor_force_cmd_n', 4), ('effectiveness', 4), ('surface', 3),
               ('switching_gain', 3), ('fault_estimate', 3))
# active_ftc's columns (a second table: a flight without a detector has none).
DETECTION_COLUMNS = (('effectiveness_estimate', 4), ('detector_alarm', 4), ('active_law', 1))
# A world flight's columns (a third table: an ideal flight has none).
WORLD_COLUMNS = (('measured_state', 12), ('imu', 6), ('wind_m_s', 3), ('rotor_speed_rad_s', 4),
                 ('measured_quaternion_xyzw', 4), ('true_quaternion_xyzw', 4))


def _offsets(columns):
    """Where each column of ``columns`` starts in a row, and the row's width."""
    starts = []
    column = 0
    for _, width in columns:
        starts.append(column)
        column += width
    return tuple(starts), column


# ROW_FLOATS (36 float64 a tick) is what bounds a flight's memory.
(T_S, STATE, POSITION_REF, ATTITUDE_REF, ROTOR_FORCE_CMD, EFFECTIVENESS, SURFACE,
 SWITCHING_GAIN, FAULT_ESTIMATE), ROW_FLOATS = _offsets(LOG_COLUMNS)
# A law's telemetry (s, Gamma_hat, W^T V: AttitudeCommand.telemetry) is the row's last
# three columns, in its own order.
TELEMETRY = SURFACE
(ESTIMATE, ALARM, ACTIVE_LAW), DETECTION_FLOATS = _offsets(DETECTION_COLUMNS)
(MEASURED_STATE, IMU, WIND, ROTOR_SPEED, MEASURED_QUATERNION, TRUE_QUATERNION), WORLD_FLOATS = \
    _offsets(WORLD_COLUMNS)


@jit
def write_row(log, k, t_s, state, position_ref_m, attitude_ref_rad, forces_n, effectiveness,
              telemetry):
    """Write tick ``k`` into ``log``, ROW_FLOATS x ticks (column-major: a column an array).

    The offsets are LOG_COLUMNS'; ClosedLoop's builder and the flight kernel both write so.
    """
    log[T_S, k] = t_s
    for j in range(12):
        log[STATE + j, k] = state[j]
    for j in range(3):
        log[POSITION_REF + j, k] = position_ref_m[j]
        log[ATTITUDE_REF + j, k] = attitude_ref_rad[j]
    for j in range(4):
        log[ROTOR_FORCE_CMD + j, k] = forces_n[j]
        log[EFFECTIVENESS + j, k] = effectiveness[j]
    for j in range(9):
        log[TELEMETRY + j, k] = telemetry[j]


# The builder's per-tick call, for a tick's floats and tuples (``jit.specialised``).
_write_row_call = specialised(write_row, np.zeros((ROW_FLOATS, 1)), 0, 0.0, (0.0,) * 12,
                              (0.0,) * 3, (0.0,) * 3, (0.0,) * 4, (0.0,) * 4, (0.0,) * 9)


@jit(inline=True)
def write_detection_row(table, k, estimate, alarm, active_law):
    """Write tick ``k``'s detection columns (DETECTION_FLOATS x ticks)."""
    for j in range(4):
        table[ESTIMATE + j, k] = estimate[j]
        table[ALARM + j, k] = alarm[j]
    table[ACTIVE_LAW, k] = active_law


@jit(inline=True)
def write_world_row(table, k, measured, truth, state_imu_wind, x):
    """Write tick ``k``'s world columns (ticks x WORLD_FLOATS); rotor speeds end ``x``.

    ``measured``, ``truth``: the tick's measured and true Odometry fields (13-tuples: their
    quaternions are logged); ``state_imu_wind``: the measured 12-state, the IMU sample (6)
    and the air velocity (3), tuples.

    Row-major, unlike the log's table: the scorecard reads these tick by tick (the measured
    state against the truth), and a row's floats are a few cache lines where the columns
    were 33 (a px4_sitl tick 30-70 ns faster, alternated processes).
    """
    measured_state, imu, wind_m_s = state_imu_wind
    for j in range(12):
        table[k, MEASURED_STATE + j] = measured_state[j]
    for j in range(6):
        table[k, IMU + j] = imu[j]
    for j in range(3):
        table[k, WIND + j] = wind_m_s[j]
    base = len(x) - 4
    for j in range(4):
        table[k, ROTOR_SPEED + j] = x[base + j]
    q = MEASURED_QUATERNION
    table[k, q], table[k, q + 1], table[k, q + 2], table[k, q + 3] = measured[3:7]
    q = TRUE_QUATERNION
    table[k, q], table[k, q + 1], table[k, q + 2], table[k, q + 3] = truth[3:7]


def attach_world_columns(log, table):
    """Set a FlightLog's world columns from a (ticks, WORLD_FLOATS) table (views)."""
    return _attach(log, table.T, WORLD_COLUMNS)


def attach_detection_columns(log, table):
    """Set a FlightLog's detection columns from a (DETECTION_FLOATS, ticks) table (views)."""
    return _attach(log, table, DETECTION_COLUMNS)


def _attach(log, table, columns):
    for name, array in zip((name for name, _ in columns),
                           _split(table, columns, column_major=True)):
        setattr(log, name, array)
    return log


class FlightLogBuilder:
    """Fills a preallocated table, one tick a column; converts to a FlightLog at the end.

    ``capacity``: the most ticks the flight can have (its tick count); memory is
    ROW_FLOATS * 8 bytes a tick whatever the flight does.
    """

    def __init__(self, regulates_xy, capacity):
        self.regulates_xy = regulates_xy
        self._table = np.empty((ROW_FLOATS, int(capacity)))
        self._n = 0
        self._detection = None   # (DETECTION_FLOATS, capacity): on first use
        self.world_table = None  # (capacity, WORLD_FLOATS): a world flight's (``with_world``)

    def with_world(self):
        """Keep the world columns too (the caller writes them with ``write_world_row``)."""
        self.world_table = np.empty((self._table.shape[1], WORLD_FLOATS))
        return self

    def append(self, t_s, state, position_ref_m, command, effectiveness, detection=None):
        """One tick: tuples of floats, the tick's AttitudeCommand and Detection (or None).

        A flight with a detector adds DETECTION_COLUMNS: its estimate and alarms, and the
        command's active law.
        """
        _write_row_call(self._table, self._n, t_s, state, position_ref_m,
                        command.attitude_ref_rad, command.rotor_forces_n, effectiveness,
                        command.telemetry)
        if detection is not None:
            if self._detection is None:
                self._detection = np.zeros((DETECTION_FLOATS, self._table.shape[1]))
            self._detection[:, self._n] = (detection.effectiveness + detection.alarm
                                           + (command.active_law,))
        self._n += 1

    def build(self):
        """Return the FlightLog of every appended tick."""
        log = table_to_log(self._table[:, :self._n], self.regulates_xy, column_major=True)
        if self._detection is not None:
            attach_detection_columns(log, self._detection[:, :self._n])
        if self.world_table is not None:
            attach_world_columns(log, self.world_table[:self._n])
        return log


def _split(table, columns, column_major=False):
    """Cut ``table`` into the arrays of ``columns`` (see ``table_to_log``)."""
    arrays = []
    for start, (_, width) in zip(_offsets(columns)[0], columns):
        if column_major:
            block = table[start:start + width]
            arrays.append(block[0] if width == 1 else block.T)
        else:
            block = table[:, start:start + width]
            arrays.append(block[:, 0].copy() if width == 1 else block.copy())
    return arrays


def table_to_log(table, regulates_xy, column_major=False):
    """Split a table of ticks (FlightLog field order) into a FlightLog.

    ``table`` is (ticks, ROW_FLOATS), copied field by field into contiguous arrays; or, with
    ``column_major``, (ROW_FLOATS, ticks), whose fields become views with contiguous
    columns (no copy: what the flight kernel writes, since every metric reads whole
    columns). Either way the values, and so the scorecard, are the same.
    """
    return FlightLog(**dict(zip((name for name, _ in LOG_COLUMNS),
                                _split(table, LOG_COLUMNS, column_major))),
                     regulates_xy=regulates_xy)
