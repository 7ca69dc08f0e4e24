"""Adaptive sliding-mode attitude laws: NASMC (eq. 12-17, 23) and MASMC (eq. 24-28).

Split as PX4 splits ``AttitudeControl`` from ``mc_att_control``: ``Nasmc`` and ``Masmc``
are the control laws (explicit dt and state, ``update()`` returns torques);
``AttitudeController`` wraps a law with what a vehicle needs around it (setpoint
extrapolation, the known model terms, allocation to rotor thrusts).
"""

from dataclasses import dataclass
import math

import numpy as np
from quad_ftc.core.jit import jit
from quad_ftc.core.model.dynamics import allocate, residual_rotor_speed

AXES = ('roll', 'pitch', 'yaw')


@jit
def sat(s):
    """Boundary-layer saturation of the switching term (docs/model.md §4)."""
    if s > 1.0:
        return 1.0
    if s < -1.0:
        return -1.0
    return s


@jit
def known_model_terms(rates, forces_n, inertia_kg_m2, rotor_inertia_kg_m2,
                      thrust_coefficient, rotor_thrust_max_n):
    """d_1..d_3 of eq. 8-11 [rad/s^2]: cross-inertia and gyroscopic terms."""
    omega = residual_rotor_speed(forces_n, thrust_coefficient, rotor_thrust_max_n)
    ix, iy, iz = inertia_kg_m2
    p, q, r = rates
    return ((iy - iz) / ix * q * r - rotor_inertia_kg_m2 / ix * q * omega,
            (iz - ix) / iy * p * r + rotor_inertia_kg_m2 / iy * p * omega,
            (ix - iy) / iz * p * q)


# Rows of the gain matrix handed to the kernel (columns: roll, pitch, yaw).
_C, _BETA, _ALPHA2, _ALPHA1, _INERTIA = range(5)


@jit
def smc_step(angles, rates, angles_d, rates_d, accels_d, known_terms, gains, rbf, dt_s,
             gamma_hat, weights, surface, fault_estimate, torques):
    """One step of the sliding-mode law on all three axes; NASMC when ``weights`` is empty.

    e = x - x_d, s = e' + c e                                       (eq. 12-13)
    u = I (-d - c e' + x''_d - W^T V(z) - Gamma_hat sat(s) - beta s)   (eq. 23 / 27)
    Gamma_hat' = alpha2 |s|                                          (eq. 17 / 28)
    W' = alpha1 s V(z), V_k = exp(-|z - c_k|^2 / (2 b_k^2)), z = (e, e')  (eq. 24-28)
    Adaptive states advance by explicit Euler after their use in u. ``rbf`` rows are the
    centres c_k and 1 / (2 b_k^2). Writes surface, fault_estimate (W^T V) and torques.
    """
    for i in range(3):
        error = angles[i] - angles_d[i]
        error_rate = rates[i] - rates_d[i]
        s = error_rate + gains[_C, i] * error
        estimate = 0.0
        weight_rate = dt_s * gains[_ALPHA1, i] * s
        for k in range(weights.shape[1]):
            de = error - rbf[0, k]
            dr = error_rate - rbf[0, k]
            v = math.exp(-(de * de + dr * dr) * rbf[1, k])
            estimate += weights[i, k] * v
            weights[i, k] += weight_rate * v
        accel = (-known_terms[i] - gains[_C, i] * error_rate + accels_d[i] - estimate
                 - gamma_hat[i] * sat(s) - gains[_BETA, i] * s)
        torques[i] = accel * gains[_INERTIA, i]
        gamma_hat[i] += dt_s * gains[_ALPHA2, i] * abs(s)
        surface[i] = s
        fault_estimate[i] = estimate


@dataclass(frozen=True)
class SmcParams:
    """Gains per axis (roll, pitch, yaw); defaults are the paper's (section 4)."""

    c: tuple = (5.0, 5.0, 5.0)            # sliding surface slope [1/s]
    beta: tuple = (50.0, 50.0, 50.0)      # proportional reaching gain [1/s]
    alpha2: tuple = (150.0, 150.0, 150.0)  # switching-gain adaptation rate
    gamma_hat_initial: tuple = (0.0, 0.0, 0.0)
    # MASMC only: the RBF network (eq. 24-26)
    alpha1: tuple = (50.0, 50.0, 50.0)    # weight adaptation rate
    rbf_centres: tuple = (-1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5)  # same for e and e_dot
    # b_k: 2, the top of the 1-2 the literature uses; the rbf campaign chose it (README)
    rbf_widths: tuple = (2.0,) * 7


