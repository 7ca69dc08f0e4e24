"""Adaptive sliding-mode attitude laws: NASMC (eq. 12-17, 23) and MASMC (eq. 24-28).

Split as PX4 splits ``AttitudeControl`` from ``mc_att_control``: ``Nasmc`` and ``Masmc``
are the control laws (explicit dt and state, ``step()`` returns torques);
``AttitudeController`` wraps a law with what a vehicle needs around it (setpoint
extrapolation, the known model terms, allocation to rotor thrusts) behind the controller
interface (``update(t_s, observation, setpoint)``, core/control/interface.py).
"""

from dataclasses import dataclass
import math
from typing import NamedTuple

import numpy as np
from quad_ftc.core.control.interface import AttitudeCommand
from quad_ftc.core.control.position import extrapolate_compiled, SETPOINT_TYPES, STATE_TYPES
from quad_ftc.core.jit import jit, specialised
from quad_ftc.core.model.dynamics import (allocate, PITCH, PITCH_RATE, residual_rotor_speed,
                                          ROLL, ROLL_RATE, YAW, YAW_RATE)

AXES = ('roll', 'pitch', 'yaw')


@jit
def sat(s):
    """Boundary-layer saturation of the switching term (docs/model.md §4)."""
    if s > 1.0:
        return 1.0
    if s < -1.0:
        return -1.0
    return s


class Airframe(NamedTuple):
    """The nominal vehicle around a law: its d_i (eq. 8-11) and the allocation (eq. 1)."""

    inertia_kg_m2: tuple              # (I_x, I_y, I_z): the law's 1/h_i
    rotor_inertia_kg_m2: float        # J_r
    thrust_coefficient_n_s2: float    # b
    drag_torque_coefficient_n_m_s2: float   # d
    arm_length_m: float               # L
    rotor_thrust_max_n: float


def airframe_of(vehicle, inertia_kg_m2=None):
    """Pack a VehicleParams as an Airframe (with the law's nominal inertia if given)."""
    inertia = vehicle.inertia_kg_m2 if inertia_kg_m2 is None else inertia_kg_m2
    return Airframe(tuple(float(i) for i in inertia), float(vehicle.rotor_inertia_kg_m2),
                    float(vehicle.thrust_coefficient_n_s2),
                    float(vehicle.drag_torque_coefficient_n_m_s2),
                    float(vehicle.arm_length_m), float(vehicle.rotor_thrust_max_n))


@jit
def known_model_terms(rates, forces_n, airframe):
    """d_1..d_3 of eq. 8-11 [rad/s^2]: cross-inertia and gyroscopic terms."""
    omega = residual_rotor_speed(forces_n, airframe.thrust_coefficient_n_s2,
                                 airframe.rotor_thrust_max_n)
    ix, iy, iz = airframe.inertia_kg_m2
    jr = airframe.rotor_inertia_kg_m2
    p, q, r = rates
    return ((iy - iz) / ix * q * r - jr / ix * q * omega,
            (iz - ix) / iy * p * r + jr / iy * p * omega,
            (ix - iy) / iz * p * q)


# Rows of the gain matrix handed to the kernel (columns: roll, pitch, yaw): the paper's
# gains, then the bounded-adaptation terms of the robust laws (docs/model.md §15). The
# paper's laws carry their neutral values (sigma 0, dead zone 0, bounds
# inf, boundary layer 1 rad/s), which leave every floating-point result as eq. 17 / 28 give it.
(_C, _BETA, _ALPHA2, _ALPHA1, _INERTIA, _SIGMA, _DEAD_ZONE, _GAMMA_MAX, _LAYER, _SIGMA_W,
 _W_MAX) = range(11)
GAIN_ROWS = 11
# Where s_i, Gamma_hat_i and W_i^T V sit in a law's telemetry (the log's and the internals
# topic's order).
SURFACE, SWITCHING_GAIN, FAULT_ESTIMATE = 0, 3, 6
TELEMETRY_SIZE = 9


class SmcLaw(NamedTuple):
    """A sliding-mode law's gains and adaptive state, as ``smc_step`` takes them.

    The arrays are the law object's own and advance in place.
    """

    gains: np.ndarray        # (11, 3): rows c, beta, alpha2, alpha1, nominal inertia I_i,
    #                          sigma, dead zone, Gamma_max, boundary layer, sigma_W, W_max
    rbf: np.ndarray          # (2, K): centres c_k and 1 / (2 b_k^2); K = 0 for NASMC
    dt_s: float
    weights: np.ndarray      # (3, K): W_i (eq. 28)
    telemetry: np.ndarray    # (9,): s_i, Gamma_hat_i (state), W_i^T V of the last step
    torques_n_m: np.ndarray  # (3,): (U_roll, U_pitch, U_yaw) of the last step


