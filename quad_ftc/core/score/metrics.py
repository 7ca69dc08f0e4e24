"""The scorecard: the one definition of every metric, for the offline runner and bags.

Everything is computed from a FlightLog. Fault events are found in the log itself (the
effectiveness each tick applied), so a bag scores exactly like an offline run of the same
flight. The definitions below are rendered into docs/scorecard.md
(``metric_definitions_markdown``; a test keeps the two equal).
"""

import math

import numpy as np

from quad_ftc.core.jit import compiled_in_process, jit
from quad_ftc.core.model.dynamics import mix, PITCH, ROLL, ROLL_RATE, VX, X, YAW, Z
from quad_ftc.core.sim.termination import CRASHED, DIVERGED, GROUND_TOLERANCE_M, GROUND_Z_M

ATTITUDE_BAND_DEG = 0.1
ALTITUDE_BAND_M = 0.03
FAULT_WINDOW_S = 10.0
# An error must stay inside its band this long to count as settled: a window cut short by
# the next event (two faults a tick apart) is not a recovery.
RECOVERY_HOLD_S = 1.0
# Beyond this angle between the thrust axis and its setpoint, attitude control is lost. The
# waypoint steps of cases 3-4 ask for 39 deg steps (the eq. 34 filter's reference
# acceleration jumps at a step), which the loop tracks within a fraction of a second.
ATTITUDE_LOSS_DEG = 60.0
ALTITUDE_LOSS_M = 1.0     # more than this below the altitude reference: altitude is lost
# A total rotor loss (cases 5-6): back within this (3-D) of the reference is recovered.
POSITION_BAND_M = 0.3
# A flight where a law gave up yaw and a rotor (active_ftc's reduced-attitude law: the log's
# active_law column above 0, from the switch on) is judged apart. Its spin-up swings the
# thrust axis through a transient (ideal case 6: 79 deg, beyond 60 deg for 0.128 s; px4_sitl
# cases 5-6: up to 94 deg, 0.13-0.17 s) and then holds position, so attitude is lost only
# where the thrust axis stays beyond ATTITUDE_LOSS_DEG this long without a break: PX4's
# failure detector's trigger time (FD_FAIL_R_TTRI = FD_FAIL_P_TTRI = 0.3 s beyond
# FD_FAIL_R = FD_FAIL_P = 60 deg; ArduCopter's crash_check holds 30 deg of lean-angle error
# for 2 s, a ground-crash test). A tumble (runs of a fraction of a turn) falls: the altitude
# bound and the ground catch it.
ATTITUDE_LOSS_HOLD_S = 0.3
# Its recovery is position-based (yaw given up, the attitude error never settles in the
# 0.1 deg band): the position error, 3-D (|z - z_ref| where x, y are not regulated), within
# POSITION_BAND_M for good (ideal cases 5-6: 2.7 s and 3.4 s after the fault; px4_sitl
# 6.4-8.5 s). RECOVERY_BASES: the recovery each kind of flight is judged on.
RECOVERY_BASES = ('attitude', 'position')
# The detector's estimate is scored from this long after an event's onset, and only where
# the rotor is commanded at least ESTIMATE_MIN_COMMAND_N (a rotor switched off says nothing).
ESTIMATE_SETTLE_S = 0.5
ESTIMATE_MIN_COMMAND_N = 0.1
AXES = ('roll', 'pitch', 'yaw')
# Outcomes, mildest first; a flight's outcome is the most severe that applies.
OUTCOMES = ('no_fault', 'recovered', 'degraded', 'lost_altitude', 'lost_attitude', CRASHED,
            DIVERGED)
LOSS_OUTCOMES = ('lost_altitude', 'lost_attitude', CRASHED, DIVERGED)
# Effectiveness changes smaller than this are rounding, not a fault.
_EFFECTIVENESS_TOLERANCE = 1e-12

