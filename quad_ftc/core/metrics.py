"""The scorecard: the one definition of every metric, for the offline runner and bags.

Everything is computed from a FlightLog. Faults are found in the log itself (each tick
where a rotor's effectiveness drops), so a bag scores the same way as an offline run.

Definitions (all stated once here and in the README):
- attitude error e = angle - setpoint, per axis, in degrees; RMSE and peak |e| before the
  first fault and after it.
- fault window (for peaks): from a fault's onset to the next fault's onset, at most
  FAULT_WINDOW_S.
- recovery time (attitude): from the onset until max-axis |e| is within
  ATTITUDE_BAND_DEG and stays there until the next fault (or the end); None if it never
  settles.
- altitude drop: the largest (z_ref - z) in the fault window [m]; altitude recovery time:
  as above with |z - z_ref| within ALTITUDE_BAND_M.
- horizontal deviation: the largest |(x, y) - (x_ref, y_ref)| in the fault window [m]
  (cases 3-4 only: cases 1-2 do not regulate x, y).
- position RMSE: RMS of |p - p_ref| over the flight [m], cases 3-4 only.
- control effort: integral of U_i^2 dt per torque axis [N^2 m^2 s]; chattering index: total
  variation sum |U_i[k+1] - U_i[k]| per axis [N m]; U_i is what the rotor commands ask for
  (the mixer applied to F1..F4), the law's torque up to rounding.
- fault-estimate error: RMS of (W^T V - f) per axis after the first fault [rad/s^2], with
  f = (applied torque - commanded torque) / I_nominal, the fault term of eq. 8-11; None for
  a law without a network.
"""

import numpy as np

from quad_ftc.core.dynamics import mix, ROLL, X, Z

ATTITUDE_BAND_DEG = 0.1
ALTITUDE_BAND_M = 0.03
FAULT_WINDOW_S = 10.0
AXES = ('roll', 'pitch', 'yaw')


def fault_onsets(log):
    """(tick index, rotor 1..4) for every tick where a rotor's effectiveness drops."""
    eff = log.effectiveness
    events = []
    if len(eff) < 2:
        return events
    drops = np.nonzero(eff[1:] < eff[:-1] - 1e-12)
    seen = set()
    for k, rotor in zip(drops[0] + 1, drops[1]):
        # A ramp drops on every tick: a fault begins where the previous tick was steady.
        if k - 1 >= 1 and eff[k - 1, rotor] < eff[k - 2, rotor] - 1e-12:
            continue
        if (k, rotor) not in seen:
            seen.add((k, rotor))
            events.append((int(k), int(rotor) + 1))
    if eff.shape[0] and np.any(eff[0] < 1.0):
        events.extend((0, int(r) + 1) for r in np.nonzero(eff[0] < 1.0)[0])
    return sorted(events)


def true_fault_term(log, vehicle):
    """f_i of eq. 8-11: (applied - commanded) torque / nominal inertia [rad/s^2], (n, 3)."""
    forces = np.clip(log.rotor_force_cmd_n, 0.0, vehicle.rotor_thrust_max_n)
    lost = (log.effectiveness - 1.0) * forces
    _, roll, pitch, yaw = mix(lost[:, 0], lost[:, 1], lost[:, 2], lost[:, 3],
                              vehicle.arm_length_m, vehicle.thrust_coefficient_n_s2,
                              vehicle.drag_torque_coefficient_n_m_s2)
    return np.column_stack([roll, pitch, yaw]) / np.asarray(vehicle.inertia_kg_m2)


def _rms(values, axis=0):
    return np.sqrt(np.mean(np.square(values), axis=axis)) if len(values) else None


def settling_time_s(t_s, error, band, t0_s, t_end_s):
    """Time from t0 until |error| stays within ``band`` up to t_end; None if never."""
    inside = np.abs(error) <= band
    window = (t_s >= t0_s) & (t_s < t_end_s)
    idx = np.nonzero(window)[0]
    if not len(idx):
        return None
    outside = idx[~inside[idx]]
    if not len(outside):
        return 0.0
    last_out = outside[-1]
    if last_out == idx[-1]:
        return None
    return float(t_s[last_out + 1] - t0_s)


