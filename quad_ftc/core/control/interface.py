"""The controller interface: what every attitude law and the position loop take and give.

As RotorPy's controller template (``update(t, state, flat_output)`` -> a control input) and
PX4's ``AttitudeControl::update`` (the attitude in, the command out, the setpoint set
before), every attitude controller (NASMC, MASMC, active_ftc) is driven by

    command = controller.update(t_s, observation, setpoint)     -> AttitudeCommand

and the position loop by ``setpoint = loop.update(t_s, observation, reference)``. Callers
(the offline runner, the compiled kernel's Python twin, the nodes) never ask which law flies:
a law that uses the fault detector's estimate finds it in the observation (``detection``),
and says so (``uses_detector``) so that the runner builds a detector and the node waits
for its message.

The bundles are namedtuples: numba compiles them (a field read costs what a local does),
and in Python they are tuples with names.
"""

from typing import NamedTuple


class Detection(NamedTuple):
    """The fault detector's output for tick k (``detection.FaultDetector``).

    What /quad/rotor_effectiveness_estimate carries: effectiveness is 1 - gamma (eq. 5).
    """

    effectiveness: tuple      # estimated 1 - gamma_i per rotor (4)
    alarm: tuple              # 1.0 where the rotor is in alarm (4)
    total_loss_rotor: int     # 1..4 at or near total loss, 0 if none


class Observation(NamedTuple):
    """What a controller sees of tick k: the plant's state through nav_msgs/Odometry."""

    odometry: tuple           # the 13 Odometry fields (``frames.state_to_odometry``)
    euler_state: tuple        # the Euler 12-state from them (``frames.odometry_to_state``),
    #                           whichever plant flies (the rigid body's own state has 13)
    detection: Detection = None   # the fault detector's, for a law that uses it


class AttitudeCommand(NamedTuple):
    """What an attitude controller gives for tick k: the rotor command and its telemetry."""

    rotor_forces_n: tuple     # F1..F4 [N], held over [t_k, t_k+1)
    attitude_ref_rad: tuple   # (roll, pitch, yaw) the law tracked at t_k (the log's)
    telemetry: tuple          # s (3), Gamma_hat (3), W^T V (3): the internals topic
    active_law: int = None    # a switching controller's law (ACTIVE_LAWS index), else None
    abandoned_rotor: int = 0  # 1..4 once a law has abandoned a rotor, else 0