@jit
def smc_step(angles, rates, angles_d, rates_d, accels_d, known_terms, law):
    """One step of the sliding-mode law on all three axes; NASMC when ``law.weights`` is empty.

    e = x - x_d, s = e' + c e                                       (eq. 12-13)
    u = I (-d - c e' + x''_d - W^T V(z) - Gamma_hat sat(s / phi) - beta s)   (eq. 23 / 27)
    Gamma_hat' = alpha2 (|s_D| - sigma Gamma_hat), Gamma_hat <= Gamma_max   (eq. 17 / 28; R1-R3)
    W' = alpha1 (s_D V(z) - sigma_W W), |W_k| <= W_max                      (eq. 28; R4-R5)
    V_k = exp(-|z - c_k|^2 / (2 b_k^2)), z = (e, e')                        (eq. 24-26)
    s_D = s - clip(s, -delta, delta): the dead zone (R1). The paper's laws have sigma =
    sigma_W = delta = 0, phi = 1 rad/s and no bounds: s_D = s, and each added operation
    (x - 0, x * 1, min(x, inf)) returns its operand exactly, so they fly eq. 17 / 28 bit for
    bit. Adaptive states advance by explicit Euler after their use in u. ``law`` is an
    SmcLaw: writes its telemetry (s, Gamma_hat, W^T V) and torques.
    """
    gains = law.gains
    rbf = law.rbf
    weights = law.weights
    telemetry = law.telemetry
    dt_s = law.dt_s
    for i in range(3):
        error = angles[i] - angles_d[i]
        error_rate = rates[i] - rates_d[i]
        s = error_rate + gains[_C, i] * error
        dead_zone = gains[_DEAD_ZONE, i]
        s_adapt = s - min(max(s, -dead_zone), dead_zone)   # R1: 0 inside the dead zone
        estimate = 0.0
        weight_rate = dt_s * gains[_ALPHA1, i] * s_adapt
        weight_keep = 1.0 - dt_s * gains[_ALPHA1, i] * gains[_SIGMA_W, i]   # R4: leakage
        weight_max = gains[_W_MAX, i]
        for k in range(weights.shape[1]):
            de = error - rbf[0, k]
            dr = error_rate - rbf[0, k]
            v = math.exp(-(de * de + dr * dr) * rbf[1, k])
            estimate += weights[i, k] * v
            # R5: projection onto the box |W_ik| <= W_max
            weights[i, k] = min(max(weights[i, k] * weight_keep + weight_rate * v,
                                    -weight_max), weight_max)
        gamma = telemetry[SWITCHING_GAIN + i]
        accel = (-known_terms[i] - gains[_C, i] * error_rate + accels_d[i] - estimate
                 - gamma * sat(s / gains[_LAYER, i]) - gains[_BETA, i] * s)
        law.torques_n_m[i] = accel * gains[_INERTIA, i]
        # R2 (sigma-modification) and R3 (projection onto [0, Gamma_max]; the lower bound
        # holds by itself: with dt alpha2 sigma <= 1, checked at construction, the step is a
        # convex combination of Gamma_hat >= 0 and |s_D| / sigma >= 0)
        gamma_keep = 1.0 - dt_s * gains[_ALPHA2, i] * gains[_SIGMA, i]
        telemetry[SWITCHING_GAIN + i] = min(
            gamma * gamma_keep + dt_s * gains[_ALPHA2, i] * abs(s_adapt), gains[_GAMMA_MAX, i])
        telemetry[SURFACE + i] = s
        telemetry[FAULT_ESTIMATE + i] = estimate


@jit(inline=True)
def smc_command(t_s, state, setpoint, forces_prev_n, law, airframe):
    """One attitude tick of NASMC or MASMC: the rotor thrusts and the angles tracked.

    The setpoint extrapolated to ``t_s``, d_i from the last command ``forces_prev_n`` (its
    residual rotor speed), the law's step (``smc_step``) on the observed 12-state, and the
    torques allocated with the setpoint's thrust U1. Returns (F1..F4 [N], angles_d [rad]).
    AttitudeController.update and the flight kernel both call it.
    """
    angles_d, rates_d, accels_d = extrapolate_compiled(setpoint, t_s)
    rates = (state[ROLL_RATE], state[PITCH_RATE], state[YAW_RATE])
    known = known_model_terms(rates, forces_prev_n, airframe)
    smc_step((state[ROLL], state[PITCH], state[YAW]), rates, angles_d, rates_d, accels_d,
             known, law)
    torques = law.torques_n_m
    forces = allocate(setpoint.thrust_n, torques[0], torques[1], torques[2],
                      airframe.arm_length_m, airframe.thrust_coefficient_n_s2,
                      airframe.drag_torque_coefficient_n_m_s2)
    return forces, angles_d


