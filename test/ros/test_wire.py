"""The per-tick CDR codecs (quad_ftc/ros/wire.py) against rclpy's and rosbags' own.

Writers must produce the message rclpy would (the same bytes but for the padding, which is
zero; the same decoded fields; decodable by rosbags as a bag reader does); readers must
read what any sender writes: other frame ids and joint names, other lengths, big-endian
CDR.
"""

import math

from hypothesis import given, settings, strategies as st
from nav_msgs.msg import Odometry
import pytest
from quad_ftc.graph.topics import AXIS_NAMES
from quad_ftc.ros import messages, wire
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import get_typestore, Stores
from sensor_msgs.msg import JointState

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
FLOATS = st.floats(allow_nan=False, width=64)
STAMPS = st.integers(min_value=0, max_value=2 ** 31 * 10 ** 9 - 1)   # sec is an int32
NAMES = st.text(alphabet='abcdefghijklmnopqrstuvwxyz_/0123456789', max_size=13)


def _odometry(t_ns, fields, frame='odom', child='base_link'):
    msg = messages.OdometryWriter().fill_fields(t_ns, fields)
    msg.header.frame_id, msg.child_frame_id = frame, child
    return msg


def _rosbags_bytes(data, msgtype):
    """Write ``data`` again through rosbags (zeros as padding)."""
    return bytes(TYPESTORE.serialize_cdr(TYPESTORE.deserialize_cdr(data, msgtype), msgtype))


def _same_floats(a, b):
    """Equal bit for bit (so -0.0 and 0.0 differ, as they would in a bag)."""
    return len(a) == len(b) and all(math.copysign(1, x) == math.copysign(1, y) and x == y
                                    for x, y in zip(a, b))


@settings(max_examples=200, deadline=None)
@given(STAMPS, st.lists(FLOATS, min_size=13, max_size=13))
def test_the_odometry_writer_writes_the_bytes_rclpy_writes(t_ns, fields):
    data = messages.odometry_writer().encode(t_ns, fields)
    rclpy_data = bytes(serialize_message(messages.OdometryWriter().fill_fields(t_ns, fields)))
    # rclpy's serialize_message leaves its padding as memory was: the same message, with
    # rosbags' zeros as padding.
    assert data == _rosbags_bytes(rclpy_data, 'nav_msgs/msg/Odometry')
    assert wire.odometry_fields(data) == (t_ns, tuple(fields))
    assert wire.odometry_size(data) == len(data)


@pytest.mark.parametrize('writer, shape', [
    (messages.rotor_command_writer, (0, 4, 4)),
    (messages.effectiveness_writer, (4, 0, 0)),
    (lambda: messages.effectiveness_writer(motor=True), (4, 0, 4)),   # motor faults: effort
    (messages.internals_writer, (3, 3, 3)),
    (messages.rotor_speed_writer, (0, 4, 0)),
])
def test_each_joint_state_writer_writes_the_message_rclpy_and_rosbags_read(writer, shape):
    n = sum(shape)
    values = [0.5 * i - 1.25 for i in range(n)]
    t_ns = 12 * 10 ** 9 + 2_000_000
    data = writer().encode(t_ns, values)
    msg = deserialize_message(data, JointState)
    cut = [0, shape[0], shape[0] + shape[1], n]
    assert [list(msg.position), list(msg.velocity), list(msg.effort)] == [
        values[cut[i]:cut[i + 1]] for i in range(3)]
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 2_000_000)
    # rclpy's serialize_message can return trailing leftover bytes, and leaves its padding
    # as memory was: the same message, with rosbags' zeros as padding.
    rclpy_data = bytes(serialize_message(msg))[:len(data)]
    assert data == _rosbags_bytes(rclpy_data, 'sensor_msgs/msg/JointState')
    assert writer().encode(t_ns, values) == data   # every message alike, byte for byte
    decoded = TYPESTORE.deserialize_cdr(data, 'sensor_msgs/msg/JointState')   # exact size
    assert list(decoded.name) == list(msg.name)
    assert wire.joint_state_arrays(data) == (t_ns, *(tuple(values[cut[i]:cut[i + 1]])
                                                     for i in range(3)))


