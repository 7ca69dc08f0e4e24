"""active_ftc: robust MASMC as the nominal law, the reduced-attitude law once a rotor is lost.

Active fault-tolerant control beside the paper's passive one: the fault detector
(``quad_ftc.core.control.detection``) estimates each rotor's effectiveness; while every rotor can
still balance the yaw torque, MASMC flies (it absorbs partial losses, as the paper shows);
once the detector isolates a rotor at or near total loss, the reduced-attitude law
(``reduced_attitude``) takes over for good: it abandons yaw, spins, and points the thrust
axis where the position loop asks. The switch is one-way (a lost propeller does not grow
back). The nominal law is MASMC with the bounded adaptation of masmc_robust (docs/model.md
§15; config/active_ftc.yaml gives masmc_robust's values): the paper's MASMC loses a healthy
vehicle in px4_sitl before any fault (its Gamma_hat grows without bound under noise). With
the robust terms neutral it is the paper's MASMC to the bit.
"""

from dataclasses import dataclass, field

import numpy as np
from quad_ftc.core.control.attitude import (AIRFRAME_TYPES, AttitudeController, MasmcRobust,
                                            smc_command, SMC_LAW_TYPES, SmcParams)
from quad_ftc.core.control.detection import DetectorParams
from quad_ftc.core.control.interface import AttitudeCommand
from quad_ftc.core.control.position import (AttitudeSetpoint, extrapolate_compiled,
                                            SETPOINT_TYPES, STATE_TYPES)
from quad_ftc.core.control.reduced_attitude import (geometry_of, law_bundle, reduced_tick,
                                                    ReducedAttitudeParams, relaxed_hover,
                                                    thrust_demand)
from quad_ftc.core.jit import jit, JIT_ENABLED, specialised
from quad_ftc.core.model.dynamics import PLANT_CONSTANTS

# Values of the active law (the FlightLog's active_law column, /quad/attitude_controller/
# active_law): index -> name.
ACTIVE_LAWS = ('masmc', 'reduced_attitude')


@dataclass(frozen=True)
class ActiveFtcParams:
    """MASMC's gains, the detector's and the reduced-attitude law's tuning."""

    smc: SmcParams = field(default_factory=SmcParams)
    detector: DetectorParams = field(default_factory=DetectorParams)
    reduced: ReducedAttitudeParams = field(default_factory=ReducedAttitudeParams)


@jit(inline=True)
def active_ftc_command(t_s, fields, state, setpoint, forces_prev_n, detection, law, airframe,
                       active):
    """One attitude tick of active_ftc: the switch, then MASMC or the reduced-attitude law.

    ``fields``, ``state``: the observation's Odometry fields and 12-state; ``detection``:
    (the detector's estimate, 4 floats; its total-loss rotor 1..4, 0 if none); ``law``,
    ``airframe``: MASMC's (``smc_command``); ``active``: ActiveFtc.bundle, (``switch``:
    active law index and abandoned rotor 1..4, ``switched_at_s`` (1), the reduced-attitude
    law's ``law_bundle`` with its geometry by failed rotor). Returns (F1..F4 [N], the
    attitude reference [rad]). ActiveFtc.update and the flight kernel both call it.
    Inlined, as ``detection.detector_step`` (no view made here either).
    """
    estimate, total_loss_rotor = detection
    switch, switched_at_s, reduced = active
    if switch[0] == 0 and total_loss_rotor != 0:   # one way: a lost propeller stays lost
        switch[0] = 1
        switch[1] = total_loss_rotor
        switched_at_s[0] = t_s
    if switch[0] == 0:
        return smc_command(t_s, state, setpoint, forces_prev_n, law, airframe)
    # The demand is the setpoint's roll and pitch about the yaw the position loop saw
    # (eq. 33): that is the reference the thrust axis is scored against.
    yaw_rad = setpoint.yaw_used_rad
    angles, _, _ = extrapolate_compiled(setpoint, t_s)
    n_d, thrust_vertical_n = thrust_demand(setpoint.angles_rad, setpoint.thrust_n, yaw_rad)
    failed = switch[1] - 1
    forces = reduced_tick(fields, n_d, thrust_vertical_n, forces_prev_n, estimate, failed,
                          reduced)
    return (forces[0], forces[1], forces[2], forces[3]), (angles[0], angles[1], yaw_rad)