# The types of a law's bundle and airframe, for ``jit.specialised`` call sites.
SMC_LAW_TYPES = SmcLaw(np.zeros((GAIN_ROWS, 3)), np.zeros((2, 0)), 0.0, np.zeros((3, 0)),
                       np.zeros(TELEMETRY_SIZE), np.zeros(3))
AIRFRAME_TYPES = Airframe((0.0,) * 3, 0.0, 0.0, 0.0, 0.0, 0.0)
# AttitudeController.update's call (ClosedLoop's and the nodes', every tick), for these
# types: a tick's floats and tuples, a law's own bundles (see ``jit.specialised``).
smc_command_call = specialised(smc_command, 0.0, STATE_TYPES, SETPOINT_TYPES, (0.0,) * 4,
                               SMC_LAW_TYPES, AIRFRAME_TYPES)


@dataclass(frozen=True)
class SmcParams:
    """Gains per axis (roll, pitch, yaw); defaults are the paper's (section 4)."""

    c: tuple = (5.0, 5.0, 5.0)            # sliding surface slope [1/s]
    beta: tuple = (50.0, 50.0, 50.0)      # proportional reaching gain [1/s]
    alpha2: tuple = (150.0, 150.0, 150.0)  # switching-gain adaptation rate
    switching_gain_initial: tuple = (0.0, 0.0, 0.0)   # Gamma_hat_i(0)
    # MASMC only: the RBF network (eq. 24-26)
    alpha1: tuple = (50.0, 50.0, 50.0)    # weight adaptation rate
    rbf_centres: tuple = (-1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5)  # same for e and e_dot
    # b_k: 2, the top of the 1-2 the literature uses; the rbf campaign chose it (README)
    rbf_widths: tuple = (2.0,) * 7
    # The robust laws only (docs/model.md §15, R1-R5); these defaults are
    # neutral: the paper's eq. 17 / 28 exactly. config/*_robust.yaml give the chosen values.
    switching_leakage_sigma: tuple = (0.0, 0.0, 0.0)   # sigma_i of R2 [s]
    adaptation_dead_zone_rad_s: tuple = (0.0, 0.0, 0.0)   # delta_i of R1, on |s|
    switching_gain_max: tuple = (math.inf,) * 3   # Gamma_max of R3 [rad/s^2]
    boundary_layer_rad_s: tuple = (1.0, 1.0, 1.0)   # phi_i: sat(s / phi) (the paper's: 1)
    network_leakage_sigma: tuple = (0.0, 0.0, 0.0)   # sigma_W of R4 [s]
    network_weight_max: tuple = (math.inf,) * 3   # W_max of R5 [rad/s^2]


# The robust laws' fields, in SmcParams and in the gain matrix's rows (same order).
ROBUST_FIELDS = ('switching_leakage_sigma', 'adaptation_dead_zone_rad_s', 'switching_gain_max',
                 'boundary_layer_rad_s', 'network_leakage_sigma', 'network_weight_max')
NEUTRAL_ROBUST = {name: getattr(SmcParams, name) for name in ROBUST_FIELDS}