def _optional(value):
    return None if value is None else float(value)


def scorecard(log, vehicle, case_name, controller_name, wall_time_s=None, has_network=None):
    """Every metric of a flight, as a JSON-ready dict (see the module docstring)."""
    t = log.t_s
    n = len(t)
    dt = float(t[1] - t[0]) if n > 1 else 0.0
    t_end = float(t[-1]) + dt if n else 0.0
    error_deg = np.degrees(log.state[:, ROLL:ROLL + 3] - log.attitude_ref_rad)
    onsets = fault_onsets(log)
    first = onsets[0][0] if onsets else n
    pre, post = error_deg[:first], error_deg[first:]
    card = {'case': case_name, 'controller': controller_name,
            'sim_time_s': round(t_end, 9), 'wall_time_s': wall_time_s}
    for i, axis in enumerate(AXES):
        for when, part in (('pre', pre), ('post', post)):
            card[f'{axis}_rmse_{when}_fault_deg'] = _optional(_rms(part[:, i]))
            card[f'{axis}_peak_error_{when}_fault_deg'] = _optional(
                np.max(np.abs(part[:, i])) if len(part) else None)
    z_err = log.position_ref_m[:, Z] - log.state[:, Z]
    xy_err = np.hypot(*(log.state[:, X:X + 2] - log.position_ref_m[:, :2]).T)
    worst_axis = np.max(np.abs(error_deg), axis=1)
    f_true = true_fault_term(log, vehicle)
    if has_network is None:
        has_network = bool(np.any(log.fault_estimate != 0.0))
    faults = []
    for j, (k, rotor) in enumerate(onsets):
        t0 = float(t[k])
        t_next = float(t[onsets[j + 1][0]]) if j + 1 < len(onsets) else t_end
        in_window = (t >= t0) & (t < min(t_next, t0 + FAULT_WINDOW_S))
        faults.append({
            'onset_s': t0, 'rotor': rotor,
            'loss': float(1.0 - log.effectiveness[min(k + 1, n - 1), rotor - 1]
                          / max(log.effectiveness[k - 1, rotor - 1] if k else 1.0, 1e-12)),
            'attitude_recovery_time_s': settling_time_s(t, worst_axis, ATTITUDE_BAND_DEG, t0,
                                                        t_next),
            'peak_attitude_error_deg': float(np.max(worst_axis[in_window])),
            'altitude_drop_m': float(max(0.0, np.max(z_err[in_window]))),
            'altitude_recovery_time_s': settling_time_s(t, z_err, ALTITUDE_BAND_M, t0,
                                                        t_next),
            'horizontal_deviation_m': (float(np.max(xy_err[in_window]))
                                       if log.regulates_xy else None),
        })
    card['faults'] = faults
    card['recovery_time_s'] = faults[0]['attitude_recovery_time_s'] if faults else None
    card['altitude_drop_m'] = max((f['altitude_drop_m'] for f in faults), default=0.0)
    card['altitude_recovery_time_s'] = (faults[0]['altitude_recovery_time_s'] if faults
                                        else None)
    card['position_rmse_m'] = (float(_rms(np.linalg.norm(
        log.state[:, X:X + 3] - log.position_ref_m, axis=1))) if log.regulates_xy else None)
    card['altitude_rmse_m'] = float(_rms(z_err)) if n else None
    _, torques = log.commanded_wrench(vehicle)
    for i, axis in enumerate(AXES):
        card[f'{axis}_control_effort_n2m2s'] = float(np.sum(np.square(torques[:, i])) * dt)
        card[f'{axis}_chattering_n_m'] = float(np.sum(np.abs(np.diff(torques[:, i]))))
        if has_network and len(post):
            card[f'{axis}_fault_estimate_rmse_rad_s2'] = float(
                _rms(log.fault_estimate[first:, i] - f_true[first:, i]))
        else:
            card[f'{axis}_fault_estimate_rmse_rad_s2'] = None
    card['bands'] = {'attitude_band_deg': ATTITUDE_BAND_DEG,
                     'altitude_band_m': ALTITUDE_BAND_M, 'fault_window_s': FAULT_WINDOW_S}
    card['finite'] = bool(np.all(np.isfinite(log.state)))
    return card