# ActiveFtc.update's call (ClosedLoop's and the attitude_controller node's, every tick),
# for these types (``jit.specialised``): a tick's floats and tuples, the bundles' arrays.
active_ftc_command_call = specialised(
    active_ftc_command, 0.0, (0.0,) * 13, STATE_TYPES, SETPOINT_TYPES, (0.0,) * 4,
    ((0.0,) * 4, 0), SMC_LAW_TYPES, AIRFRAME_TYPES,
    (np.zeros(2, dtype=np.int64), np.zeros(1), (
        np.zeros((4, 6)), np.zeros(3), np.zeros(1, dtype=PLANT_CONSTANTS), (0.0,) * 4,
        np.zeros(3), np.zeros(3), np.zeros(5), np.zeros(4),
        (np.zeros((2, 3)), np.zeros(3), np.zeros(2), np.zeros(3)))))


class ActiveFtc:
    """The switching attitude controller: MASMC or the reduced-attitude law, by the detector.

    The controller interface's ``update(t_s, observation, setpoint)``; the observation
    carries the fault detector's Detection of the tick (``uses_detector``). ``nominal`` is
    MASMC in its AttitudeController (its telemetry, frozen after the switch); ``bundle``
    the state ``active_ftc_command`` advances; ``active_law`` an index into ACTIVE_LAWS
    and ``abandoned_rotor`` 1..4 (0 before). The relaxed hover of every rotor is solved
    here (ValueError if one has none): the tick after a loss solves nothing.
    """

    name = 'active_ftc'
    uses_network = True   # MASMC flies until the switch
    uses_detector = True
    robust = True         # its MASMC's bounded-adaptation terms may be set (masmc_robust's)

    def __init__(self, params, vehicle, dt_s):
        self.params = params
        self.vehicle = vehicle
        self.dt_s = float(dt_s)
        self.nominal = AttitudeController(
            MasmcRobust(params.smc, vehicle.inertia_kg_m2, dt_s), vehicle)
        geometry = np.array([geometry_of(relaxed_hover(rotor, vehicle,
                                                       params.reduced.spin_rate_rad_s),
                                         params.reduced) for rotor in (1, 2, 3, 4)])
        self.bundle = (np.zeros(2, dtype=np.int64), np.zeros(1),
                       law_bundle(params.reduced, vehicle, self.dt_s, geometry))
        self.forces_n = self.nominal.forces_n   # the last rotor command

    @property
    def active_law(self):
        """Return the law in force: an index into ACTIVE_LAWS."""
        return int(self.bundle[0][0])

    @property
    def abandoned_rotor(self):
        """Return the rotor 1..4 the reduced-attitude law abandoned (0 before the switch)."""
        return int(self.bundle[0][1])

    @property
    def switched_at_s(self):
        """Return the time of the switch [s], or None before it."""
        return float(self.bundle[1][0]) if self.active_law else None

    def update(self, t_s, observation, setpoint):
        """Give the AttitudeCommand of tick ``t_s``: MASMC's, or the reduced-attitude law's."""
        detection = observation.detection
        nominal = self.nominal
        smc = nominal.smc
        self.forces_n, angles = active_ftc_command_call(
            t_s, tuple(observation.odometry), tuple(observation.euler_state), setpoint,
            self.forces_n, (detection.effectiveness, int(detection.total_loss_rotor)),
            smc.bundle, nominal.airframe, self.bundle)
        return AttitudeCommand(self.forces_n, angles, tuple(smc.telemetry.tolist()),
                               self.active_law, self.abandoned_rotor)

    def warm_up(self):
        """Call the kernels only a switch reaches (the reduced-attitude law's), now.

        On a throwaway law, both of its branches (spinning up, and the inversion): the first
        tick after a total loss is then not the one that pays numba's cache load.
        """
        if not JIT_ENABLED:
            return
        vehicle = self.vehicle
        law = ActiveFtc(self.params, vehicle, self.dt_s)
        hover = vehicle.hover_rotor_thrust_n
        setpoint = AttitudeSetpoint(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                                    vehicle.hover_thrust_n, 0.0)   # a level hover
        at_rest = (0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0)   # Odometry
        for spin in (0.0, 30.0):
            active_ftc_command_call(0.0, at_rest + (spin,), (0.0,) * 12, setpoint,
                                    (hover,) * 4, ((1.0, 0.0, 1.0, 1.0), 2),
                                    law.nominal.smc.bundle, law.nominal.airframe, law.bundle)
