"""Dryden turbulence (MIL-F-8785C), exactly discretised; world ENU axes u = x, v = y, w = z.

Each axis is a shaping filter of white noise (MIL-F-8785C; MathWorks "Dryden Wind
Turbulence Model (Continuous)"), with T = L / V the scale length over the airspeed:

    H_u(s)    = sigma_u sqrt(2 T_u / pi) / (1 + T_u s)
    H_v,w(s)  = sigma sqrt(T / pi) (1 + sqrt(3) T s) / (1 + T s)^2

driven by white noise of two-sided PSD q = pi, so that sigma is the TRUE rms of the axis:
var = (1 / 2 pi) integral |H|^2 q d omega = sigma^2 (RotorPy's ``sig`` is not, design
section 2.1). The axes follow RotorPy (rotorpy/wind/dryden_winds.py): the longitudinal
form on world x, the lateral form on y and on z, in the world frame.

Discretisation (docs/design/realistic_world.md section 7), exact at any step dt because
each filter's state is sampled exactly (the step's covariance is integrated in closed form):

- u, first order: u <- a u + sigma_u sqrt(1 - a^2) n, a = exp(-dt / T_u); u_0 = sigma_u n.
- v and w, second order: x = (x1, x2), x1' = x2, x2' = -x1 / T^2 - 2 x2 / T + w(t),
  y = C x, C = (K / T^2) (1, sqrt(3) T), K = sigma sqrt(T / pi);
  Phi = exp(A dt) = exp(-dt / T) [[1 + dt / T, dt], [-dt / T^2, 1 - dt / T]],
  stationary P = pi diag(T^3 / 4, T / 4) (C P C^T = sigma^2),
  Q_d = q integral_0^dt exp(A t) B B^T exp(A^T t) dt (closed form below);
  x <- Phi x + chol(Q_d) n, x_0 = chol(P) n.

As everywhere in the model, the kernels draw nothing: the caller passes standard normals
(five a step) and ``dryden_constants`` computes every exp, sqrt and Cholesky factor once.
"""

import math

import numpy as np
from quad_ftc.core.jit import jit

FEET_M = 0.3048
# The low-altitude scale lengths of MIL-F-8785C hold below 1000 ft.
LOW_ALTITUDE_LIMIT_M = 1000.0 * FEET_M

# The filter state: u [m/s], then (x1, x2) of v, then of w.
DRYDEN_STATE_SIZE = 5
GUST_U, GUST_V, GUST_W = 0, 1, 3   # where each axis's state starts in the 5-state
# Rows of the constants array: one per axis.
U, V, W = 0, 1, 2
# Its columns, one axis's 2-state system x <- Phi x + L_q n, x_0 = L_p n, y = C x, every
# factor lower triangular. The u row uses the first state only: PHI_11 = a,
# NOISE_11 = sigma_u sqrt(1 - a^2), START_11 = sigma_u, OUT_1 = 1, the rest 0.
PHI_11, PHI_12, PHI_21, PHI_22 = 0, 1, 2, 3
NOISE_11, NOISE_21, NOISE_22 = 4, 5, 6          # chol(Q_d)
START_11, START_21, START_22 = 7, 8, 9          # chol(P)
OUT_1, OUT_2 = 10, 11                           # C [m/s per unit of state]
DRYDEN_CONSTANTS_SHAPE = (3, 12)


def dryden_scale_lengths_m(altitude_m):
    """(L_u, L_v, L_w) [m] at ``altitude_m`` above ground, MIL-F-8785C below 1000 ft.

    L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2 with h in feet (MathWorks Dryden
    block, low altitude); at h = 2 m: L_w = 2.0 m, L_u = L_v = 15.41 m. ValueError for an
    altitude outside (0, 1000 ft].
    """
    if not (math.isfinite(altitude_m) and 0.0 < altitude_m <= LOW_ALTITUDE_LIMIT_M):
        raise ValueError(f'altitude_m must be > 0 and <= {LOW_ALTITUDE_LIMIT_M} m (1000 ft, '
                         f'the low-altitude Dryden model), got {altitude_m!r}')
    altitude_ft = altitude_m / FEET_M
    horizontal_m = altitude_ft / (0.177 + 0.000823 * altitude_ft) ** 1.2 * FEET_M
    return horizontal_m, horizontal_m, altitude_m


def _gamma3(x):
    """P(3, x) = 1 - exp(-x) (1 + x + x^2 / 2), the regularised lower incomplete gamma.

    Below x = 2 the difference cancels (it is x^3 / 6 at small x: at dt / T = 1e-4 the
    direct form would keep 4 digits), so there it is the series exp(-x) sum_{k>=3} x^k / k!,
    every term positive; above, the direct form loses at most a factor 3 to cancellation.
    """
    if x >= 2.0:
        return 1.0 - math.exp(-x) * (1.0 + x + 0.5 * x * x)
    term = x * x * x / 6.0
    total = term
    k = 3
    while term > 1e-17 * total:
        k += 1
        term *= x / k
        total += term
    return math.exp(-x) * total


