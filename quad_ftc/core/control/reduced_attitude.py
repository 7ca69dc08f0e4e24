"""A reduced-attitude law for a quadrotor that has lost a rotor: give up yaw, hold the axis.

With one rotor gone the three left cannot balance the yaw torque and hold attitude: their
drag torques do not cancel. Mueller & D'Andrea (ICRA 2014, "Stability and control of a
quadrocopter despite the complete loss of one, two, or three propellers") let the vehicle
spin and control only the direction of a body-fixed primary axis n_p in the world (the
reduced attitude); Sun et al. (2018-2020) do it by incremental nonlinear dynamic inversion.
This law is a nonlinear dynamic inversion (NDI) of the same output on the rigid body.

Relaxed hover (the equilibrium it is designed around): the body spins at rate r_s about
n_p, n_p vertical, the two rotors beside the failed one give F_s each, the opposite rotor
F_o. With e_o the body-xy direction of the opposite rotor, n_p = (sin(a) e_o, cos(a)) and

    (2 F_s + F_o) cos(a) = m g                                  thrust (vertical)
    kappa (2 F_s - F_o) = K_psi |r|                             yaw drag balances yaw torque
    L F_o = |r| tan(a) ((I_z - I_perp) |r| - Jr Omega*)         gyroscopic torque holds the axis

(kappa = d/b, r = r_s cos(a), Omega* = (2 sqrt(F_s) - sqrt(F_o)) / sqrt(b)). The design
spin rate |r| is the parameter; the tilt a follows. The equilibrium is self-regulating: a
faster spin needs more F_o to hold the axis, which leaves less yaw torque.

The law. n_d is the position loop's force direction (eq. 33 read backwards,
``thrust_demand``), shaped first (``shape_demand``): kept within ``max_tilt_rad`` of the
vertical, low-passed (``demand_time_constant_s``: the spin's own wobble reaches the
position loop's velocity feedback and would come back at the spin frequency) and turned no
faster than ``max_tilt_rate_rad_s`` (a waypoint step asks for a 30 deg tilt at once).
y = (h_1, h_2), h = P R^T n_d the demand in a body frame whose third axis is n_p (P: rows
e_1, e_2, n_p); y = 0 is n_p along n_d. With w' = P w,

    h' = h x w' + P R^T n_d'
    y'' = A w'' + c,  A = [[0, -h_3, h_2], [h_3, 0, -h_1]] P,  c = the terms in h' w'

and w'' from Newton-Euler: I w'' = G diag(e) F - w x (I w) - w x (Jr Omega e3) - K_r w, G
the torque rows of the mixer, e the detector's estimates. The three rotors left solve

    A I^-1 G diag(e) F = -k_p y - k_d y' - c + A I^-1 (w x I w + ...)    (2 rows)
    e . F = m (Z_bar + g) / max(n_b . e3, min_axis_cos)                  (thrust)

so that y'' = -k_p y - k_d y' and the vertical acceleration is the position loop's; the
thrust's horizontal part turns with the spin and averages to the demand. When no F in
[0, rotor_thrust_max_n]^3 meets all three rows, the axis comes first
(``allocate_axis_first``): the largest share of the feedback the rotors can give, then the
thrust nearest the demand. The failed rotor is commanded 0.
"""

from dataclasses import dataclass
import functools
import math

import numpy as np
from quad_ftc.core.jit import jit
from quad_ftc.core.model.dynamics import clamp_thrust, plant_constants, residual_rotor_speed
from quad_ftc.core.model.rotation import (body_z, euler_to_matrix, quaternion_to_matrix,
                                          rotate_transposed)

# Body-xy unit vectors of the rotor arms (plus configuration, FLU): 1 front, 2 right,
# 3 rear, 4 left; and each rotor's sign in the mixer's yaw torque (d/b)(F1 - F2 + F3 - F4).
ROTOR_ARMS = ((1.0, 0.0), (0.0, -1.0), (-1.0, 0.0), (0.0, 1.0))
YAW_SIGNS = (1.0, -1.0, 1.0, -1.0)