def test_internals_carry_the_command_s_surface_switching_gain_and_fault_estimate():
    # AttitudeCommand.telemetry: s (3), Gamma_hat (3), W^T V (3).
    msg = deserialize_message(
        messages.internals_writer().encode(0, tuple(float(v) for v in range(1, 10))),
        JointState)
    assert list(msg.name) == list(AXIS_NAMES)
    assert list(msg.position) == [1, 2, 3] and list(msg.velocity) == [4, 5, 6]
    assert list(msg.effort) == [7, 8, 9]


@settings(max_examples=200, deadline=None)
@given(STAMPS, st.lists(FLOATS, min_size=13, max_size=13), NAMES, NAMES, st.booleans())
def test_odometry_from_any_sender_reads_as_rclpy_reads_it(t_ns, fields, frame, child, little):
    msg = _odometry(t_ns, fields, frame, child)
    data = bytes(TYPESTORE.serialize_cdr(_to_rosbags(msg), 'nav_msgs/msg/Odometry',
                                         little_endian=little))
    t_read, read = wire.odometry_fields(data)
    assert t_read == t_ns and _same_floats(read, messages.fields_from_odometry(msg)[1])
    assert wire.odometry_size(data) == len(data)


@settings(max_examples=200, deadline=None)
@given(STAMPS, NAMES, st.lists(NAMES, max_size=5),
       st.lists(st.lists(FLOATS, max_size=6), min_size=3, max_size=3), st.booleans())
def test_joint_states_from_any_sender_read_as_rclpy_reads_them(t_ns, frame, names, arrays,
                                                               little):
    msg = messages.joint_state(t_ns, *arrays, names=names)
    msg.header.frame_id = frame
    data = bytes(TYPESTORE.serialize_cdr(_to_rosbags(msg), 'sensor_msgs/msg/JointState',
                                         little_endian=little))
    t_read, *read = wire.joint_state_arrays(data)
    assert t_read == t_ns
    assert all(_same_floats(r, a) for r, a in zip(read, arrays))
    assert wire.joint_state_size(data) == len(data)


def _to_rosbags(msg):
    """Convert an rclpy message to a rosbags one (through rclpy's bytes)."""
    name = f'{type(msg).__module__.split(".")[0]}/msg/{type(msg).__name__}'
    return TYPESTORE.deserialize_cdr(bytes(serialize_message(msg))[:_size(msg)], name)


def _size(msg):
    data = serialize_message(msg)
    return (wire.odometry_size(data) if isinstance(msg, Odometry)
            else wire.joint_state_size(data))


def test_the_setpoint_writers_carry_the_setpoint_and_the_reference():
    from quad_ftc.core.control.position import AttitudeSetpoint
    from trajectory_msgs.msg import MultiDOFJointTrajectory
    from geometry_msgs.msg import Vector3Stamped

    class Reference:
        position_m, velocity_m_s, acceleration_m_s2 = (1., 2., 3.), (4., 5., 6.), (7., 8., 9.)
    setpoint = AttitudeSetpoint(0.01, (0.1, -0.2, 0.3), (0.4, 0.5, 0.6), (0.7, 0.8, 0.9), 21.5)
    trajectory_wire, thrust_wire = messages.setpoint_writers()
    values, thrust_n = messages.setpoint_values(setpoint, Reference)
    trajectory = trajectory_wire.encode(10_000_000, values)
    thrust = thrust_wire.encode(10_000_000, (thrust_n,))
    traj = deserialize_message(trajectory, MultiDOFJointTrajectory)
    point = traj.points[0]
    assert list(traj.joint_names) == ['base_link'] and traj.header.frame_id == 'odom'
    t = point.transforms[0].translation
    assert (t.x, t.y, t.z) == Reference.position_m
    w, a = point.velocities[0], point.accelerations[0]
    assert (w.linear.x, w.angular.z, a.linear.y, a.angular.x) == (4., 0.6, 8., 0.7)
    msg = deserialize_message(thrust, Vector3Stamped)
    assert (msg.vector.x, msg.vector.y, msg.vector.z) == (0.0, 0.0, 21.5)
    assert msg.header.frame_id == 'base_link' and msg.header.stamp.nanosec == 10_000_000
    back = messages.setpoint_from_wire(trajectory, thrust)
    assert back.stamp_s == 0.01 and back.thrust_n == 21.5
    assert back.rates_rad_s == (0.4, 0.5, 0.6) and back.accelerations_rad_s2 == (0.7, 0.8, 0.9)
    assert back.angles_rad == pytest.approx((0.1, -0.2, 0.3), abs=1e-15)
    TYPESTORE.deserialize_cdr(trajectory, 'trajectory_msgs/msg/MultiDOFJointTrajectory')
    TYPESTORE.deserialize_cdr(thrust, 'geometry_msgs/msg/Vector3Stamped')


