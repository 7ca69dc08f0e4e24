"""Messages <-> core values. Each function here is the only place its mapping is written.

The field mapping of every topic is in quad_ftc/graph/topics.py and docs/graph.md. The
per-tick messages are written as bytes by the ``*_writer`` templates (quad_ftc/ros/wire.py
says why), from these same mappings.
"""

from geometry_msgs.msg import Transform, Twist, Vector3Stamped
from nav_msgs.msg import Odometry
from quad_ftc.core.control.interface import Detection
from quad_ftc.core.control.position import AttitudeSetpoint
from quad_ftc.core.model.frames import state_to_odometry
from quad_ftc.core.model.rotation import euler_to_quaternion, quaternion_to_euler
from quad_ftc.core.timing import stamp_to_s
from quad_ftc.graph.topics import AXIS_NAMES, BODY_FRAME, ROTOR_NAMES, WORLD_FRAME
from quad_ftc.ros.common import set_stamp, stamp_ns
from quad_ftc.ros.wire import (imu_size, joint_state_size, odometry_size, Template,
                               trajectory_point, trajectory_size, vector3_stamped,
                               vector3_stamped_size)
from sensor_msgs.msg import Imu, JointState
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


def setpoint_values(setpoint, reference):
    """List the 19 floats of the setpoint's trajectory point, and give the thrust [N].

    Trajectory (``_trajectory``'s order): translation = the position reference, rotation =
    the attitude setpoint (ZYX Euler as a quaternion), velocities linear = the velocity
    reference and angular = the setpoint's Euler-angle rates, accelerations likewise.
    """
    return ((*reference.position_m, *euler_to_quaternion(*setpoint.angles_rad),
             *reference.velocity_m_s, *setpoint.rates_rad_s,
             *reference.acceleration_m_s2, *setpoint.accelerations_rad_s2), setpoint.thrust_n)


def _trajectory(t_ns, values):
    """Make the MultiDOFJointTrajectory of ``setpoint_values``' 19 floats."""
    traj = MultiDOFJointTrajectory()
    set_stamp(traj.header.stamp, t_ns)
    traj.header.frame_id = WORLD_FRAME
    traj.joint_names = [BODY_FRAME]
    transform, velocity, acceleration = Transform(), Twist(), Twist()
    t, r = transform.translation, transform.rotation
    (t.x, t.y, t.z, r.x, r.y, r.z, r.w) = values[0:7]
    for twist, start in ((velocity, 7), (acceleration, 13)):
        (twist.linear.x, twist.linear.y, twist.linear.z,
         twist.angular.x, twist.angular.y, twist.angular.z) = values[start:start + 6]
    traj.points = [MultiDOFJointTrajectoryPoint(transforms=[transform], velocities=[velocity],
                                                accelerations=[acceleration])]
    return traj


def _thrust(t_ns, thrust_n):
    """Make the Vector3Stamped of the collective thrust U1 [N] (``vector.z``, body frame)."""
    thrust = Vector3Stamped()
    set_stamp(thrust.header.stamp, t_ns)
    thrust.header.frame_id = BODY_FRAME
    thrust.vector.z = thrust_n
    return thrust


def setpoint_writers():
    """``encode(t_ns, values)`` of the trajectory and ``encode(t_ns, (thrust_n,))``, as bytes."""
    return (Template(lambda v: _trajectory(0, v), 19, trajectory_size),
            Template(lambda v: _thrust(0, v[0]), 1, vector3_stamped_size))


def setpoint_from_wire(trajectory, thrust, yaw_used_rad=0.0):
    """Rebuild the AttitudeSetpoint from its two serialized messages (angles via quaternion).

    ``yaw_used_rad``: the yaw the position loop inverted it with, which no message carries
    (the receiver's state of the setpoint's tick).
    """
    t_ns, transforms, velocities, accelerations = trajectory_point(trajectory)
    return AttitudeSetpoint(stamp_to_s(t_ns), quaternion_to_euler(*transforms[0][3:7]),
                            velocities[0][3:6], accelerations[0][3:6],
                            vector3_stamped(thrust)[1][2], yaw_used_rad)