DEFINITIONS = (
    ('outcome', 'the most severe of: `diverged` (a non-finite state or rotor command: the '
     'flight ends at that tick), `crashed` (more than 1 mm below the ground plane z = 0: the '
     'flight ends there), `lost_attitude` (the thrust axis more than '
     f'{ATTITUDE_LOSS_DEG:g}° from its setpoint; from the tick a law gave up yaw and a rotor '
     f'(`reduced_attitude_from_s`), more than {ATTITUDE_LOSS_DEG:g}° for '
     f'{ATTITUDE_LOSS_HOLD_S:g} s without a break), `lost_altitude` (more than '
     f'{ALTITUDE_LOSS_M:g} m below the altitude reference), `degraded` (kept control, never '
     'settled in the band of its recovery after the last fault event), `recovered` (settled: '
     '`recovery_time_s` is a number), `no_fault` (kept control, no fault event). '
     '`outcome_time_s` is when it happened (for `recovered`, when the error entered the band '
     'for good; for a held `lost_attitude`, when the tilt passed the bound; null for '
     '`degraded` and `no_fault`), `outcome_reason` says what was seen and which recovery '
     'was judged (a spinning flight: position-based, with its peak tilt)'),
    ('faults[]', 'fault events, found in the applied effectiveness: a drop on one or more '
     'rotors on one tick is one `fault` event (a ramp is one event: onset = the last tick '
     'before the effectiveness starts falling, `losses` = the whole drop until it settles, '
     '`ramp_s` its duration); a rise is a `fault_end` event. Per event: rotors, losses '
     '(gamma), the attitude and altitude recovery, peak attitude error, altitude drop and '
     'horizontal deviation in its window (onset to the next event, at most '
     f'{FAULT_WINDOW_S:g} s)'),
    ('{roll,pitch,yaw}_rmse_{pre,post}_fault_deg', 'RMS of angle − setpoint before the first '
     'fault event / from it to the end; `null` before a fault at t = 0'),
    ('{axis}_peak_error_{pre,post}_fault_deg', 'largest |angle − setpoint| in the same spans'),
    ('recovery_time_s', 'from the first fault event until the largest axis error enters the '
     f'{ATTITUDE_BAND_DEG:g}° band for good (it stays inside to the end of the flight, for at '
     f'least {RECOVERY_HOLD_S:g} s); `null` if it never does. Per event: until it stays in '
     'the band to the next event, for at least as long. Where a law gave up yaw '
     '(`reduced_attitude_from_s` a number): position-based, as '
     '`position_recovery_time_s` (|z − z_ref| where x, y are not regulated)'),
    ('altitude_drop_m', 'the largest (z_ref − z) in any fault event window'),
    ('altitude_recovery_time_s', f'as `recovery_time_s`, with |z − z_ref| within '
     f'{ALTITUDE_BAND_M * 100:g} cm'),
    ('position_rmse_m', 'RMS of |p − p_ref| over the flight; cases 3-4 only (`null` where x, '
     'y are not regulated)'),
    ('altitude_rmse_m', 'RMS of (z_ref − z) over the flight'),
    ('{axis}_control_effort_n2m2s', '∫ U_axis² dt, U the torque the rotor commands ask for '
     '(the mixer of F1..F4)'),
    ('{axis}_chattering_n_m', 'total variation Σ |U[k+1] − U[k]|'),
    ('{axis}_fault_estimate_rmse_rad_s2', 'after the first fault, RMS of (Ŵᵀ V − f), with '
     'f = (applied − commanded torque) / I_nominal, the fault term of eq. 8-11; `null` for '
     'NASMC'),
    ('position_recovery_time_s', f'as `recovery_time_s`, with |p − p_ref| (3-D) within '
     f'{POSITION_BAND_M:g} m; regulated x, y only (`null` in cases 1-2)'),
    ('detection_delay_s', 'active_ftc only (`null` otherwise): from the first fault event to '
     "the fault detector's first alarm on any rotor (a rotor's estimated loss above "
     '`detector_alarm_loss`, held). Per event: the same, and `isolated_rotor` (the rotor of '
     "that alarm; `isolated_correctly`: one of the event's rotors), "
     '`effectiveness_estimate_error` (the largest |estimate − applied effectiveness| of '
     f'its rotors from {ESTIMATE_SETTLE_S:g} s after the onset to the next event, where the '
     f'rotor is commanded at least {ESTIMATE_MIN_COMMAND_N:g} N)'),
    ('false_alarms', 'active_ftc only: alarms raised on a rotor whose applied effectiveness was '
     'still 1 over the tick the detector had just fitted'),
    ('effectiveness_estimate_rmse', 'active_ftc only: RMS of (estimate − applied '
     'effectiveness) over every rotor and tick, outside the first '
     f'{ESTIMATE_SETTLE_S:g} s of each event, where the rotor is commanded'),
    ('reduced_attitude_from_s', 'active_ftc only: when the reduced-attitude law took over '
     '(`null`: MASMC flew throughout)'),
    ('measured_{position,velocity,attitude,rate}_error_{rms,max}_{m,m_s,deg,rad_s}',
     'world flights only '
     '(absent in the ideal world, where the controllers read the truth): what the controllers '
     'read at each tick (`measured_state`: noisy, held between pose samples, delayed) against '
     'the truth at that tick. Position |p̂ − p| [m], velocity |v̂ − v| [m/s], attitude the '
     'angle of the rotation between the measured and the true attitude quaternions, as '
     'their Odometry messages carry them [deg], rate |η̂̇ − η̇| '
     'of the Euler rates [rad/s]; RMS and largest over the flight. The other metrics score '
     'the truth'),
    ('sim_time_s, wall_time_s', 'simulated and wall-clock duration of the loop; the wall '
     "time leaves out numba's import, compilation and cache loads, which `quad-ftc sim` "
     'gives apart as `compile_s` (a first flight pays them, later ones not)'),
)


def metric_definitions_markdown():
    """Render docs/scorecard.md's table of metric definitions (a test keeps it equal)."""
    lines = ['| key | definition |', '|---|---|']
    lines += [f'| `{key}` | {text} |' for key, text in DEFINITIONS]
    return '\n'.join(lines)


# -- fault events ------------------------------------------------------------------------

def _runs(ticks):
    """Split sorted tick indices into runs of consecutive ticks: [(first, last), ...]."""
    runs = []
    for k in ticks:
        if runs and k == runs[-1][1] + 1:
            runs[-1][1] = k
        else:
            runs.append([k, k])
    return [tuple(r) for r in runs]


def fault_events(log):
    """Every fault event of the log (see DEFINITIONS), in time order.

    Each event is a dict: kind ('fault' | 'fault_end'), onset_k (tick), rotors (1..4),
    losses (gamma of each rotor's change), ramp_s. Works on the applied effectiveness alone,
    so the offline log and the bag's give the same events.
    """
    eff = np.asarray(log.effectiveness, dtype=np.float64)
    n = len(eff)
    dt = float(log.t_s[1] - log.t_s[0]) if n > 1 else 0.0
    changes = []   # (onset tick, kind, rotor, loss, ramp ticks)
    for rotor in range(eff.shape[1] if n else 0):
        e = np.ascontiguousarray(eff[:, rotor])
        if e[0] < 1.0 - _EFFECTIVENESS_TOLERANCE:   # a fault already acting at t = 0
            changes.append((0, 'fault', rotor + 1, 1.0 - e[0], 0))
        if e.min() == e.max():
            continue   # the usual rotor: never changes
        diff = np.diff(e)
        for kind, ticks in (('fault', np.flatnonzero(diff < -_EFFECTIVENESS_TOLERANCE) + 1),
                            ('fault_end', np.flatnonzero(diff > _EFFECTIVENESS_TOLERANCE) + 1)):
            for first, last in _runs(ticks.tolist()):
                # A ramp from zero loss changes on every tick: its first sample (the onset)
                # still has the old level, so a multi-tick run began one tick earlier.
                onset = first - 1 if last > first else first
                before, after = e[first - 1], e[last]
                if kind == 'fault':
                    loss = 1.0 - after / before if before > 0.0 else 0.0
                else:
                    loss = 1.0 - before / after if after > 0.0 else 0.0
                changes.append((onset, kind, rotor + 1, float(loss), last - onset
                                if last > first else 0))
    events = {}
    for onset, kind, rotor, loss, ramp_ticks in sorted(changes):
        event = events.setdefault((onset, kind), {'kind': kind, 'onset_k': int(onset),
                                                  'rotors': [], 'losses': [], 'ramp_s': 0.0})
        event['rotors'].append(int(rotor))
        event['losses'].append(loss)
        event['ramp_s'] = max(event['ramp_s'], ramp_ticks * dt)
    return [events[key] for key in sorted(events, key=lambda k: (k[0], k[1] != 'fault'))]