@settings(max_examples=100, deadline=None)
@given(STAMPS, NAMES, st.integers(1, 3), st.integers(1, 3), st.booleans())
def test_a_stranger_s_trajectory_reads_its_first_point(t_ns, frame, joints, points, little):
    store_type = 'trajectory_msgs/msg/MultiDOFJointTrajectory'
    cls = TYPESTORE.types
    vec = cls['geometry_msgs/msg/Vector3']
    twist = cls['geometry_msgs/msg/Twist']
    point_type = cls['trajectory_msgs/msg/MultiDOFJointTrajectoryPoint']
    pts = [point_type(
        transforms=[cls['geometry_msgs/msg/Transform'](
            translation=vec(x=p, y=j, z=1.0),
            rotation=cls['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=float(j), w=1.0))
            for j in range(joints)],
        velocities=[twist(linear=vec(x=0.0, y=0.0, z=0.0), angular=vec(x=p, y=j, z=2.0))
                    for j in range(joints)],
        accelerations=[twist(linear=vec(x=0.0, y=0.0, z=0.0), angular=vec(x=p, y=j, z=3.0))
                       for j in range(joints)],
        time_from_start=cls['builtin_interfaces/msg/Duration'](sec=p, nanosec=0))
        for p in range(points)]
    sec, nanosec = divmod(t_ns, 10 ** 9)
    msg = cls[store_type](header=cls['std_msgs/msg/Header'](
        stamp=cls['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec), frame_id=frame),
        joint_names=[f'j{j}' for j in range(joints)], points=pts)
    data = bytes(TYPESTORE.serialize_cdr(msg, store_type, little_endian=little))
    t_read, transforms, velocities, accelerations = wire.trajectory_point(data)
    assert t_read == t_ns and len(transforms) == joints
    assert transforms[-1] == (0.0, joints - 1, 1.0, 0.0, 0.0, joints - 1, 1.0)
    assert velocities[0][3:] == (0.0, 0.0, 2.0) and accelerations[0][3:] == (0.0, 0.0, 3.0)
    assert wire.trajectory_size(data) == len(data)


def test_the_imu_writer_writes_rclpys_message_with_no_orientation_and_the_variances():
    from sensor_msgs.msg import Imu
    sample = (0.01, -0.02, 0.03, 0.1, -0.2, 9.81)   # gyro rad/s, accelerometer m/s^2
    t_ns = 3 * 10 ** 9 + 4_000_000
    data = messages.imu_writer(1.5e-5, 2.5e-4).encode(t_ns, sample)
    msg = deserialize_message(data, Imu)
    assert msg.header.frame_id == 'base_link'
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (3, 4_000_000)
    w, a = msg.angular_velocity, msg.linear_acceleration
    assert (w.x, w.y, w.z, a.x, a.y, a.z) == sample
    assert list(msg.orientation_covariance) == [-1.0] + [0.0] * 8   # REP 145: none
    diagonal = [1.0 if i in (0, 4, 8) else 0.0 for i in range(9)]
    assert list(msg.angular_velocity_covariance) == [1.5e-5 * d for d in diagonal]
    assert list(msg.linear_acceleration_covariance) == [2.5e-4 * d for d in diagonal]
    rclpy_data = bytes(serialize_message(msg))
    assert data == _rosbags_bytes(rclpy_data[:len(data)], 'sensor_msgs/msg/Imu')
    assert wire.imu_size(data) == len(data)
    assert wire.imu_sample(data) == (t_ns, sample[:3], sample[3:])


def test_the_wind_writer_writes_the_air_velocity_in_odom():
    from geometry_msgs.msg import Vector3Stamped
    data = messages.wind_writer().encode(2_000_000, (0.5, -1.25, 0.125))
    msg = deserialize_message(data, Vector3Stamped)
    assert msg.header.frame_id == 'odom'
    assert (msg.vector.x, msg.vector.y, msg.vector.z) == (0.5, -1.25, 0.125)
    assert wire.vector3_stamped(data) == (2_000_000, (0.5, -1.25, 0.125))
    assert wire.vector3_stamped_size(data) == len(data)
