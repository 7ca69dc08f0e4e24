"""Fault detection and isolation: each rotor's effectiveness from the state and the commands.

Nothing here reads the true fault. Over each attitude tick [t_{k-1}, t_k) the rotor commands
F_{k-1} are held, so the change of the observed state over the tick measures the mean
wrench the rotors gave:

    T   = (m (v_k - v_{k-1}) / dt + K_t v_mid + m g e3) . n_mid      thrust along body z
    tau = I (w_k - w_{k-1}) / dt + w x (I w) + w x (Jr Omega e3) + K_r w   (at mid-tick)

(for the paper's plant, eq. 1 in its own terms: Euler rates and accelerations with the d_i
of eq. 8-11). The inverse mixer turns (T, tau) into the thrust each rotor delivered, f_i,
and f_i = e_i F_i (eq. 5) is fitted by exponentially weighted least squares per rotor,

    e_i = sum_j lambda^(k-j) f_i,j F_i,j / sum_j lambda^(k-j) F_i,j^2,  lambda = exp(-dt / tau_e)

starting from a healthy prior (e_i = 1), with a small pseudo-measurement of the current
estimate each tick so that a rotor switched off keeps its estimate. PX4's motor-failure
detector compares each ESC's current with a model of the current its command should draw
(docs.px4.io, "Offline Motor Failure Replay"): it needs ESC telemetry and says failed or
not; this needs only the state and says how much thrust is left, the quantity INDI-based
FTC (Sun et al. 2018) relies on implicitly.

A rotor is in alarm when its loss 1 - e_i exceeds ``alarm_loss`` for ``persistence_s``
(hysteresis: it clears below half of that); it is at or near total loss when e_i stays
below ``total_loss_effectiveness``. Both use the same persistence. The model is the
flight's plant model (``paper`` or ``rigid_body``): the detector knows the vehicle's model
as the controllers know d_i, never the fault.
"""

from dataclasses import dataclass
import math

import numpy as np
from quad_ftc.core.jit import jit
from quad_ftc.core.model.dynamics import (allocate, clamp_thrust, plant_constants,
                                          residual_rotor_speed)
from quad_ftc.core.model.rotation import (body_z, euler_to_matrix, quaternion_to_matrix,
                                          rotate)

PLANT_MODELS = ('paper', 'rigid_body')
# Each tick also "measures" the current estimate with the weight of a command of this size:
# negligible against a real command, it keeps the fit from dividing noise by a rotor that is
# (nearly) off (a 1e-4 N error on a 1e-3 N command would read as a 10 % loss).
_REGULARISING_COMMAND_N = 0.1


@dataclass(frozen=True)
class DetectorParams:
    """The detector's tuning (``config/active_ftc.yaml``)."""

    time_constant_s: float = 0.005       # tau_e, memory of the least-squares fit
    alarm_loss: float = 0.05             # 1 - e_i above this (held) raises an alarm
    total_loss_effectiveness: float = 0.35  # e_i below this (held): at or near total loss
    persistence_s: float = 0.004         # how long a condition must hold


# The fit's bundles are plain tuples, unpacked to names on entry: numba takes a tuple of
# floats and arrays from Python at no cost, a namedtuple at 1-3 us a call (measured: the
# detector's update 5 -> 19 us), and the detector runs every tick.
#   sample: (fields, state) of one tick: the Odometry fields (quaternion at 3:7, body
#           velocity at 7:10, body rates at 10:13) and the Euler 12-state made from them
#   model:  (rigid, dt_s, forgetting, constants): the plant model (True: the rigid body),
#           the tick [s], lambda = exp(-dt / tau_e) and ``plant_constants(vehicle)``
#   fit:    (numerator, denominator, delivered_n, estimate): 4 floats each, in place


@jit
def _velocity_and_thrust_axis(rigid, sample):
    """(World velocity, body z in the world) of one sample, in the plant model's terms.

    Rigid body: R(quat) v_body and R(quat) e3 from the Odometry fields, no Euler angles in
    between. Eq. 1: the 12-state's world velocity and R(phi, theta, psi) e3.
    """
    fields, x = sample
    if rigid:
        matrix = quaternion_to_matrix(fields[3], fields[4], fields[5], fields[6])
        return rotate(matrix, (fields[7], fields[8], fields[9])), body_z(matrix)
    return (x[6], x[7], x[8]), body_z(euler_to_matrix(x[3], x[4], x[5]))