class Nasmc:
    """NASMC, the paper's baseline: s = e' + c e, adaptive switching gain Gamma_hat.

    State: Gamma_hat (3); the last s and torques are kept for telemetry. ``update`` takes
    the angles, rates and the setpoint with its derivatives, and d_i of eq. 8-11.
    """

    name = 'nasmc'
    uses_network = False

    def __init__(self, params, inertia_kg_m2, dt_s):
        if not dt_s > 0.0:
            raise ValueError(f'attitude loop step must be > 0 s, got {dt_s!r}')
        self.params = params
        self.dt_s = float(dt_s)
        self.inertia_kg_m2 = tuple(inertia_kg_m2)  # nominal: the law's 1/h_i
        self._gains = np.array([params.c, params.beta, params.alpha2, params.alpha1,
                                self.inertia_kg_m2], dtype=np.float64)
        centres = params.rbf_centres if self.uses_network else ()
        widths = params.rbf_widths if self.uses_network else ()
        if len(centres) != len(widths):
            raise ValueError('rbf_centres and rbf_widths must have the same length')
        self._rbf = np.array([centres, [1.0 / (2.0 * b * b) for b in widths]],
                             dtype=np.float64).reshape(2, len(centres))
        self.weights = np.zeros((3, len(centres)))   # W_i(0) = 0 (eq. 28)
        # One buffer, so telemetry is copied out in one call: views on it follow.
        self.telemetry = np.zeros(9)
        self.surface = self.telemetry[0:3]          # s_i of the last update
        self.gamma_hat = self.telemetry[3:6]        # Gamma_hat_i
        self.gamma_hat[:] = params.gamma_hat_initial
        self.fault_estimate = self.telemetry[6:9]   # W^T V [rad/s^2]; zero without a network
        self.torques_n_m = np.zeros(3)

    def update(self, angles, rates, angles_d, rates_d, accels_d, known_terms):
        """Torques (U_roll, U_pitch, U_yaw) [N m]; advances the adaptive state by dt."""
        smc_step(angles, rates, angles_d, rates_d, accels_d, known_terms, self._gains,
                 self._rbf, self.dt_s, self.gamma_hat, self.weights, self.surface,
                 self.fault_estimate, self.torques_n_m)
        return self.torques_n_m


class Masmc(Nasmc):
    """MASMC, the proposed law: NASMC plus an RBF network learning the fault term.

    State: Gamma_hat (3) and the weights W (3 x K). W_i^T V is the running estimate of
    the fault (and drag) term f_i + xi_i of eq. 8-11.
    """

    name = 'masmc'
    uses_network = True


CONTROL_LAWS = {'nasmc': Nasmc, 'masmc': Masmc}


class AttitudeController:
    """A control law plus the vehicle around it: setpoint in, rotor thrusts out.

    Holds the last rotor command: the residual rotor speed Omega in the gyroscopic terms
    d_i comes from it.
    """

    def __init__(self, law, vehicle):
        self.law = law
        self.vehicle = vehicle
        hover = vehicle.hover_rotor_thrust_n
        self.forces_n = (hover, hover, hover, hover)
        self.torques_n_m = (0.0, 0.0, 0.0)
        self.reference = None   # (angles_d, rates_d, accels_d) of the last update

    def update(self, t_s, angles, rates, setpoint):
        """Rotor thrust commands F1..F4 [N] for the state at ``t_s``."""
        self.reference = angles_d, rates_d, accels_d = setpoint.at(t_s)
        v = self.vehicle
        known = known_model_terms(rates, self.forces_n, self.law.inertia_kg_m2,
                                  v.rotor_inertia_kg_m2, v.thrust_coefficient_n_s2,
                                  v.rotor_thrust_max_n)
        roll, pitch, yaw = self.torques_n_m = tuple(self.law.update(
            angles, rates, angles_d, rates_d, accels_d, known).tolist())
        self.forces_n = allocate(setpoint.thrust_n, roll, pitch, yaw, v.arm_length_m,
                                 v.thrust_coefficient_n_s2, v.drag_torque_coefficient_n_m_s2)
        return self.forces_n
