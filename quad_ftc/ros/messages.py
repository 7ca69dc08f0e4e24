"""Messages <-> core values. Each function here is the only place its mapping is written.

The field mapping of every topic is in quad_ftc/graph/topics.py and the README.
"""

from geometry_msgs.msg import Transform, Twist, Vector3Stamped
from nav_msgs.msg import Odometry
from quad_ftc.core.control.position import AttitudeSetpoint
from quad_ftc.core.frames import (euler_to_quaternion, odometry_to_state, quaternion_to_euler,
                                  state_to_odometry)
from quad_ftc.core.timing import stamp_to_s
from quad_ftc.graph.topics import AXIS_NAMES, BODY_FRAME, ROTOR_NAMES, WORLD_FRAME
from quad_ftc.ros.common import set_stamp, stamp_ns
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint


class OdometryWriter:
    """Fills one reused Odometry (publish serializes at once, so reuse is safe and cheap)."""

    def __init__(self):
        self.msg = Odometry()
        self.msg.header.frame_id = WORLD_FRAME
        self.msg.child_frame_id = BODY_FRAME

    def fill(self, t_ns, state):
        """Write the 12-state at ``t_ns``; return the message."""
        return self.fill_fields(t_ns, state_to_odometry(state))

    def fill_fields(self, t_ns, fields):
        """Write Odometry fields (a plant's ``odometry_fields()``) at ``t_ns``; return it."""
        (px, py, pz, qx, qy, qz, qw, vx, vy, vz, wx, wy, wz) = fields
        msg = self.msg
        set_stamp(msg.header.stamp, t_ns)
        pose = msg.pose.pose
        pose.position.x, pose.position.y, pose.position.z = px, py, pz
        o = pose.orientation
        o.x, o.y, o.z, o.w = qx, qy, qz, qw
        twist = msg.twist.twist
        twist.linear.x, twist.linear.y, twist.linear.z = vx, vy, vz
        twist.angular.x, twist.angular.y, twist.angular.z = wx, wy, wz
        return msg


def state_from_odometry(msg):
    """(t_ns, 12-state tuple) from an Odometry."""
    t_ns, fields = fields_from_odometry(msg)
    return t_ns, odometry_to_state(fields)


def fields_from_odometry(msg):
    """(t_ns, the 13 Odometry fields) of a message: quaternion and body rates as sent."""
    pose = msg.pose.pose
    p, o = pose.position, pose.orientation
    v, w = msg.twist.twist.linear, msg.twist.twist.angular
    return stamp_ns(msg.header.stamp), (p.x, p.y, p.z, o.x, o.y, o.z, o.w, v.x, v.y, v.z,
                                        w.x, w.y, w.z)


def joint_state(t_ns, position=(), velocity=(), effort=(), names=ROTOR_NAMES):
    """Make a JointState over ``names`` (default: the four rotors)."""
    msg = JointState()
    set_stamp(msg.header.stamp, t_ns)
    msg.name = list(names)
    msg.position = [float(v) for v in position]
    msg.velocity = [float(v) for v in velocity]
    msg.effort = [float(v) for v in effort]
    return msg


def setpoint_messages(t_ns, setpoint, reference):
    """(MultiDOFJointTrajectory, Vector3Stamped) carrying an AttitudeSetpoint + reference."""
    traj = MultiDOFJointTrajectory()
    set_stamp(traj.header.stamp, t_ns)
    traj.header.frame_id = WORLD_FRAME
    traj.joint_names = [BODY_FRAME]
    transform, velocity, acceleration = Transform(), Twist(), Twist()
    t = transform.translation
    t.x, t.y, t.z = reference.position_m
    r = transform.rotation
    r.x, r.y, r.z, r.w = euler_to_quaternion(*setpoint.angles_rad)
    velocity.linear.x, velocity.linear.y, velocity.linear.z = reference.velocity_m_s
    velocity.angular.x, velocity.angular.y, velocity.angular.z = setpoint.rates_rad_s
    a = acceleration.linear
    a.x, a.y, a.z = reference.acceleration_m_s2
    a = acceleration.angular
    a.x, a.y, a.z = setpoint.accelerations_rad_s2
    traj.points = [MultiDOFJointTrajectoryPoint(transforms=[transform], velocities=[velocity],
                                                accelerations=[acceleration])]
    thrust = Vector3Stamped()
    thrust.header.stamp = traj.header.stamp
    thrust.header.frame_id = BODY_FRAME
    thrust.vector.z = setpoint.thrust_n
    return traj, thrust


def setpoint_from_messages(traj, thrust):
    """Rebuild the AttitudeSetpoint from its two messages (angles via the quaternion)."""
    point = traj.points[0]
    r = point.transforms[0].rotation
    w = point.velocities[0].angular
    a = point.accelerations[0].angular
    t_ns = stamp_ns(traj.header.stamp)
    return AttitudeSetpoint(stamp_to_s(t_ns), quaternion_to_euler(r.x, r.y, r.z, r.w),
                            (w.x, w.y, w.z), (a.x, a.y, a.z), thrust.vector.z)


def law_internals(t_ns, law):
    """Pack the law's telemetry in one JointState over roll, pitch, yaw (topic table)."""
    return joint_state(t_ns, position=law.surface.tolist(), velocity=law.gamma_hat.tolist(),
                       effort=law.fault_estimate.tolist(), names=AXIS_NAMES)


def effectiveness_estimate(t_ns, detector):
    """Pack the fault detector's output (topic table): estimate, total loss, alarms."""
    total = [1.0 if i + 1 == detector.total_loss_rotor else 0.0 for i in range(4)]
    return joint_state(t_ns, position=detector.estimate.tolist(), velocity=total,
                       effort=detector.alarm.tolist())


def estimate_from_message(msg):
    """(t_ns, estimate (4), the rotor at or near total loss (1..4, 0 none)) of a message."""
    total = [i + 1 for i, flag in enumerate(msg.velocity) if flag == 1.0]
    return stamp_ns(msg.header.stamp), tuple(msg.position), (total[0] if total else 0)


ACTIVE_LAW_NAMES = ('law', 'rotor')


def active_law(t_ns, law_index, rotor):
    """Pack the attitude controller's active law from ``t_ns`` on (topic table)."""
    return joint_state(t_ns, position=(float(law_index), float(rotor)), names=ACTIVE_LAW_NAMES)