@dataclass(frozen=True)
class ReducedAttitudeParams:
    """Tuning of the reduced-attitude law (``config/active_ftc.yaml``)."""

    spin_rate_rad_s: float = 25.0       # |r| of the relaxed hover the axis tilt is designed for
    natural_frequency_rad_s: float = 12.0   # of y'' = -k_p y - k_d y'
    damping: float = 0.9
    min_axis_cos: float = 0.5           # thrust compensation 1 / (n_b . e3) is capped at 1/this
    demand_time_constant_s: float = 0.05   # low-pass on n_d: the spin's wobble feeds back
    max_tilt_rad: float = 0.35          # n_d is kept within this of the vertical (the
    #                                     shipped active_ftc.yaml: 0.25, for px4_sitl)
    max_tilt_rate_rad_s: float = 3.0    # and turns no faster than this
    spin_up_share: float = 0.2          # below this share of the spin rate: spin up first
    tilt_full_share: float = 0.5        # n_p reaches its design tilt at this share


@dataclass(frozen=True)
class RelaxedHover:
    """The equilibrium the law is designed around, for one failed rotor."""

    failed_rotor: int        # 1..4
    spin_rate_rad_s: float   # signed body z rate r
    tilt_rad: float          # angle a between n_p and body z
    primary_axis: tuple      # n_p in the body frame
    side_thrust_n: float     # F_s, each of the two rotors beside the failed one
    opposite_thrust_n: float  # F_o

    @property
    def opposite_arm(self):
        """e_o, the body-xy direction of the rotor opposite the failed one."""
        return ROTOR_ARMS[(self.failed_rotor + 1) % 4]


@functools.lru_cache(maxsize=256)   # a pure function of frozen values (RelaxedHover is too)
def relaxed_hover(failed_rotor, vehicle, spin_rate_rad_s, iterations=50):
    """Solve the relaxed hover for ``failed_rotor`` (1..4) at |r| = ``spin_rate_rad_s``.

    Raises ValueError if no such equilibrium exists with this vehicle (the opposite rotor
    would need a negative thrust, or a side rotor more than its limit).
    """
    j = failed_rotor - 1
    opposite = (j + 2) % 4
    ex, ey = ROTOR_ARMS[opposite]
    ix, iy, iz = vehicle.inertia_kg_m2
    i_perp = iy if abs(ey) > 0.5 else ix    # the axis the opposite rotor's torque acts about
    b = vehicle.thrust_coefficient_n_s2
    kappa = vehicle.drag_torque_coefficient_n_m_s2 / b
    k_psi = vehicle.rotational_drag_n_m_s[2]
    arm = vehicle.arm_length_m
    weight = vehicle.hover_thrust_n
    rate = abs(spin_rate_rad_s)
    cos_a = 1.0
    tan_a = 0.0
    side = opposite_n = 0.0
    for _ in range(iterations):
        thrust = weight / cos_a
        opposite_n = 0.5 * (thrust - k_psi * rate / kappa)
        side = 0.25 * (thrust + k_psi * rate / kappa)
        if opposite_n <= 0.0 or side > vehicle.rotor_thrust_max_n:
            raise ValueError(f'no relaxed hover at {rate:g} rad/s for rotor {failed_rotor}')
        omega_star = (2.0 * math.sqrt(side) - math.sqrt(opposite_n)) / math.sqrt(b)
        gyro = rate * ((iz - i_perp) * rate - vehicle.rotor_inertia_kg_m2 * omega_star)
        if gyro <= 0.0:
            raise ValueError(f'spin rate {rate:g} rad/s too low to hold the axis')
        tan_a = arm * opposite_n / gyro
        cos_a = 1.0 / math.sqrt(1.0 + tan_a * tan_a)
    sin_a = tan_a * cos_a
    sign = -YAW_SIGNS[j]    # the yaw torque left over spins the body this way
    return RelaxedHover(failed_rotor, sign * rate, math.atan(tan_a),
                        (sin_a * ex, sin_a * ey, cos_a), side, opposite_n)