@jit
def _rates(rigid, sample):
    """Return the rates the torque balance is written in: body rates (rigid) or Euler rates."""
    fields, x = sample
    if rigid:
        return fields[10], fields[11], fields[12]
    return x[9], x[10], x[11]


@jit
def measured_wrench(model, before, after, forces_cmd_n):
    """(T [N], tau_roll, tau_pitch, tau_yaw [N m]) the rotors gave over one tick.

    ``model`` (above), rigid: Newton-Euler in body rates from the Odometry fields; otherwise
    eq. 1 in Euler rates from the 12-states. ``before``, ``after``: the samples at either
    end; ``forces_cmd_n``: the commands held over the tick.
    """
    rigid, dt_s, _, constants = model
    p = constants[0]
    mass = p.mass_kg
    v0, n0 = _velocity_and_thrust_axis(rigid, before)
    v1, n1 = _velocity_and_thrust_axis(rigid, after)
    nx = n0[0] + n1[0]
    ny = n0[1] + n1[1]
    nz = n0[2] + n1[2]
    norm = math.sqrt(nx * nx + ny * ny + nz * nz)
    fx = mass * (v1[0] - v0[0]) / dt_s + p.drag_x_n_s_m * 0.5 * (v0[0] + v1[0])
    fy = mass * (v1[1] - v0[1]) / dt_s + p.drag_y_n_s_m * 0.5 * (v0[1] + v1[1])
    fz = (mass * (v1[2] - v0[2]) / dt_s + p.drag_z_n_s_m * 0.5 * (v0[2] + v1[2])
          + mass * p.gravity_m_s2)
    thrust = (fx * nx + fy * ny + fz * nz) / norm
    omega = residual_rotor_speed(forces_cmd_n, p.thrust_coefficient_n_s2, p.rotor_thrust_max_n)
    ix = p.inertia_x_kg_m2
    iy = p.inertia_y_kg_m2
    iz = p.inertia_z_kg_m2
    jr = p.rotor_inertia_kg_m2
    w0 = _rates(rigid, before)
    w1 = _rates(rigid, after)
    a = 0.5 * (w0[0] + w1[0])
    b = 0.5 * (w0[1] + w1[1])
    c = 0.5 * (w0[2] + w1[2])
    da = (w1[0] - w0[0]) / dt_s
    db = (w1[1] - w0[1]) / dt_s
    dc = (w1[2] - w0[2]) / dt_s
    if rigid:   # I w' + w x (I w) + w x (Jr Omega e3) + K_r w
        tau_roll = ix * da + (iz - iy) * b * c + jr * b * omega + p.drag_roll_n_m_s * a
        tau_pitch = iy * db + (ix - iz) * c * a - jr * a * omega + p.drag_pitch_n_m_s * b
        tau_yaw = iz * dc + (iy - ix) * a * b + p.drag_yaw_n_m_s * c
    else:       # eq. 1: I eta'' - (cross and gyroscopic terms) + K eta'
        tau_roll = ix * da - (iy - iz) * b * c + jr * b * omega + p.drag_roll_n_m_s * a
        tau_pitch = iy * db - (iz - ix) * a * c - jr * a * omega + p.drag_pitch_n_m_s * b
        tau_yaw = iz * dc - (ix - iy) * a * b + p.drag_yaw_n_m_s * c
    return thrust, tau_roll, tau_pitch, tau_yaw