def fault_onsets(log):
    """(tick index, rotor 1..4) of every rotor of every ``fault`` event (figures mark them)."""
    return [(e['onset_k'], r) for e in fault_events(log) if e['kind'] == 'fault'
            for r in e['rotors']]


def event_label(event, t_s):
    """One line naming an event: ``fault on rotor 2 (gamma 0.50) at 14 s``."""
    rotors = ', '.join(f'{r} (gamma {loss:.2f})' for r, loss in
                       zip(event['rotors'], event['losses']))
    what = 'fault on' if event['kind'] == 'fault' else 'fault ends on'
    ramp = f', ramp {event["ramp_s"]:g} s' if event['ramp_s'] else ''
    plural = 's' if len(event['rotors']) > 1 else ''
    return f'{what} rotor{plural} {rotors} at {t_s:g} s{ramp}'


# Per-event rows of the scorecard tables (text and HTML): (key, label, format).
EVENT_ROWS = (
    ('attitude_recovery_time_s', 'attitude recovery [s]', '{:.3f}'),
    ('peak_attitude_error_deg', 'peak attitude error [deg]', '{:.4f}'),
    ('altitude_drop_m', 'altitude drop [m]', '{:.4f}'),
    ('altitude_recovery_time_s', 'altitude recovery [s]', '{:.3f}'),
    ('horizontal_deviation_m', 'horizontal deviation [m]', '{:.4f}'),
    ('position_recovery_time_s', f'position recovery (< {POSITION_BAND_M} m) [s]', '{:.3f}'),
    ('detection_delay_s', 'detection delay [s]', '{:.3f}'),
    ('isolated_rotor', 'isolated rotor', '{}'),
    ('effectiveness_estimate_error', 'effectiveness estimate error', '{:.4f}'),
)


# -- building blocks ---------------------------------------------------------------------

def true_fault_term(log, vehicle):
    """f_i of eq. 8-11: (applied - commanded) torque / nominal inertia [rad/s^2], (n, 3)."""
    return np.column_stack(_true_fault_columns(log, vehicle))


def _true_fault_columns(log, vehicle):
    """``true_fault_term``'s three columns, each a contiguous array."""
    forces = np.clip(log.rotor_force_cmd_n, 0.0, vehicle.rotor_thrust_max_n)
    lost = (log.effectiveness - 1.0) * forces
    _, roll, pitch, yaw = mix(lost[:, 0], lost[:, 1], lost[:, 2], lost[:, 3],
                              vehicle.arm_length_m, vehicle.thrust_coefficient_n_s2,
                              vehicle.drag_torque_coefficient_n_m_s2)
    ix, iy, iz = vehicle.inertia_kg_m2
    return roll / ix, pitch / iy, yaw / iz


def thrust_axis_error_deg(state, attitude_ref_rad):
    """Angle between the body z axis and its setpoint's [deg], per tick (yaw-independent).

    The body z axis in the world is R e3 = (c phi s theta c psi + s phi s psi,
    c phi s theta s psi - s phi c psi, c phi c theta) (the columns of eq. 1's x, y, z rows).
    """
    def axis(roll, pitch, yaw):
        return np.column_stack([
            np.cos(roll) * np.sin(pitch) * np.cos(yaw) + np.sin(roll) * np.sin(yaw),
            np.cos(roll) * np.sin(pitch) * np.sin(yaw) - np.sin(roll) * np.cos(yaw),
            np.cos(roll) * np.cos(pitch)])

    actual = axis(state[:, ROLL], state[:, PITCH], state[:, YAW])
    wanted = axis(attitude_ref_rad[:, 0], attitude_ref_rad[:, 1], attitude_ref_rad[:, 2])
    return np.degrees(np.arccos(np.clip(np.sum(actual * wanted, axis=1), -1.0, 1.0)))


def _wrapped(angle_rad):
    """Return an angle difference in (-pi, pi]; one already inside is left to the bit.

    A spinning vehicle (the reduced-attitude law gives up yaw) crosses yaw = +-pi many times
    a second: its yaw error is the short way round, not 359 deg.
    """
    outside = np.abs(angle_rad) > np.pi
    if not outside.any():
        return angle_rad
    return np.where(outside, np.mod(angle_rad + np.pi, 2.0 * np.pi) - np.pi, angle_rad)


def _rms(values, axis=0):
    return np.sqrt(np.mean(np.square(values), axis=axis)) if len(values) else None


def settling_time_s(t_s, error, band, t0_s, t_end_s, hold_s=RECOVERY_HOLD_S):
    """Time from t0 until |error| enters ``band`` and stays there up to t_end.

    The stay must last at least ``hold_s`` (an interval cut short is not settled); None
    if it never does. ``t_end_s`` is exclusive: ticks in [t0, t_end) are looked at.
    """
    first, end = np.searchsorted(t_s, (t0_s, t_end_s))   # the ticks are in time order
    if end <= first:
        return None
    outside = np.flatnonzero(~(np.abs(error[first:end]) <= band))   # NaN is outside
    start = first + outside[-1] + 1 if len(outside) else first
    if start >= end or t_end_s - t_s[start] < hold_s - 1e-9:
        return None
    return float(t_s[start] - t0_s)