@jit
def primary_rows(arm_x, arm_y, tilt_rad):
    """P: rows e_1, e_2, n_p (body coordinates), right-handed, n_p the primary axis.

    (``arm_x``, ``arm_y``): e_o, the body-xy direction of the rotor opposite the failed one
    (``RelaxedHover.opposite_arm``); n_p leans from body z toward it by ``tilt_rad``. A
    tuple of rows (the law's tick allocates no array); ``primary_frame`` as an array.
    """
    sin_a = math.sin(tilt_rad)
    cos_a = math.cos(tilt_rad)
    return ((cos_a * arm_x, cos_a * arm_y, -sin_a), (-arm_y, arm_x, 0.0),
            (sin_a * arm_x, sin_a * arm_y, cos_a))


def primary_frame(arm_x, arm_y, tilt_rad):
    """Return ``primary_rows`` as a 3 x 3 array."""
    return np.array(primary_rows(arm_x, arm_y, tilt_rad))


@jit
def thrust_demand(angles_rad, thrust_n, yaw_used_rad):
    """(n_d world unit vector, vertical thrust m (Z_bar + g) [N]) of an eq. 33 setpoint.

    The position loop inverted its force demand with the yaw it measured (eq. 33); with that
    yaw the setpoint's roll and pitch give back the demand's direction, U1 R e3.
    """
    n_d = body_z(euler_to_matrix(angles_rad[0], angles_rad[1], yaw_used_rad))
    return n_d, thrust_n * n_d[2]


@jit
def _feasible_offsets(particular, null, force_max_n):
    """Return the s interval where 0 <= particular + s null <= force_max_n (lo > hi: none)."""
    lo = -1e300
    hi = 1e300
    for i in range(3):
        if abs(null[i]) < 1e-12:
            if particular[i] < -1e-9 or particular[i] > force_max_n + 1e-9:
                return 1.0, -1.0
            continue
        s0 = -particular[i] / null[i]
        s1 = (force_max_n - particular[i]) / null[i]
        lo = max(lo, min(s0, s1))
        hi = min(hi, max(s0, s1))
    return lo, hi


@jit
def _axis_solution(m, gram, base, nu, sigma, null, thrust_row, thrust_n, force_max_n):
    """F with m F = base + sigma nu, thrust row nearest ``thrust_n`` within [0, max]^3.

    Returns (True, F) if such an F exists; otherwise (False, the exact solution: thrust
    row = ``thrust_n``). ``gram``: (m m^T's three entries, its determinant); ``nu``, ``null``
    and F are tuples (no array a call: the bisection calls it up to 14 times a tick).
    """
    g00, g01, g11, det = gram
    r0 = base[0] + sigma * nu[0]
    r1 = base[1] + sigma * nu[1]
    l0 = (g11 * r0 - g01 * r1) / det
    l1 = (g00 * r1 - g01 * r0) / det
    particular = (m[0, 0] * l0 + m[1, 0] * l1, m[0, 1] * l0 + m[1, 1] * l1,
                  m[0, 2] * l0 + m[1, 2] * l1)
    thrust_p = (thrust_row[0] * particular[0] + thrust_row[1] * particular[1]
                + thrust_row[2] * particular[2])
    thrust_null = thrust_row[0] * null[0] + thrust_row[1] * null[1] + thrust_row[2] * null[2]
    wanted = (thrust_n - thrust_p) / thrust_null
    lo, hi = _feasible_offsets(particular, null, force_max_n)
    offset = min(hi, max(lo, wanted)) if lo <= hi else wanted
    return lo <= hi, (particular[0] + offset * null[0], particular[1] + offset * null[1],
                      particular[2] + offset * null[2])