@jit
def fit_effectiveness(model, before, after, forces_cmd_n, fit):
    """One least-squares step: writes each rotor's delivered thrust and its effectiveness.

    ``model``, ``before``, ``after``, ``fit``: the bundles above (``fit`` in place).
    """
    _, _, forgetting, constants = model
    numerator, denominator, delivered_n, estimate = fit
    p = constants[0]
    thrust, tau_roll, tau_pitch, tau_yaw = measured_wrench(model, before, after, forces_cmd_n)
    f = allocate(thrust, tau_roll, tau_pitch, tau_yaw, p.arm_length_m,
                 p.thrust_coefficient_n_s2, p.drag_torque_coefficient_n_m_s2)
    for i in range(4):
        command = clamp_thrust(forces_cmd_n[i], p.rotor_thrust_max_n)
        delivered_n[i] = f[i]
        weight = _REGULARISING_COMMAND_N * _REGULARISING_COMMAND_N
        numerator[i] = forgetting * numerator[i] + f[i] * command + weight * estimate[i]
        denominator[i] = forgetting * denominator[i] + command * command + weight
        estimate[i] = min(1.0, max(0.0, numerator[i] / denominator[i]))


class FaultDetector:
    """Per-rotor effectiveness estimate, alarms and isolation; explicit dt and state.

    ``update(fields, x, forces_cmd_n)`` takes tick k's Odometry fields and 12-state and the
    commands held over the tick before; it returns ``estimate`` (4 fractions). Then
    ``alarm`` (4 flags), ``isolated_rotor`` (1..4 of the lowest estimate in alarm, 0 if
    none) and ``total_loss_rotor`` (1..4 at or near total loss, 0 if none) hold.
    """

    def __init__(self, params, vehicle, dt_s, plant_model='paper'):
        if not dt_s > 0.0:
            raise ValueError(f'detector step must be > 0 s, got {dt_s!r}')
        if plant_model not in PLANT_MODELS:
            raise ValueError(f'plant model must be one of {PLANT_MODELS}, got {plant_model!r}')
        self.params = params
        self.dt_s = float(dt_s)
        self.rigid = plant_model == 'rigid_body'
        self._forgetting = math.exp(-self.dt_s / params.time_constant_s)
        self._model = (self.rigid, self.dt_s, self._forgetting, plant_constants(vehicle))
        # A healthy prior: as if the hover command had been fitted for ever.
        hover = vehicle.hover_rotor_thrust_n
        prior = hover * hover / (1.0 - self._forgetting)
        self.numerator = np.full(4, prior)
        self.denominator = np.full(4, prior)
        self.estimate = np.ones(4)
        self.delivered_n = np.zeros(4)
        self._fit = (self.numerator, self.denominator, self.delivered_n, self.estimate)
        self.alarm = np.zeros(4)
        self.isolated_rotor = 0
        self.total_loss_rotor = 0
        self._persist_ticks = max(1, int(round(params.persistence_s / self.dt_s)))
        self._alarm_count = [0, 0, 0, 0]
        self._clear_count = [0, 0, 0, 0]
        self._total_count = [0, 0, 0, 0]
        self._previous = None

    def update(self, fields, x, forces_cmd_n):
        """Fit the tick that ended at this state; return the estimate (a view, 4 floats)."""
        sample = (fields, x)
        if self._previous is not None:
            fit_effectiveness(self._model, self._previous, sample, tuple(forces_cmd_n),
                              self._fit)
        self._previous = sample
        self._classify()
        return self.estimate

    def _classify(self):
        params = self.params
        n = self._persist_ticks
        for i, e in enumerate(self.estimate.tolist()):
            loss = 1.0 - e
            if self.alarm[i] == 0.0:
                self._alarm_count[i] = self._alarm_count[i] + 1 if loss > params.alarm_loss \
                    else 0
                if self._alarm_count[i] >= n:
                    self.alarm[i] = 1.0
                    self._clear_count[i] = 0
            else:
                self._clear_count[i] = self._clear_count[i] + 1 \
                    if loss < 0.5 * params.alarm_loss else 0
                if self._clear_count[i] >= n:
                    self.alarm[i] = 0.0
                    self._alarm_count[i] = 0
            self._total_count[i] = self._total_count[i] + 1 \
                if e < params.total_loss_effectiveness else 0
        in_alarm = [i for i in range(4) if self.alarm[i] != 0.0]
        self.isolated_rotor = (1 + min(in_alarm, key=lambda i: self.estimate[i])
                               if in_alarm else 0)
        total = [i for i in range(4) if self._total_count[i] >= n]
        self.total_loss_rotor = 1 + min(total, key=lambda i: self.estimate[i]) if total else 0