# Rows of the text scorecard: (key, label, format).
SCORECARD_ROWS = (
    ('roll_rmse_pre_fault_deg', 'roll RMSE before fault [deg]', '{:.4f}'),
    ('roll_rmse_post_fault_deg', 'roll RMSE after fault [deg]', '{:.4f}'),
    ('roll_peak_error_post_fault_deg', 'roll peak error after fault [deg]', '{:.4f}'),
    ('pitch_rmse_post_fault_deg', 'pitch RMSE after fault [deg]', '{:.4f}'),
    ('yaw_rmse_post_fault_deg', 'yaw RMSE after fault [deg]', '{:.4f}'),
    ('recovery_time_s', f'attitude recovery (|e| < {ATTITUDE_BAND_DEG} deg) [s]', '{:.3f}'),
    ('altitude_drop_m', 'altitude drop, worst fault [m]', '{:.4f}'),
    ('altitude_recovery_time_s', f'altitude recovery (< {ALTITUDE_BAND_M} m) [s]', '{:.3f}'),
    ('position_rmse_m', 'position RMSE [m]', '{:.4f}'),
    ('roll_control_effort_n2m2s', 'roll effort, integral U^2 [N^2 m^2 s]', '{:.4g}'),
    ('roll_chattering_n_m', 'roll chattering, TV(U) [N m]', '{:.4g}'),
    ('roll_fault_estimate_rmse_rad_s2', 'roll fault-estimate RMSE [rad/s^2]', '{:.4f}'),
    ('sim_time_s', 'simulated time [s]', '{:.3f}'),
    ('wall_time_s', 'wall time [s]', '{:.3f}'),
)


def format_scorecards(cards):
    """Scorecards side by side as a plain-text table (one column per card)."""
    def cell(card, key, fmt):
        value = card.get(key)
        return 'n/a' if value is None else fmt.format(value)

    headers = [f'{c["case"]} {c["controller"]}' for c in cards]
    label_width = max(len(label) for _, label, _ in SCORECARD_ROWS)
    widths = [max(12, len(h)) for h in headers]
    lines = [' ' * label_width + '  ' + '  '.join(h.rjust(w) for h, w in zip(headers, widths))]
    for key, label, fmt in SCORECARD_ROWS:
        lines.append(label.ljust(label_width) + '  ' + '  '.join(
            cell(c, key, fmt).rjust(w) for c, w in zip(cards, widths)))
    for index, fault in enumerate(cards[0]['faults']):
        lines.append(f'fault {index + 1}: rotor {fault["rotor"]}, gamma {fault["loss"]:.2f} '
                     f'at {fault["onset_s"]:g} s')
        for key, label in (('peak_attitude_error_deg', '  peak attitude error [deg]'),
                           ('altitude_drop_m', '  altitude drop [m]'),
                           ('altitude_recovery_time_s', '  altitude recovery [s]'),
                           ('horizontal_deviation_m', '  horizontal deviation [m]')):
            values = [c['faults'][index][key] if index < len(c['faults']) else None
                      for c in cards]
            lines.append(label.ljust(label_width) + '  ' + '  '.join(
                ('n/a' if v is None else f'{v:.4f}').rjust(w) for v, w in zip(values, widths)))
    return '\n'.join(lines)


def format_comparison(card_a, card_b):
    """Two scorecards side by side with B - A for every numeric row."""
    table = format_scorecards([card_a, card_b]).splitlines()
    out = [table[0] + '   B - A'.rjust(14)]
    for line, (key, _, fmt) in zip(table[1:], SCORECARD_ROWS):
        a, b = card_a.get(key), card_b.get(key)
        diff = '' if a is None or b is None else fmt.format(b - a)
        out.append(line + diff.rjust(14))
    out.extend(table[1 + len(SCORECARD_ROWS):])
    return '\n'.join(out)