@jit
def allocate_axis_first(m, base, nu0, nu1, thrust_row, thrust_n, force_max_n, out):
    """Rotor thrusts for the axis first, then the thrust; returns the share of nu kept.

    Solves m F = base + sigma nu (the two output rows) with the largest sigma in [0, 1]
    that some F in [0, max]^3 meets (bisection), and among those F the one whose thrust
    row comes closest to ``thrust_n``: the axis is what keeps the vehicle up, the thrust
    follows (Sun et al. prioritise the same way). If even sigma = 0 is out of reach, the
    exact solution of sigma = 1 is written for the caller to clamp, and -1 returned.
    """
    # Null direction of m (the cross product of its rows); m m^T for least-norm solutions.
    null = (m[0, 1] * m[1, 2] - m[0, 2] * m[1, 1], m[0, 2] * m[1, 0] - m[0, 0] * m[1, 2],
            m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0])
    g00 = m[0, 0] * m[0, 0] + m[0, 1] * m[0, 1] + m[0, 2] * m[0, 2]
    g01 = m[0, 0] * m[1, 0] + m[0, 1] * m[1, 1] + m[0, 2] * m[1, 2]
    g11 = m[1, 0] * m[1, 0] + m[1, 1] * m[1, 1] + m[1, 2] * m[1, 2]
    gram = (g00, g01, g11, g00 * g11 - g01 * g01)
    thrust_null = thrust_row[0] * null[0] + thrust_row[1] * null[1] + thrust_row[2] * null[2]
    if abs(gram[3]) < 1e-300 or abs(thrust_null) < 1e-300:
        for i in range(3):
            out[i] = thrust_n / 3.0
        return -1.0
    nu = (nu0, nu1)
    feasible_at_one, solution = _axis_solution(m, gram, base, nu, 1.0, null, thrust_row,
                                               thrust_n, force_max_n)
    for i in range(3):
        out[i] = solution[i]
    if feasible_at_one:
        return 1.0
    feasible_at_zero, trial = _axis_solution(m, gram, base, nu, 0.0, null, thrust_row,
                                             thrust_n, force_max_n)
    if not feasible_at_zero:
        return -1.0
    for i in range(3):
        out[i] = trial[i]
    feasible = 0.0
    infeasible = 1.0
    for _ in range(12):
        sigma = 0.5 * (feasible + infeasible)
        ok, trial = _axis_solution(m, gram, base, nu, sigma, null, thrust_row, thrust_n,
                                   force_max_n)
        if ok:
            feasible = sigma
            for i in range(3):
                out[i] = trial[i]
        else:
            infeasible = sigma
    return feasible


@jit
def shape_demand(raw, demand, blend, max_step_rad, min_cos_tilt, rate_out, dt_s):
    """Move ``demand`` (unit, world) toward ``raw``: tilt capped, low-passed, rate-limited.

    The cap keeps n_d within acos(min_cos_tilt) of the vertical; each tick the demand turns
    a ``blend`` share of the angle left, at most ``max_step_rad``, along the great circle.
    Writes the demand's rate [1/s] (feedforward of y').
    """
    nx = raw[0]
    ny = raw[1]
    nz = raw[2]
    norm = math.sqrt(nx * nx + ny * ny + nz * nz)
    nx /= norm
    ny /= norm
    nz /= norm
    if nz < min_cos_tilt:
        horizontal = math.sqrt(nx * nx + ny * ny)
        sin_tilt = math.sqrt(1.0 - min_cos_tilt * min_cos_tilt)
        if horizontal > 1e-12:
            nx *= sin_tilt / horizontal
            ny *= sin_tilt / horizontal
        nz = min_cos_tilt
    cos_angle = min(1.0, max(-1.0, demand[0] * nx + demand[1] * ny + demand[2] * nz))
    angle = math.acos(cos_angle)
    old0 = demand[0]
    old1 = demand[1]
    old2 = demand[2]
    if angle < 1e-12:
        demand[0] = nx
        demand[1] = ny
        demand[2] = nz
    else:
        step = min(blend * angle, max_step_rad)
        keep = math.sin(angle - step) / math.sin(angle)
        take = math.sin(step) / math.sin(angle)
        demand[0] = keep * old0 + take * nx
        demand[1] = keep * old1 + take * ny
        demand[2] = keep * old2 + take * nz
    rate_out[0] = (demand[0] - old0) / dt_s
    rate_out[1] = (demand[1] - old1) / dt_s
    rate_out[2] = (demand[2] - old2) / dt_s