def _next_onset_s(events, j, t_s, t_end_s):
    """When the event after ``events[j]`` begins: the first with a later tick, else t_end.

    A fault and another rotor's fault end on one tick are two events of one instant; each
    is scored up to the next instant (an empty window has no peak).
    """
    later = [e['onset_k'] for e in events[j + 1:] if e['onset_k'] > events[j]['onset_k']]
    return float(t_s[later[0]]) if later else t_end_s


def _finite_or_none(value):
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def _first(mask):
    hits = np.flatnonzero(mask)
    return int(hits[0]) if len(hits) else None


def _rows_not_finite(array):
    """Boolean per row: any value not finite (one pass when, as usual, all are).

    A finite sum means every term is finite (inf and NaN propagate); a sum that overflows
    from finite terms only costs the exact check.
    """
    if math.isfinite(float(np.sum(array))):
        return np.zeros(len(array), dtype=bool)
    return ~np.isfinite(array).all(axis=1)


def yaw_abandoned_k(log):
    """First tick flown by a law that gave up yaw and a rotor, else None.

    The log's ``active_law`` (an index into active_ftc's ACTIVE_LAWS, 0 MASMC): above 0 is
    the reduced-attitude law, which abandons the lost rotor and spins for good.
    """
    return None if log.active_law is None else _first(log.active_law > 0.0)


def recovery_basis(card):
    """Return the recovery a scorecard (or a campaign row) is judged on (RECOVERY_BASES).

    ``position`` where a law gave up yaw (``reduced_attitude_from_s`` is a number), else
    ``attitude``: what its ``recovery_time_s`` measures.
    """
    return 'attitude' if card.get('reduced_attitude_from_s') is None else 'position'


def _tilt_runs(ticks):
    """(first, last) tick of each run of consecutive ticks in the sorted array ``ticks``."""
    if not len(ticks):
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    breaks = np.flatnonzero(np.diff(ticks) != 1)
    return np.r_[ticks[0], ticks[breaks + 1]], np.r_[ticks[breaks], ticks[-1]]


def _first_tilt_beyond(log, ticks):
    """Return (tick, angle) of the first of ``ticks`` whose thrust axis is beyond the bound.

    (None, None) if none is. Looked at in chunks that double from 64: in a flight that lost
    attitude every tick after the loss is a suspect (a px4_sitl flight: 1 ms of NumPy's
    trigonometry for one answer). A tick's angle is the same whatever chunk it is in
    (test/core/score/test_outcomes.py).
    """
    start, size = 0, 64
    while start < len(ticks):
        part = ticks[start:start + size]
        tilt = thrust_axis_error_deg(log.state[part], log.attitude_ref_rad[part])
        hits = np.flatnonzero(tilt > ATTITUDE_LOSS_DEG)
        if len(hits):
            return part[hits[0]], tilt[hits[0]]
        start, size = start + size, 2 * size
    return None, None


def flight_outcome(log, events, recovery_time_s, t_end_s, abs_error_sum_deg=None):
    """(outcome, time [s] or None, reason) of a flight; see DEFINITIONS.

    ``abs_error_sum_deg``: |roll error| + |pitch error| + |yaw error| per tick, if the
    caller has it (a speed-up). ``recovery_time_s``: the flight's (``recovery_basis``).
    """
    t = log.t_s
    k = _first(_rows_not_finite(log.state) | _rows_not_finite(log.rotor_force_cmd_n))
    if k is not None:
        bad = [f'state[{i}]' for i in np.flatnonzero(~np.isfinite(log.state[k]))] + [
            f'rotor {i + 1} command' for i in np.flatnonzero(~np.isfinite(
                log.rotor_force_cmd_n[k]))]
        return DIVERGED, float(t[k]), (f'not finite at t = {t[k]:g} s: '
                                       f'{", ".join(bad[:4])}{" ..." if len(bad) > 4 else ""}')
    with np.errstate(invalid='ignore'):
        k = _first(log.state[:, Z] < GROUND_Z_M - GROUND_TOLERANCE_M)
    if k is not None:
        return CRASHED, float(t[k]), (f'z = {log.state[k, Z]:.3f} m at t = {t[k]:g} s: '
                                      'through the ground plane')
    # The angle between the two thrust axes is at most the rotation between the attitudes,
    # which is at most the sum of the Euler-angle errors (the triangle inequality in SO(3)):
    # only the ticks where that sum passes the bound need the exact angle.
    if abs_error_sum_deg is None:
        abs_error_sum_deg = np.abs(np.degrees(_wrapped(log.state[:, ROLL:ROLL + 3]
                                                       - log.attitude_ref_rad))).sum(axis=1)
    suspect = np.flatnonzero(~(abs_error_sum_deg <= ATTITUDE_LOSS_DEG))
    spin_k = yaw_abandoned_k(log)
    # Before a law gave up yaw (and in every other flight): the first tick beyond the bound.
    if spin_k is None:
        k, angle = _first_tilt_beyond(log, suspect)
    else:
        tilt = thrust_axis_error_deg(log.state[suspect], log.attitude_ref_rad[suspect])
        beyond = tilt > ATTITUDE_LOSS_DEG
        first = _first(beyond & (suspect < spin_k))
        k, angle = (None, None) if first is None else (suspect[first], tilt[first])
    if k is not None:
        return 'lost_attitude', float(t[k]), (f'thrust axis {angle:.1f} deg from its '
                                              f'setpoint at t = {t[k]:g} s (bound '
                                              f'{ATTITUDE_LOSS_DEG:g} deg)')
    spin_note = ''
    if spin_k is not None:
        # From then on: a run beyond the bound that lasts the hold (ATTITUDE_LOSS_HOLD_S).
        dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
        late = suspect >= spin_k
        firsts, lasts = _tilt_runs(suspect[beyond & late])
        held = (lasts - firsts + 1) * dt
        longest = float(held.max()) if len(held) else 0.0
        long_runs = np.flatnonzero(held >= ATTITUDE_LOSS_HOLD_S - 1e-9)
        peak = float(np.max(thrust_axis_error_deg(log.state[spin_k:],
                                                  log.attitude_ref_rad[spin_k:])))
        if len(long_runs):
            k0, k1 = firsts[long_runs[0]], lasts[long_runs[0]]
            run = (suspect >= k0) & (suspect <= k1)
            return 'lost_attitude', float(t[k0]), (
                f'thrust axis beyond {ATTITUDE_LOSS_DEG:g} deg from its setpoint for '
                f'{held[long_runs[0]]:.3f} s from t = {t[k0]:g} s (up to '
                f'{tilt[run].max():.1f} deg; a law gave up yaw at t = {t[spin_k]:g} s: '
                f'bound {ATTITUDE_LOSS_DEG:g} deg held {ATTITUDE_LOSS_HOLD_S:g} s)')
        held_text = (f'beyond {ATTITUDE_LOSS_DEG:g} deg for {longest:.3f} s at most, under '
                     f'the {ATTITUDE_LOSS_HOLD_S:g} s hold' if len(held) else
                     f'never beyond {ATTITUDE_LOSS_DEG:g} deg')
        spin_note = (f' (position-based: a law gave up yaw at t = {t[spin_k]:g} s; the '
                     f'thrust axis at most {peak:.1f} deg from its setpoint, {held_text})')
    below = log.position_ref_m[:, Z] - log.state[:, Z]
    k = _first(below > ALTITUDE_LOSS_M)
    if k is not None:
        return 'lost_altitude', float(t[k]), (f'{below[k]:.2f} m below the altitude '
                                              f'reference at t = {t[k]:g} s (bound '
                                              f'{ALTITUDE_LOSS_M:g} m)')
    if not events:
        return 'no_fault', None, 'no fault event; kept control'
    if spin_k is None:
        what, band = 'the attitude error', f'{ATTITUDE_BAND_DEG:g} deg'
    else:
        what, band = 'the position error', f'{POSITION_BAND_M:g} m'
    if recovery_time_s is None:
        return 'degraded', None, (f'kept control; {what} never stayed within '
                                  f'{band} for {RECOVERY_HOLD_S:g} s to the '
                                  f'end after the last fault event{spin_note}')
    settled = float(t[events[0]['onset_k']]) + recovery_time_s
    return 'recovered', settled, (f'within {band} from t = {settled:g} s '
                                  f'to the end{spin_note}')