class Nasmc:
    """NASMC, the paper's baseline: s = e' + c e, adaptive switching gain Gamma_hat.

    State: Gamma_hat (3); the last s and torques are kept for telemetry. ``step`` takes
    the angles, rates and the setpoint with its derivatives, and d_i of eq. 8-11.
    """

    name = 'nasmc'
    uses_network = False
    robust = False   # True: the bounded-adaptation terms R1-R5 may be set

    def __init__(self, params, inertia_kg_m2, dt_s):
        if not dt_s > 0.0:
            raise ValueError(f'attitude loop step must be > 0 s, got {dt_s!r}')
        self.params = params
        self.dt_s = float(dt_s)
        self.inertia_kg_m2 = tuple(inertia_kg_m2)  # nominal: the law's 1/h_i
        robust = [getattr(params, name) for name in ROBUST_FIELDS]
        if not self.robust and any(value != NEUTRAL_ROBUST[name]
                                   for name, value in zip(ROBUST_FIELDS, robust)):
            raise ValueError(f"{self.name} is the paper's law: its bounded-adaptation "
                             f'parameters must be neutral (use {self.name}_robust)')
        gains = np.array([params.c, params.beta, params.alpha2, params.alpha1,
                          self.inertia_kg_m2, *robust], dtype=np.float64)
        # The leakage's Euler factors (1 - dt alpha sigma) must stay in [0, 1]: beyond, the
        # discrete law overshoots its fixed point and Gamma_hat or W changes sign each step.
        for row, rate, name in ((_SIGMA, _ALPHA2, 'switching_leakage_sigma'),
                                (_SIGMA_W, _ALPHA1, 'network_leakage_sigma')):
            alpha = gains[rate]
            product = self.dt_s * alpha * gains[row]
            if np.any(product > 1.0):
                raise ValueError(f'{name}: dt alpha sigma must be <= 1 (got '
                                 f'{float(product.max()):.3g} at dt {self.dt_s:g} s)')
        centres = params.rbf_centres if self.uses_network else ()
        widths = params.rbf_widths if self.uses_network else ()
        if len(centres) != len(widths):
            raise ValueError('rbf_centres and rbf_widths must have the same length')
        rbf = np.array([centres, [1.0 / (2.0 * b * b) for b in widths]],
                       dtype=np.float64).reshape(2, len(centres))
        self.weights = np.zeros((3, len(centres)))   # W_i(0) = 0 (eq. 28)
        # One buffer, so telemetry is copied out in one call: views on it follow.
        self.telemetry = np.zeros(TELEMETRY_SIZE)
        self.surface = self.telemetry[SURFACE:SURFACE + 3]     # s_i of the last step
        self.switching_gain = self.telemetry[SWITCHING_GAIN:SWITCHING_GAIN + 3]  # Gamma_hat_i
        self.switching_gain[:] = params.switching_gain_initial
        # W^T V [rad/s^2]; zero without a network
        self.fault_estimate = self.telemetry[FAULT_ESTIMATE:FAULT_ESTIMATE + 3]
        self.torques_n_m = np.zeros(3)
        self.bundle = SmcLaw(gains, rbf, self.dt_s, self.weights, self.telemetry,
                             self.torques_n_m)

    def step(self, angles, rates, angles_d, rates_d, accels_d, known_terms):
        """Torques (U_roll, U_pitch, U_yaw) [N m]; advances the adaptive state by dt."""
        smc_step(angles, rates, angles_d, rates_d, accels_d, known_terms, self.bundle)
        return self.torques_n_m


class Masmc(Nasmc):
    """MASMC, the proposed law: NASMC plus an RBF network learning the fault term.

    State: Gamma_hat (3) and the weights W (3 x K). W_i^T V is the running estimate of
    the fault (and drag) term f_i + xi_i of eq. 8-11.
    """

    name = 'masmc'
    uses_network = True


class NasmcRobust(Nasmc):
    """NASMC with bounded adaptation (R1-R3 on Gamma_hat, a boundary layer phi)."""

    name = 'nasmc_robust'
    robust = True


class MasmcRobust(Masmc):
    """MASMC with bounded adaptation (R1-R3 on Gamma_hat, R1, R4-R5 on W, phi)."""

    name = 'masmc_robust'
    robust = True


# The sliding-mode laws (name -> class): what AttitudeController wraps and the flight
# kernel compiles (one smc_step for all: the robust terms are gain rows).
SMC_LAWS = {law.name: law for law in (Nasmc, Masmc, NasmcRobust, MasmcRobust)}


class AttitudeController:
    """A sliding-mode law plus the vehicle around it: the controller interface's update.

    ``update(t_s, observation, setpoint)`` gives the AttitudeCommand (core/control/
    interface.py). Holds the last rotor command: the residual rotor speed Omega in the
    gyroscopic terms d_i comes from it.
    """

    uses_detector = False

    def __init__(self, smc, vehicle):
        self.smc = smc          # the Nasmc or Masmc it runs
        self.vehicle = vehicle
        self.airframe = airframe_of(vehicle, smc.inertia_kg_m2)
        hover = vehicle.hover_rotor_thrust_n
        self.forces_n = (hover, hover, hover, hover)
        self.torques_n_m = smc.torques_n_m   # the law's own array: the last update's

    def update(self, t_s, observation, setpoint):
        """Give the AttitudeCommand for the Observation at ``t_s`` and the AttitudeSetpoint."""
        self.forces_n, angles_d = smc_command_call(t_s, observation.euler_state, setpoint,
                                                   self.forces_n, self.smc.bundle,
                                                   self.airframe)
        return AttitudeCommand(self.forces_n, angles_d, tuple(self.smc.telemetry.tolist()))

    def warm_up(self):
        """Nothing to compile beyond what ``runner.warm_up_kernels`` flies through."""