@jit
def _spin_up(fields, thrust_vertical_n, effectiveness, failed, gains, force_max_n, out):
    """Fly on the two rotors beside the lost one, equal delivered thrust; others off.

    A balanced pair gives no roll or pitch torque; their drag torques add up and spin the
    body up at kappa T / I_z (Mueller & D'Andrea's two-propeller solution). Until the spin
    is fast enough for the gyroscopic terms to steer the axis, this is the best there is:
    the opposite rotor could only push the tilt further (it has no counterpart).
    """
    axis_z = body_z(quaternion_to_matrix(fields[3], fields[4], fields[5], fields[6]))[2]
    thrust_n = thrust_vertical_n / max(axis_z, gains[2])
    for rotor in range(4):
        out[rotor] = 0.0
    for side in ((failed + 1) % 4, (failed + 3) % 4):
        e = max(effectiveness[side], 1e-3)
        out[side] = clamp_thrust(0.5 * thrust_n / e, force_max_n)


@jit(inline=True)
def _dot_from_zero(row, v):
    """Return row . v summed from 0.0 in order, as a loop accumulating into zeros does."""
    acc = 0.0
    acc += row[0] * v[0]
    acc += row[1] * v[1]
    acc += row[2] * v[2]
    return acc


@jit
def reduced_attitude_step(fields, thrust_vertical_n, forces_prev_n, effectiveness, failed,
                          bundle):
    """One step of the law (module docstring); writes F1..F4 [N] and telemetry.

    ``fields``: Odometry fields (quaternion at 3:7, body rates at 10:13); ``failed``: the
    abandoned rotor's index 0..3; ``bundle``: ``law_bundle``'s, whose geometry row
    ``failed`` (e_o x, e_o y, design tilt [rad], design spin rate [rad/s], spin-up share,
    full-tilt share), demand n_d and its rate, and gains (k_p, k_d, min_axis_cos) it
    reads, and whose telemetry (y_1, y_2, angle of n_p from n_d [rad], spin rate about
    n_p [rad/s], the share of the axis feedback the rotors gave: 0 while spinning up) and
    command it writes. Small vectors are tuples and scalars (a dozen small arrays a tick
    were half of its time, measured), each sum in the order of the loops it replaced.
    """
    table, gains, constants, _, n_d, n_d_rate, telemetry, forces_out, work = bundle
    geometry = (table[failed, 0], table[failed, 1], table[failed, 2], table[failed, 3],
                table[failed, 4], table[failed, 5])
    p = constants[0]
    spin = abs(fields[12])
    design_spin = geometry[3]
    if spin < geometry[4] * design_spin:
        _spin_up(fields, thrust_vertical_n, effectiveness, failed, gains, p.rotor_thrust_max_n,
                 forces_out)
        telemetry[0] = 0.0
        telemetry[1] = 0.0
        telemetry[2] = 0.0
        telemetry[3] = fields[12]
        telemetry[4] = 0.0
        return
    # n_p leans from body z toward the opposite rotor as the spin builds (the tilt is what
    # holds the axis at the design spin; at a slower one it would ask for more than the
    # gyroscopic terms can give).
    share = min(1.0, spin / (geometry[5] * design_spin))
    tilt = geometry[2] * share * share
    frame = primary_rows(geometry[0], geometry[1], tilt)
    w = (fields[10], fields[11], fields[12])
    r = quaternion_to_matrix(fields[3], fields[4], fields[5], fields[6])   # body -> world
    n_b = rotate_transposed(r, (n_d[0], n_d[1], n_d[2]))
    n_b_rate = rotate_transposed(r, (n_d_rate[0], n_d_rate[1], n_d_rate[2]))
    # P n_b, P R^T n_d' and P w, written out (numba's @ needs SciPy's BLAS)
    h = (_dot_from_zero(frame[0], n_b), _dot_from_zero(frame[1], n_b),
         _dot_from_zero(frame[2], n_b))
    h_ff = (_dot_from_zero(frame[0], n_b_rate), _dot_from_zero(frame[1], n_b_rate),
            _dot_from_zero(frame[2], n_b_rate))
    wp = (_dot_from_zero(frame[0], w), _dot_from_zero(frame[1], w),
          _dot_from_zero(frame[2], w))
    # h' = h x w' + P R^T n_d' (the demand's own rate, from its filter, in y' only)
    hd = (h[1] * wp[2] - h[2] * wp[1], h[2] * wp[0] - h[0] * wp[2],
          h[0] * wp[1] - h[1] * wp[0])
    kp = gains[0]
    kd = gains[1]
    nu0 = -kp * h[0] - kd * (hd[0] + h_ff[0])
    nu1 = -kp * h[1] - kd * (hd[1] + h_ff[1])
    c0 = hd[1] * wp[2] - hd[2] * wp[1]
    c1 = hd[2] * wp[0] - hd[0] * wp[2]
    # A P: the two output rows acting on body angular accelerations.
    a = ((-h[2] * frame[1][0] + h[1] * frame[2][0], -h[2] * frame[1][1] + h[1] * frame[2][1],
          -h[2] * frame[1][2] + h[1] * frame[2][2]),
         (h[2] * frame[0][0] - h[0] * frame[2][0], h[2] * frame[0][1] - h[0] * frame[2][1],
          h[2] * frame[0][2] - h[0] * frame[2][2]))
    ix = p.inertia_x_kg_m2
    iy = p.inertia_y_kg_m2
    iz = p.inertia_z_kg_m2
    jr = p.rotor_inertia_kg_m2
    omega = residual_rotor_speed(forces_prev_n, p.thrust_coefficient_n_s2, p.rotor_thrust_max_n)
    # Known torques w x (I w) + w x (Jr Omega e3) + K_r w.
    known = ((iz - iy) * w[1] * w[2] + jr * omega * w[1] + p.drag_roll_n_m_s * w[0],
             (ix - iz) * w[2] * w[0] - jr * omega * w[0] + p.drag_pitch_n_m_s * w[1],
             (iy - ix) * w[0] * w[1] + p.drag_yaw_n_m_s * w[2])
    inertia = (ix, iy, iz)
    arm = p.arm_length_m
    kappa = p.drag_torque_coefficient_n_m_s2 / p.thrust_coefficient_n_s2
    # The mixer's torque rows, by rotor (roll, pitch, yaw).
    torque = ((0.0, -arm, 0.0, arm), (-arm, 0.0, arm, 0.0), (kappa, -kappa, kappa, -kappa))
    # Rows of the two output equations on the three rotors left, and the thrust row.
    m, thrust_row, base, solution = work
    for row in range(2):
        acc = -c0 if row == 0 else -c1
        for j in range(3):
            acc += a[row][j] * known[j] / inertia[j]
        base[row] = acc
    col = 0
    for rotor in range(4):
        if rotor == failed:
            continue
        for row in range(2):
            acc = 0.0
            for j in range(3):
                acc += a[row][j] * torque[j][rotor] / inertia[j]
            m[row, col] = acc * effectiveness[rotor]
        thrust_row[col] = effectiveness[rotor]
        col += 1
    thrust_n = thrust_vertical_n / max(r[2][2], gains[2])
    scale = allocate_axis_first(m, base, nu0, nu1, thrust_row, thrust_n, p.rotor_thrust_max_n,
                                solution)
    col = 0
    for rotor in range(4):
        if rotor == failed:
            forces_out[rotor] = 0.0
            continue
        forces_out[rotor] = clamp_thrust(solution[col], p.rotor_thrust_max_n)
        col += 1
    telemetry[4] = scale
    telemetry[0] = h[0]
    telemetry[1] = h[1]
    telemetry[2] = math.acos(min(1.0, max(-1.0, h[2])))
    telemetry[3] = wp[2]


