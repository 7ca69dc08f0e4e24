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

from quad_ftc.core.control.attitude import AttitudeController, MasmcRobust, SmcParams
from quad_ftc.core.control.detection import DetectorParams
from quad_ftc.core.control.interface import AttitudeCommand
from quad_ftc.core.control.reduced_attitude import (ReducedAttitude, ReducedAttitudeParams,
                                                    thrust_demand)
from quad_ftc.core.jit import JIT_ENABLED

# Values of the active law (the FlightLog's active_law column, /quad/attitude_controller/
# active_law): index -> name.
ACTIVE_LAWS = ('masmc', 'reduced_attitude')


@dataclass(frozen=True)
class ActiveFtcParams:
    """MASMC's gains, the detector's and the reduced-attitude law's tuning."""

    smc: SmcParams = field(default_factory=SmcParams)
    detector: DetectorParams = field(default_factory=DetectorParams)
    reduced: ReducedAttitudeParams = field(default_factory=ReducedAttitudeParams)


class ActiveFtc:
    """The switching attitude controller: MASMC or the reduced-attitude law, by the detector.

    The controller interface's ``update(t_s, observation, setpoint)``; the observation
    carries the fault detector's Detection of the tick (``uses_detector``). ``nominal`` is
    MASMC in its AttitudeController (its telemetry, frozen after the switch), ``reduced``
    the reduced-attitude law once engaged (None before), ``active_law`` an index into
    ACTIVE_LAWS and ``abandoned_rotor`` 1..4 (0 before).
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
        self.reduced = None
        self.active_law = 0
        self.abandoned_rotor = 0
        self.switched_at_s = None
        self.forces_n = self.nominal.forces_n   # the last rotor command

    def update(self, t_s, observation, setpoint):
        """Give the AttitudeCommand of tick ``t_s``: MASMC's, or the reduced-attitude law's."""
        detection = observation.detection
        if self.reduced is None and detection.total_loss_rotor:
            self.reduced = ReducedAttitude(self.params.reduced, self.vehicle, self.dt_s,
                                           detection.total_loss_rotor)
            self.active_law = 1
            self.abandoned_rotor = int(detection.total_loss_rotor)
            self.switched_at_s = t_s
        if self.reduced is None:
            command = self.nominal.update(t_s, observation, setpoint)
            self.forces_n = command.rotor_forces_n
            return AttitudeCommand(command.rotor_forces_n, command.attitude_ref_rad,
                                   command.telemetry, self.active_law, self.abandoned_rotor)
        # The demand is the setpoint's roll and pitch about the yaw the position loop saw
        # (eq. 33): that is the reference the thrust axis is scored against.
        yaw_rad = setpoint.yaw_used_rad
        angles, _, _ = setpoint.at(t_s)
        n_d, thrust_vertical_n = thrust_demand(setpoint.angles_rad, setpoint.thrust_n, yaw_rad)
        self.forces_n = tuple(self.reduced.update(observation.odometry, n_d, thrust_vertical_n,
                                                  self.forces_n,
                                                  detection.effectiveness).tolist())
        return AttitudeCommand(self.forces_n, (angles[0], angles[1], yaw_rad),
                               tuple(self.nominal.smc.telemetry.tolist()), self.active_law,
                               self.abandoned_rotor)

    def warm_up(self):
        """Call the kernels only a switch reaches (the reduced-attitude law's), now.

        On a throwaway law, both of its branches (spinning up, and the inversion): the first
        tick after a total loss is then not the one that pays numba's cache load.
        """
        if not JIT_ENABLED:
            return
        vehicle = self.vehicle
        law = ReducedAttitude(self.params.reduced, vehicle, self.dt_s, 2)
        at_rest = (0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0)   # Odometry
        for spin in (0.0, 30.0):
            law.update(at_rest + (spin,), (0.0, 0.0, 1.0), vehicle.hover_thrust_n,
                       (vehicle.hover_rotor_thrust_n,) * 4, (1.0, 0.0, 1.0, 1.0))