# -- the scorecard -----------------------------------------------------------------------

def scorecard(log, vehicle, case_name, controller_name, wall_time_s=None, has_network=None):
    """Every metric of a flight, as a JSON-ready dict (see DEFINITIONS).

    JSON-ready means strict JSON: a value that is not finite (a diverged flight's RMSE) is
    None, and ``outcome`` says why.
    """
    with np.errstate(all='ignore'):   # a diverged flight's inf and NaN become None below
        card = _scorecard(log, vehicle, case_name, controller_name, wall_time_s, has_network)
    return _strict(card)


def _strict(value):
    if isinstance(value, dict):
        return {k: _strict(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_strict(v) for v in value]
    if isinstance(value, float):
        return _finite_or_none(value)
    return value


def _scorecard(log, vehicle, case_name, controller_name, wall_time_s, has_network):
    t = log.t_s
    n = len(t)
    dt = float(t[1] - t[0]) if n > 1 else 0.0
    t_end = float(t[-1]) + dt if n else 0.0
    # Per-axis columns, contiguous: each metric below reads whole columns.
    errors = [np.degrees(_wrapped(log.state[:, ROLL + i] - log.attitude_ref_rad[:, i]))
              for i in range(3)]
    events = fault_events(log)
    faults = [e for e in events if e['kind'] == 'fault']
    first = faults[0]['onset_k'] if faults else n
    post_ticks = n - first
    card = {'case': case_name, 'controller': controller_name,
            'sim_time_s': round(t_end, 9), 'wall_time_s': wall_time_s}
    abs_errors = [np.abs(e) for e in errors]
    for i, axis in enumerate(AXES):
        for when, part, size in (('pre', slice(0, first), first),
                                 ('post', slice(first, n), n - first)):
            card[f'{axis}_rmse_{when}_fault_deg'] = _finite_or_none(_rms(errors[i][part]))
            card[f'{axis}_peak_error_{when}_fault_deg'] = _finite_or_none(
                np.max(abs_errors[i][part]) if size else None)
    z_err = log.position_ref_m[:, Z] - log.state[:, Z]
    xy_err = (np.hypot(*(log.state[:, X:X + 2] - log.position_ref_m[:, :2]).T)
              if log.regulates_xy else None)
    worst_axis = np.maximum(np.maximum(abs_errors[0], abs_errors[1]), abs_errors[2])
    rows = []
    for j, event in enumerate(events):
        k = event['onset_k']
        t0 = float(t[k])
        t_next = _next_onset_s(events, j, t, t_end)
        in_window = slice(*np.searchsorted(t, (t0, min(t_next, t0 + FAULT_WINDOW_S))))
        rows.append({
            'kind': event['kind'], 'onset_s': t0, 'rotors': event['rotors'],
            'losses': event['losses'], 'ramp_s': event['ramp_s'],
            'attitude_recovery_time_s': settling_time_s(t, worst_axis, ATTITUDE_BAND_DEG, t0,
                                                        t_next),
            'peak_attitude_error_deg': float(np.max(worst_axis[in_window])),
            'altitude_drop_m': float(max(0.0, np.max(z_err[in_window]))),
            'altitude_recovery_time_s': settling_time_s(t, z_err, ALTITUDE_BAND_M, t0,
                                                        t_next),
            'horizontal_deviation_m': (float(np.max(xy_err[in_window]))
                                       if log.regulates_xy else None),
        })
    position_err = (np.linalg.norm(log.state[:, X:X + 3] - log.position_ref_m, axis=1)
                    if log.regulates_xy else None)
    for j, (event, row) in enumerate(zip(events, rows)):
        t_next = _next_onset_s(events, j, t, t_end)
        row['position_recovery_time_s'] = (settling_time_s(t, position_err, POSITION_BAND_M,
                                                           row['onset_s'], t_next)
                                           if log.regulates_xy else None)
    detection = detection_metrics(log, events, rows, t_end)
    card['faults'] = rows
    t_first = float(t[events[0]['onset_k']]) if events else None
    card['position_recovery_time_s'] = (settling_time_s(t, position_err, POSITION_BAND_M,
                                                        t_first, t_end)
                                        if log.regulates_xy and events else None)
    card.update(detection)
    if yaw_abandoned_k(log) is None:
        card['recovery_time_s'] = (settling_time_s(t, worst_axis, ATTITUDE_BAND_DEG, t_first,
                                                   t_end) if events else None)
    else:   # yaw given up: position-based (RECOVERY_BASES), on the regulated axes
        card['recovery_time_s'] = (card['position_recovery_time_s'] if log.regulates_xy else
                                   settling_time_s(t, z_err, POSITION_BAND_M, t_first, t_end)
                                   if events else None)
    card['altitude_drop_m'] = max((r['altitude_drop_m'] for r in rows), default=0.0)
    card['altitude_recovery_time_s'] = (settling_time_s(t, z_err, ALTITUDE_BAND_M, t_first,
                                                        t_end) if events else None)
    outcome, outcome_time, reason = flight_outcome(log, events, card['recovery_time_s'], t_end,
                                                   abs_errors[0] + abs_errors[1] + abs_errors[2])
    if outcome != 'recovered' and card['recovery_time_s'] is not None:
        card['recovery_time_s'] = None   # settled, but control was lost first: not recovered
    card['outcome'] = outcome
    card['outcome_time_s'] = outcome_time
    card['outcome_reason'] = reason
    card['position_rmse_m'] = (float(_rms(np.linalg.norm(
        log.state[:, X:X + 3] - log.position_ref_m, axis=1))) if log.regulates_xy else None)
    card['altitude_rmse_m'] = float(_rms(z_err)) if n else None
    f = log.rotor_force_cmd_n
    _, *torques = mix(f[:, 0], f[:, 1], f[:, 2], f[:, 3], vehicle.arm_length_m,
                      vehicle.thrust_coefficient_n_s2, vehicle.drag_torque_coefficient_n_m_s2)
    if has_network is None:
        has_network = bool(np.any(log.fault_estimate != 0.0))
    f_true = _true_fault_columns(log, vehicle) if has_network and post_ticks else None
    for i, axis in enumerate(AXES):
        card[f'{axis}_control_effort_n2m2s'] = float(np.sum(np.square(torques[i])) * dt)
        card[f'{axis}_chattering_n_m'] = float(np.sum(np.abs(np.diff(torques[i]))))
        if has_network and post_ticks:
            card[f'{axis}_fault_estimate_rmse_rad_s2'] = float(
                _rms(log.fault_estimate[first:, i] - f_true[i][first:]))
        else:
            card[f'{axis}_fault_estimate_rmse_rad_s2'] = None
    card['bands'] = {'attitude_band_deg': ATTITUDE_BAND_DEG,
                     'altitude_band_m': ALTITUDE_BAND_M, 'fault_window_s': FAULT_WINDOW_S,
                     'recovery_hold_s': RECOVERY_HOLD_S,
                     'attitude_loss_deg': ATTITUDE_LOSS_DEG, 'altitude_loss_m': ALTITUDE_LOSS_M,
                     'position_band_m': POSITION_BAND_M}
    card['finite'] = outcome != DIVERGED
    if log.measured_state is not None:
        card.update(measurement_errors(log))
    return card


def attitude_difference_deg(quaternion_a_xyzw, quaternion_b_xyzw):
    """Angle of the rotation between two attitudes, per row of (n, 4) quaternions [deg].

    2 atan2(|vector part|, |w|) of q_a^-1 q_b: accurate at small angles, where the arccos
    of a dot product loses half the digits; the same for q and -q, and for quaternions of
    any norm (both parts scale alike), as a bag's may be.
    """
    ax, ay, az, aw = quaternion_a_xyzw.T
    bx, by, bz, bw = quaternion_b_xyzw.T
    w = aw * bw + ax * bx + ay * by + az * bz
    vx = aw * bx - ax * bw - ay * bz + az * by
    vy = aw * by + ax * bz - ay * bw - az * bx
    vz = aw * bz - ax * by + ay * bx - az * bw
    return np.degrees(2.0 * np.arctan2(np.sqrt(vx * vx + vy * vy + vz * vz), np.abs(w)))


MEASUREMENT_UNITS = {'position': 'm', 'velocity': 'm_s', 'attitude': 'deg', 'rate': 'rad_s'}
# The keys ``measurement_errors`` adds to a world flight's scorecard, in order.
MEASUREMENT_KEYS = tuple(f'measured_{name}_error_{stat}_{unit}'
                         for name, unit in MEASUREMENT_UNITS.items() for stat in ('rms', 'max'))


def measurement_errors(log):
    """Compute the measured-vs-true keys of a world flight's FlightLog (DEFINITIONS)."""
    views = (log.measured_state, log.state, log.measured_quaternion_xyzw,
             log.true_quaternion_xyzw)
    if compiled_in_process():   # the same bits (test/core/score/test_measurement_errors.py)
        columns = np.empty((len(MEASUREMENT_UNITS), len(log.state)))
        _measurement_error_pass(*views, columns)
        errors = dict(zip(MEASUREMENT_UNITS, columns))
    else:
        errors = measurement_error_columns(*views)
    card = {}
    for name, error in errors.items():
        unit = MEASUREMENT_UNITS[name]
        card[f'measured_{name}_error_rms_{unit}'] = (_finite_or_none(_rms(error))
                                                     if len(error) else None)
        card[f'measured_{name}_error_max_{unit}'] = (_finite_or_none(float(np.max(error)))
                                                     if len(error) else None)
    return card


def measurement_error_columns(measured_state, true_state, measured_xyzw, true_xyzw):
    """Return the measured-vs-true error of every tick, by quantity (MEASUREMENT_UNITS' order).

    Position, velocity and body-rate errors are the norms of the differences of the (n, 12)
    states; the attitude error is ``attitude_difference_deg`` of the (n, 4) quaternions.
    """
    return {
        'position': np.linalg.norm(measured_state[:, X:X + 3] - true_state[:, X:X + 3], axis=1),
        'velocity': np.linalg.norm(measured_state[:, VX:VX + 3] - true_state[:, VX:VX + 3],
                                   axis=1),
        'attitude': attitude_difference_deg(measured_xyzw, true_xyzw),
        'rate': np.linalg.norm(measured_state[:, ROLL_RATE:ROLL_RATE + 3]
                               - true_state[:, ROLL_RATE:ROLL_RATE + 3], axis=1),
    }


@jit(inline=True)
def _difference_norm(a, b, k, first):
    """|a[k, first:first + 3] - b[k, ...]| as np.linalg.norm sums it: (x^2 + y^2) + z^2."""
    dx = a[k, first] - b[k, first]
    dy = a[k, first + 1] - b[k, first + 1]
    dz = a[k, first + 2] - b[k, first + 2]
    return math.sqrt((dx * dx + dy * dy) + dz * dz)


@jit
def _measurement_error_pass(measured, true, measured_xyzw, true_xyzw, out):
    """Fill ``out`` (4, n) with ``measurement_error_columns``, tick by tick.

    The NumPy expressions' operations in their order (a 30 s px4_sitl flight: about 30
    whole-array passes in NumPy; one here). The attitudes come as their messages' quaternions:
    Euler angles would cost 12 sines and cosines a tick, most of this pass (3.3 against 0.6 ms
    for 30 000 ticks, measured).
    """
    to_degrees = 180.0 / math.pi   # np.degrees' factor
    for k in range(true.shape[0]):
        out[0, k] = _difference_norm(measured, true, k, X)
        out[1, k] = _difference_norm(measured, true, k, VX)
        ax, ay, az, aw = (measured_xyzw[k, 0], measured_xyzw[k, 1], measured_xyzw[k, 2],
                          measured_xyzw[k, 3])
        bx, by, bz, bw = true_xyzw[k, 0], true_xyzw[k, 1], true_xyzw[k, 2], true_xyzw[k, 3]
        w = aw * bw + ax * bx + ay * by + az * bz
        vx = aw * bx - ax * bw - ay * bz + az * by
        vy = aw * by + ax * bz - ay * bw - az * bx
        vz = aw * bz - ax * by + ay * bx - az * bw
        out[2, k] = (2.0 * math.atan2(math.sqrt(vx * vx + vy * vy + vz * vz), abs(w))
                     * to_degrees)
        out[3, k] = _difference_norm(measured, true, k, ROLL_RATE)


def detection_metrics(log, events, rows, t_end):
    """Score the fault detector (DEFINITIONS); writes its per-event keys into ``rows``.

    Returns the flight-level keys; every value is None for a flight without a detector.
    """
    keys = ('detection_delay_s', 'isolated_rotor', 'isolated_correctly',
            'effectiveness_estimate_error')
    top = {'detection_delay_s': None, 'false_alarms': None,
           'effectiveness_estimate_rmse': None, 'reduced_attitude_from_s': None}
    for row in rows:
        row.update(dict.fromkeys(keys))
    if log.effectiveness_estimate is None:
        return top
    t = log.t_s
    estimate, alarm, eff = log.effectiveness_estimate, log.detector_alarm, log.effectiveness
    # A rise: in alarm at tick k, not at k - 1. Row k's alarm is the fit of [t_k-1, t_k).
    rises = np.zeros_like(alarm, dtype=bool)
    rises[0] = alarm[0] > 0.0
    rises[1:] = (alarm[1:] > 0.0) & ~(alarm[:-1] > 0.0)
    healthy_before = np.ones_like(eff, dtype=bool)
    healthy_before[1:] = eff[:-1] >= 1.0 - _EFFECTIVENESS_TOLERANCE
    top['false_alarms'] = int(np.sum(rises & healthy_before))
    observable = np.abs(log.rotor_force_cmd_n) >= ESTIMATE_MIN_COMMAND_N
    settled = np.ones(len(t), dtype=bool)
    for j, (event, row) in enumerate(zip(events, rows)):
        k0 = event['onset_k']
        k_next = events[j + 1]['onset_k'] if j + 1 < len(events) else len(t)
        settled[k0:int(np.searchsorted(t, t[k0] + ESTIMATE_SETTLE_S))] = False
        if event['kind'] != 'fault':
            continue
        window = rises[k0:k_next]
        hit = np.flatnonzero(window.any(axis=1))
        if len(hit):
            k = k0 + int(hit[0])
            candidates = np.flatnonzero(rises[k])
            rotor = int(candidates[np.argmin(estimate[k, candidates])]) + 1
            row['detection_delay_s'] = float(t[k] - t[k0])
            row['isolated_rotor'] = rotor
            row['isolated_correctly'] = rotor in event['rotors']
        start = int(np.searchsorted(t, t[k0] + ESTIMATE_SETTLE_S))
        errors = [np.abs(estimate[start:k_next, r - 1] - eff[start:k_next, r - 1])[
            observable[start:k_next, r - 1]] for r in event['rotors']]
        errors = np.concatenate(errors) if errors else np.zeros(0)
        row['effectiveness_estimate_error'] = float(errors.max()) if len(errors) else None
    first_fault = next((row for row in rows if row['kind'] == 'fault'), None)
    if first_fault is not None:
        top['detection_delay_s'] = first_fault['detection_delay_s']
    scored = observable & settled[:, None]
    if scored.any():
        top['effectiveness_estimate_rmse'] = float(_rms((estimate - eff)[scored]))
    switched = np.flatnonzero(log.active_law > 0.0)
    if len(switched):
        top['reduced_attitude_from_s'] = float(t[switched[0]])
    return top


def lost_control(cards):
    """Tell whether any scorecard's outcome is a loss (``--fail-on-loss``)."""
    return any(card['outcome'] in LOSS_OUTCOMES for card in cards)


# Rows of the text scorecard: (key, label, format).
SCORECARD_ROWS = (
    ('outcome', 'outcome', '{}'),
    ('outcome_time_s', 'outcome at [s]', '{:.3f}'),
    ('roll_rmse_pre_fault_deg', 'roll RMSE before fault [deg]', '{:.4f}'),
    ('roll_rmse_post_fault_deg', 'roll RMSE after fault [deg]', '{:.4f}'),
    ('roll_peak_error_post_fault_deg', 'roll peak error after fault [deg]', '{:.4f}'),
    ('pitch_rmse_post_fault_deg', 'pitch RMSE after fault [deg]', '{:.4f}'),
    ('yaw_rmse_post_fault_deg', 'yaw RMSE after fault [deg]', '{:.4f}'),
    ('recovery_time_s', f'recovery (|e| < {ATTITUDE_BAND_DEG} deg, or position) [s]', '{:.3f}'),
    ('altitude_drop_m', 'altitude drop, worst fault [m]', '{:.4f}'),
    ('altitude_recovery_time_s', f'altitude recovery (< {ALTITUDE_BAND_M} m) [s]', '{:.3f}'),
    ('position_recovery_time_s', f'position recovery (< {POSITION_BAND_M} m) [s]', '{:.3f}'),
    ('position_rmse_m', 'position RMSE [m]', '{:.4f}'),
    ('roll_control_effort_n2m2s', 'roll effort, integral U^2 [N^2 m^2 s]', '{:.4g}'),
    ('roll_chattering_n_m', 'roll chattering, TV(U) [N m]', '{:.4g}'),
    ('roll_fault_estimate_rmse_rad_s2', 'roll fault-estimate RMSE [rad/s^2]', '{:.4f}'),
    ('detection_delay_s', 'detection delay, first fault [s]', '{:.3f}'),
    ('false_alarms', 'false alarms (detector)', '{}'),
    ('effectiveness_estimate_rmse', 'effectiveness estimate RMSE', '{:.4f}'),
    ('reduced_attitude_from_s', 'reduced-attitude law from [s]', '{:.3f}'),
    ('sim_time_s', 'simulated time [s]', '{:.3f}'),
    ('wall_time_s', 'wall time [s]', '{:.3f}'),
)


# A world flight's rows too (after SCORECARD_ROWS; an ideal flight's table has none).
WORLD_ROWS = (
    ('measured_position_error_rms_m', 'measured - true position, RMS [m]', '{:.4f}'),
    ('measured_attitude_error_rms_deg', 'measured - true attitude, RMS [deg]', '{:.4f}'),
    ('measured_rate_error_rms_rad_s', 'measured - true rates, RMS [rad/s]', '{:.4f}'),
)


# An offline flight's compile and cache-load time (``quad-ftc sim``), apart from its wall time.
COMPILE_ROWS = (('compile_s', 'numba compile/cache load [s]', '{:.3f}'),)


def scorecard_rows(cards):
    """Return the rows for these cards: SCORECARD_ROWS, and WORLD_ROWS, COMPILE_ROWS if had."""
    world = any(WORLD_ROWS[0][0] in card for card in cards)
    compile_time = any(COMPILE_ROWS[0][0] in card for card in cards)
    return SCORECARD_ROWS + (WORLD_ROWS if world else ()) + (COMPILE_ROWS if compile_time else ())


def format_value(value, fmt):
    """Format a table cell: ``n/a`` for None."""
    return 'n/a' if value is None else fmt.format(value)


def format_cell(card, key, fmt):
    """Format a card's row ``key``: a position-based recovery says so (``recovery_basis``)."""
    text = format_value(card.get(key), fmt)
    if key == 'recovery_time_s' and recovery_basis(card) == 'position':
        return f'{text} position'
    return text


def format_scorecards(cards):
    """Scorecards side by side as a plain-text table (one column per card)."""
    headers = [f'{c["case"]} {c["controller"]}' for c in cards]
    label_width = max(len(label) for _, label, _ in SCORECARD_ROWS + EVENT_ROWS) + 2
    widths = [max(14, len(h)) for h in headers]
    lines = [' ' * label_width + '  ' + '  '.join(h.rjust(w) for h, w in zip(headers, widths))]
    for key, label, fmt in scorecard_rows(cards):
        lines.append(label.ljust(label_width) + '  ' + '  '.join(
            format_cell(c, key, fmt).rjust(w) for c, w in zip(cards, widths)))
    for header, card in zip(headers, cards):
        lines.append(f'{header}: {card["outcome"]}: {card["outcome_reason"]}')
    for index, event in enumerate(cards[0]['faults']):
        lines.append(f'event {index + 1}: {event_label(event, event["onset_s"])}')
        for key, label, fmt in EVENT_ROWS:
            values = [c['faults'][index][key] if index < len(c['faults']) else None
                      for c in cards]
            lines.append(('  ' + label).ljust(label_width) + '  ' + '  '.join(
                format_value(v, fmt).rjust(w) for v, w in zip(values, widths)))
    return '\n'.join(lines)


def format_comparison(card_a, card_b):
    """Two scorecards side by side with B - A for every numeric row."""
    table = format_scorecards([card_a, card_b]).splitlines()
    out = [table[0] + '   B - A'.rjust(14)]
    rows = scorecard_rows([card_a, card_b])
    for line, (key, _, fmt) in zip(table[1:], rows):
        a, b = card_a.get(key), card_b.get(key)
        numeric = isinstance(a, float) and isinstance(b, float)
        out.append(line + (fmt.format(b - a) if numeric else '').rjust(14))
    out.extend(table[1 + len(rows):])
    return '\n'.join(out)