def geometry_of(hover, params):
    """Return the law's ``geometry`` row (``reduced_attitude_step``) of a RelaxedHover."""
    ex, ey = hover.opposite_arm
    return np.array([ex, ey, hover.tilt_rad, params.spin_rate_rad_s, params.spin_up_share,
                     params.tilt_full_share])


def law_bundle(params, vehicle, dt_s, geometry):
    """Return the law's constants and state, as ``reduced_tick`` takes them (a tuple).

    (geometry, gains (k_p, k_d, min_axis_cos), ``plant_constants``, shaping (blend, max
    step [rad], cos of the max tilt, dt [s]): ``shape_demand``'s, then the state: the
    demand n_d (world, unit) and its rate, the telemetry (5), the command F1..F4 [N] and
    the allocation's work arrays: the output rows m (2, 3), the thrust row, their right
    side and the solution).
    ``geometry``: a (4, 6) table of ``geometry_of``'s rows by failed rotor (0..3).
    """
    if not dt_s > 0.0:
        raise ValueError(f'attitude loop step must be > 0 s, got {dt_s!r}')
    wn = params.natural_frequency_rad_s
    shaping = (-math.expm1(-dt_s / params.demand_time_constant_s),
               params.max_tilt_rate_rad_s * dt_s, math.cos(params.max_tilt_rad), float(dt_s))
    return (geometry, np.array([wn * wn, 2.0 * params.damping * wn, params.min_axis_cos]),
            plant_constants(vehicle), shaping, np.array([0.0, 0.0, 1.0]), np.zeros(3),
            np.zeros(5), np.zeros(4), (np.zeros((2, 3)), np.zeros(3), np.zeros(2), np.zeros(3)))