def _lateral_axis(sigma_m_s, time_constant_s, dt_s):
    """One row of constants for a v or w axis (see the module docstring)."""
    t = time_constant_s
    delta = dt_s / t
    decay = math.exp(-delta)
    decay2 = math.exp(-2.0 * delta)
    gamma3 = _gamma3(2.0 * delta)
    # Q_d = pi integral_0^dt e^(-2 tau / T) [[tau^2, tau (1 - tau / T)], [., (1 - tau / T)^2]]
    # d tau. In s = tau / T, with I_n = integral_0^delta s^n e^(-2 s) ds = n! / 2^(n+1)
    # P(n + 1, 2 delta): I_2 = P(3) / 4, I_1 - I_2 = delta^2 e^(-2 delta) / 2 and
    # I_0 - 2 I_1 + I_2 = delta e^(-2 delta) + P(3) / 4, each a sum of positive terms (no
    # cancellation at dt << T, unlike P - Phi P Phi^T).
    q11 = math.pi * t ** 3 * gamma3 / 4.0
    q12 = math.pi * t * t * delta * delta * decay2 / 2.0
    q22 = math.pi * t * (delta * decay2 + gamma3 / 4.0)
    l11 = math.sqrt(q11)
    l21 = q12 / l11
    l22 = math.sqrt(q22 - l21 * l21)
    gain = sigma_m_s * math.sqrt(t / math.pi)   # K of H_v,w
    row = np.zeros(DRYDEN_CONSTANTS_SHAPE[1], dtype=np.float64)
    row[PHI_11] = decay * (1.0 + delta)
    row[PHI_12] = decay * dt_s
    row[PHI_21] = -decay * dt_s / (t * t)
    row[PHI_22] = decay * (1.0 - delta)
    row[NOISE_11], row[NOISE_21], row[NOISE_22] = l11, l21, l22
    row[START_11] = math.sqrt(math.pi * t ** 3 / 4.0)
    row[START_22] = math.sqrt(math.pi * t / 4.0)
    row[OUT_1] = gain / (t * t)
    row[OUT_2] = gain * math.sqrt(3.0) / t
    return row


def dryden_constants(sigma_m_s, altitude_m, airspeed_m_s, dt_s):
    """Return the Dryden generator's constants for a step ``dt_s``: DRYDEN_CONSTANTS_SHAPE.

    ``sigma_m_s``: the rms of (u, v, w) [m/s], each >= 0 (0 gives exactly 0 on its axis);
    ``altitude_m`` sets the scale lengths (``dryden_scale_lengths_m``); ``airspeed_m_s`` V
    carries them (T = L / V, frozen turbulence). ValueError names the argument.
    """
    sigmas = np.asarray(sigma_m_s, dtype=np.float64)
    if sigmas.shape != (3,) or not np.all(np.isfinite(sigmas)) or np.any(sigmas < 0.0):
        raise ValueError(f'sigma_m_s must be three finite rms values >= 0 [m/s] (u, v, w), '
                         f'got {sigma_m_s!r}')
    lengths_m = dryden_scale_lengths_m(altitude_m)
    if not (math.isfinite(airspeed_m_s) and airspeed_m_s > 0.0):
        raise ValueError(f'airspeed_m_s must be finite and > 0, got {airspeed_m_s!r}')
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f'dt_s must be finite and > 0, got {dt_s!r}')
    t_u, t_v, t_w = (length / airspeed_m_s for length in lengths_m)
    constants = np.zeros(DRYDEN_CONSTANTS_SHAPE, dtype=np.float64)
    sigma_u = float(sigmas[0])
    a = math.exp(-dt_s / t_u)
    constants[U, PHI_11] = a
    # sqrt(1 - a^2) as sqrt(-expm1(-2 dt / T)): no cancellation at dt << T.
    constants[U, NOISE_11] = sigma_u * math.sqrt(-math.expm1(-2.0 * dt_s / t_u))
    constants[U, START_11] = sigma_u
    constants[U, OUT_1] = 1.0
    constants[V] = _lateral_axis(float(sigmas[1]), t_v, dt_s)
    constants[W] = _lateral_axis(float(sigmas[2]), t_w, dt_s)
    return constants


@jit
def dryden_start(state5, normals5, constants):
    """Draw the stationary initial state in place: u_0 = sigma_u n_0, x_0 = chol(P) n (v, w)."""
    state5[GUST_U] = constants[U, START_11] * normals5[GUST_U]
    for axis, at in ((V, GUST_V), (W, GUST_W)):
        state5[at] = constants[axis, START_11] * normals5[at]
        state5[at + 1] = (constants[axis, START_21] * normals5[at]
                          + constants[axis, START_22] * normals5[at + 1])


@jit(inline=True)
def dryden_step(state5, normals5, constants):
    """Advance one step dt in place: u <- a u + sigma_u sqrt(1 - a^2) n; x <- Phi x + L_q n."""
    state5[GUST_U] = (constants[U, PHI_11] * state5[GUST_U]
                      + constants[U, NOISE_11] * normals5[GUST_U])
    for axis, at in ((V, GUST_V), (W, GUST_W)):
        x1 = state5[at]
        x2 = state5[at + 1]
        state5[at] = (constants[axis, PHI_11] * x1 + constants[axis, PHI_12] * x2
                      + constants[axis, NOISE_11] * normals5[at])
        state5[at + 1] = (constants[axis, PHI_21] * x1 + constants[axis, PHI_22] * x2
                          + constants[axis, NOISE_21] * normals5[at]
                          + constants[axis, NOISE_22] * normals5[at + 1])


@jit(inline=True)
def dryden_gust_m_s(state5, constants):
    """Return the gust (u, v, w) [m/s], world ENU: u, C_v x_v, C_w x_w."""
    return (state5[GUST_U],
            constants[V, OUT_1] * state5[GUST_V] + constants[V, OUT_2] * state5[GUST_V + 1],
            constants[W, OUT_1] * state5[GUST_W] + constants[W, OUT_2] * state5[GUST_W + 1])