def odometry_writer():
    """``encode(t_ns, fields)``: the plant's Odometry (OdometryWriter's) as bytes."""
    return Template(lambda fields: OdometryWriter().fill_fields(0, fields), 13, odometry_size)


def rotor_command_writer():
    """``encode(t_ns, speeds_rad_s + forces_n)``: /quad/rotor_cmd as bytes (topic table)."""
    return Template(lambda v: joint_state(0, velocity=v[:4], effort=v[4:]), 8, joint_state_size)


def effectiveness_writer(motor=False):
    """``encode(t_ns, effectiveness)``: /quad/rotor_effectiveness as bytes (topic table).

    ``motor``: a case with motor faults: ``encode(t_ns, propeller + motor)`` (8 floats), the
    motor faults' effectiveness in ``effort``.
    """
    if motor:
        return Template(lambda v: joint_state(0, position=v[:4], effort=v[4:]), 8,
                        joint_state_size)
    return Template(lambda v: joint_state(0, position=v), 4, joint_state_size)


def rotor_speed_writer():
    """``encode(t_ns, speeds_rad_s)``: /quad/rotor_speed as bytes (topic table)."""
    return Template(lambda v: joint_state(0, velocity=v), 4, joint_state_size)


def _wind(values):
    wind = Vector3Stamped()
    wind.header.frame_id = WORLD_FRAME
    wind.vector.x, wind.vector.y, wind.vector.z = values
    return wind


def wind_writer():
    """``encode(t_ns, wind_m_s)``: /quad/wind as bytes, the air velocity in odom."""
    return Template(_wind, 3, vector3_stamped_size)


def imu_message(t_ns, sample, gyro_variance, accel_variance):
    """Make /quad/imu's Imu: ``sample`` gyro xyz [rad/s] then accelerometer xyz [m/s^2].

    No orientation (orientation_covariance[0] = -1, REP 145); each covariance's diagonal the
    per-sample variance of its sensor's white noise ([rad/s]^2, [m/s^2]^2).
    """
    msg = Imu()
    set_stamp(msg.header.stamp, t_ns)
    msg.header.frame_id = BODY_FRAME
    msg.orientation_covariance[0] = -1.0
    w, a = msg.angular_velocity, msg.linear_acceleration
    w.x, w.y, w.z, a.x, a.y, a.z = sample
    for i in (0, 4, 8):
        msg.angular_velocity_covariance[i] = gyro_variance
        msg.linear_acceleration_covariance[i] = accel_variance
    return msg


def imu_writer(gyro_variance, accel_variance):
    """``encode(t_ns, sample)``: /quad/imu as bytes; the variances are the world's."""
    return Template(lambda v: imu_message(0, v, gyro_variance, accel_variance), 6, imu_size)


def internals_writer():
    """``encode(t_ns, command.telemetry)``: an AttitudeCommand's telemetry as bytes.

    Over roll, pitch, yaw (topic table): position = s_i, velocity = Gamma_hat_i, effort =
    W_i^T V.
    """
    return Template(lambda v: joint_state(0, position=v[0:3], velocity=v[3:6], effort=v[6:9],
                                          names=AXIS_NAMES), 9, joint_state_size)


def effectiveness_estimate(t_ns, detector):
    """Pack the fault detector's output (topic table): estimate, total loss, alarms."""
    total = [1.0 if i + 1 == detector.total_loss_rotor else 0.0 for i in range(4)]
    return joint_state(t_ns, position=detector.estimate.tolist(), velocity=total,
                       effort=detector.alarm.tolist())


def detection_from_message(msg):
    """(t_ns, the Detection) of an ``effectiveness_estimate`` message."""
    total = [i + 1 for i, flag in enumerate(msg.velocity) if flag == 1.0]
    return stamp_ns(msg.header.stamp), Detection(tuple(msg.position), tuple(msg.effort),
                                                 total[0] if total else 0)


ACTIVE_LAW_NAMES = ('law', 'rotor')


def active_law(t_ns, law_index, rotor):
    """Pack the attitude controller's active law from ``t_ns`` on (topic table)."""
    return joint_state(t_ns, position=(float(law_index), float(rotor)), names=ACTIVE_LAW_NAMES)
