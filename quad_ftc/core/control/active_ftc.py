"""active_ftc: MASMC as the nominal law, the reduced-attitude law once a rotor is lost.

Active fault-tolerant control beside the paper's passive one: the fault detector
(``quad_ftc.core.control.detection``) estimates each rotor's effectiveness; while every rotor can
still balance the yaw torque, MASMC flies (it absorbs partial losses, as the paper shows);
once the detector isolates a rotor at or near total loss, the reduced-attitude law
(``reduced_attitude``) takes over for good: it abandons yaw, spins, and points the thrust
axis where the position loop asks. The switch is one-way (a lost propeller does not grow
back).
"""

from dataclasses import dataclass, field

from quad_ftc.core.control.attitude import AttitudeController, Masmc, SmcParams
from quad_ftc.core.control.detection import DetectorParams
from quad_ftc.core.control.reduced_attitude import (ReducedAttitude, ReducedAttitudeParams,
                                                    thrust_demand)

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
    """The switching attitude controller: setpoint, state and the detector's output in.

    ``update`` returns F1..F4 [N]; ``law`` is MASMC (its telemetry, frozen after the
    switch), ``reduced`` the reduced-attitude law once engaged (None before),
    ``active_law`` an index into ACTIVE_LAWS and ``abandoned_rotor`` 1..4 (0 before).
    """

    name = 'active_ftc'
    uses_network = True   # MASMC flies until the switch

    def __init__(self, params, vehicle, dt_s):
        self.params = params
        self.vehicle = vehicle
        self.dt_s = float(dt_s)
        self.nominal = AttitudeController(Masmc(params.smc, vehicle.inertia_kg_m2, dt_s),
                                          vehicle)
        self.law = self.nominal.law
        self.reduced = None
        self.active_law = 0
        self.abandoned_rotor = 0
        self.switched_at_s = None
        self.forces_n = self.nominal.forces_n
        self.reference = None

    def update(self, t_s, state, fields, setpoint, setpoint_yaw_rad, estimate,
               total_loss_rotor):
        """Rotor thrusts for tick ``t_s``.

        ``state``: the Euler 12-state; ``fields``: the Odometry fields it came from;
        ``setpoint_yaw_rad``: the yaw the position loop inverted the setpoint with (eq. 33);
        ``estimate``, ``total_loss_rotor``: the detector's output for this tick.
        """
        if self.reduced is None and total_loss_rotor:
            self.reduced = ReducedAttitude(self.params.reduced, self.vehicle, self.dt_s,
                                           total_loss_rotor)
            self.active_law = 1
            self.abandoned_rotor = int(total_loss_rotor)
            self.switched_at_s = t_s
        if self.reduced is None:
            self.forces_n = self.nominal.update(t_s, state[3:6], state[9:12], setpoint)
            self.reference = self.nominal.reference
            return self.forces_n
        # The demand is the setpoint's roll and pitch about the yaw the position loop saw
        # (eq. 33): that is the reference the thrust axis is scored against.
        angles, rates, accels = setpoint.at(t_s)
        self.reference = ((angles[0], angles[1], setpoint_yaw_rad), rates, accels)
        n_d, thrust_vertical_n = thrust_demand(setpoint.angles_rad, setpoint.thrust_n,
                                               setpoint_yaw_rad)
        self.forces_n = tuple(self.reduced.update(fields, n_d, thrust_vertical_n,
                                                  self.forces_n, estimate).tolist())
        return self.forces_n