@jit
def reduced_tick(fields, n_d, thrust_vertical_n, forces_prev_n, effectiveness, failed,
                 bundle):
    """One tick of the law: shape the demand, then ``reduced_attitude_step``.

    ``bundle``: ``law_bundle``'s; ``failed``: the abandoned rotor's index 0..3 (its row of
    the bundle's geometry). Writes and returns the bundle's command F1..F4 [N].
    """
    shaping, demand, demand_rate, forces = bundle[3], bundle[4], bundle[5], bundle[7]
    shape_demand(n_d, demand, shaping[0], shaping[1], shaping[2], demand_rate, shaping[3])
    reduced_attitude_step(fields, thrust_vertical_n, forces_prev_n, effectiveness, failed,
                          bundle)
    return forces


class ReducedAttitude:
    """The reduced-attitude law for one abandoned rotor: explicit dt, state and update().

    State: the shaped demand n_d (``demand``, world, unit) and its rate; the last command
    comes in from the caller (the residual rotor speed Omega of the gyroscopic term).
    Telemetry: y_1, y_2, axis error [rad], spin rate [rad/s], feedback share.
    """

    name = 'reduced_attitude'

    def __init__(self, params, vehicle, dt_s, failed_rotor):
        if not dt_s > 0.0:
            raise ValueError(f'attitude loop step must be > 0 s, got {dt_s!r}')
        self.params = params
        self.dt_s = float(dt_s)
        self.failed_rotor = int(failed_rotor)
        self.hover = relaxed_hover(failed_rotor, vehicle, params.spin_rate_rad_s)
        geometry = np.zeros((4, 6))   # the failed rotor's row: the only one read
        geometry[self.failed_rotor - 1] = geometry_of(self.hover, params)
        self.bundle = law_bundle(params, vehicle, dt_s, geometry)
        self.demand, self.demand_rate, self.telemetry, self.forces_n = self.bundle[4:8]

    def update(self, fields, n_d, thrust_vertical_n, forces_prev_n, effectiveness):
        """Rotor thrusts F1..F4 [N] (a view) for Odometry ``fields`` and the demand."""
        return reduced_tick(tuple(fields), tuple(n_d), float(thrust_vertical_n),
                            tuple(forces_prev_n), tuple(effectiveness), self.failed_rotor - 1,
                            self.bundle)
