"""The CDR codecs against rclpy: decode what rclpy serialises, rclpy deserialises what we encode.

Random values, frame and joint names of every length modulo the alignments, both wheel orders.
Padding bytes are undefined (rclpy leaves them uninitialised), so encoded messages are compared
after deserialisation, never byte for byte with rclpy's output.
"""

from __future__ import annotations

import math
import random
import struct

import pytest
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from dpf_control.bags import cdr

NAMES = ['', 'o', 'od', 'odo', 'odom', 'base_link', 'ünïcode_frame', 'x' * 17]
WHEELS = [['right_wheel_joint', 'left_wheel_joint'], ['left_wheel_joint', 'right_wheel_joint'],
          ['r', 'left'], ['a', 'bb']]


def _floats(rng: random.Random, n: int) -> list[float]:
    return [rng.uniform(-1e3, 1e3) for _ in range(n)]


def _stamp(rng: random.Random) -> tuple[int, int]:
    return rng.randint(-2**31, 2**31 - 1), rng.randint(0, 999_999_999)


def _random_odometry(rng: random.Random, frame: str, child: str) -> Odometry:
    msg = Odometry()
    msg.header.stamp.sec, msg.header.stamp.nanosec = _stamp(rng)
    msg.header.frame_id, msg.child_frame_id = frame, child
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    p.x, p.y, p.z, q.x, q.y, q.z, q.w = _floats(rng, 7)
    msg.pose.covariance = _floats(rng, 36)
    t = msg.twist.twist
    t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z = _floats(rng, 6)
    msg.twist.covariance = _floats(rng, 36)
    return msg


def _big_endian(data: bytes, doubles_at: list[tuple[int, int]], u32_at: list[int]) -> bytes:
    """``data`` with the encapsulation flag and the given fields byte-swapped."""
    out = bytearray(data)
    out[1] = 0
    for offset in u32_at:
        out[offset:offset + 4] = out[offset:offset + 4][::-1]
    for offset, count in doubles_at:
        for k in range(count):
            a = offset + 8 * k
            out[a:a + 8] = out[a:a + 8][::-1]
    return bytes(out)


@pytest.mark.parametrize('frame', NAMES)
@pytest.mark.parametrize('child', NAMES[::3])
def test_decode_odometry_of_rclpy_bytes(frame: str, child: str) -> None:
    rng = random.Random(f'{frame}/{child}')
    for _ in range(5):
        msg = _random_odometry(rng, frame, child)
        got = cdr.decode_odometry(bytes(serialize_message(msg)))
        p, q, t = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist
        assert got == (msg.header.stamp.sec, msg.header.stamp.nanosec, p.x, p.y, p.z, q.x, q.y,
                       q.z, q.w, t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y,
                       t.angular.z)


@pytest.mark.parametrize('frame', NAMES)
@pytest.mark.parametrize('child', NAMES[::2])
def test_encoded_odometry_deserialises_in_rclpy(frame: str, child: str) -> None:
    rng = random.Random(f'enc {frame}/{child}')
    encoder = cdr.OdometryEncoder(frame, child)
    for _ in range(5):
        pose_cov, twist_cov = _floats(rng, 36), _floats(rng, 36)
        encoder.set_covariance(pose_cov, twist_cov)
        sec, nanosec = _stamp(rng)
        pose, twist = _floats(rng, 7), _floats(rng, 6)
        data = encoder.encode(sec, nanosec, pose, twist)
        assert isinstance(data, bytes)
        msg = deserialize_message(data, Odometry)
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (sec, nanosec)
        assert (msg.header.frame_id, msg.child_frame_id) == (frame, child)
        p, q, t = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist
        assert [p.x, p.y, p.z, q.x, q.y, q.z, q.w] == pose
        assert [t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y,
                t.angular.z] == twist
        assert list(msg.pose.covariance) == pose_cov
        assert list(msg.twist.covariance) == twist_cov
        assert cdr.decode_odometry(data) == (sec, nanosec, *pose, *twist)
        # rclpy serialises it back to the same size (the layout is the same)
        assert len(serialize_message(msg)) == len(data)


def test_decode_big_endian_odometry() -> None:
    rng = random.Random(3)
    data = bytes(serialize_message(_random_odometry(rng, 'odom', 'base_link')))
    little = cdr.decode_odometry(data)
    pose_at = 4 + 24 + 16  # header; stamp and 'odom'; 'base_link' padded to 8
    swapped = _big_endian(data, [(pose_at, 7 + 36 + 6)], [4, 8, 12, 24])
    assert cdr.decode_odometry(swapped) == little


@pytest.mark.parametrize('bad', [b'', b'\x00\x01', b'\x01\x00\x00\x00' + bytes(100),
                                 b'\x00\x01\x00\x00' + bytes(10),
                                 b'\x00\x01\x00\x00' + bytes(8) + b'\xff\xff\x00\x00'])
def test_decode_odometry_refuses_bad_bytes(bad: bytes) -> None:
    with pytest.raises(cdr.CdrError):
        cdr.decode_odometry(bad)
    data = cdr.OdometryEncoder('odom', 'base_link').encode(0, 0, [0.0] * 7, [0.0] * 6)
    cdr.decode_odometry(data)
    with pytest.raises(cdr.CdrError):
        cdr.decode_odometry(data[:-1])


@pytest.mark.parametrize('names', WHEELS)
@pytest.mark.parametrize('frame', ['', 'base', 'odom_x'])
def test_joint_state_encoder(names: list[str], frame: str) -> None:
    rng = random.Random(f'{names} {frame}')
    encoder = cdr.JointStateEncoder(names, frame)
    for _ in range(5):
        sec, nanosec = _stamp(rng)
        position, velocity, effort = (_floats(rng, len(names)) for _ in range(3))
        msg = deserialize_message(encoder.encode(sec, nanosec, position, velocity, effort),
                                  JointState)
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (sec, nanosec)
        assert msg.header.frame_id == frame
        assert list(msg.name) == names
        assert (list(msg.position), list(msg.velocity), list(msg.effort)) == (
            position, velocity, effort)


@pytest.mark.parametrize('names', [[], ['one'], ['a', 'bb', 'ccc']])
def test_joint_state_encoder_other_sizes(names: list[str]) -> None:
    encoder = cdr.JointStateEncoder(names)
    values = [[float(i + k) for i in range(len(names))] for k in range(3)]
    msg = deserialize_message(encoder.encode(1, 2, *values), JointState)
    assert list(msg.name) == names
    assert [list(msg.position), list(msg.velocity), list(msg.effort)] == values


@pytest.mark.parametrize('names', [*WHEELS, [], ['one'], ['a', 'bb', 'ccc']])
@pytest.mark.parametrize('frame', ['', 'base', 'odom_x'])
def test_decode_joint_state_of_rclpy_bytes(names: list[str], frame: str) -> None:
    rng = random.Random(f'decode {names} {frame}')
    for sizes in ((len(names),) * 3, (len(names), 0, len(names)), (0, 0, 0), (1, 3, 2)):
        msg = JointState(name=names)
        msg.header.stamp.sec, msg.header.stamp.nanosec = _stamp(rng)
        msg.header.frame_id = frame
        msg.position, msg.velocity, msg.effort = (_floats(rng, n) for n in sizes)
        got = cdr.decode_joint_state(serialize_message(msg))
        assert (got.sec, got.nanosec) == (msg.header.stamp.sec, msg.header.stamp.nanosec)
        assert list(got.name) == names
        assert (list(got.position), list(got.velocity), list(got.effort)) == (
            list(msg.position), list(msg.velocity), list(msg.effort))


@pytest.mark.parametrize('bad', [b'', b'\x00\x01\x00\x00', b'\x00\x01\x00\x00' + bytes(11),
                                 b'\x07\x07\x00\x00' + bytes(40)])
def test_decode_joint_state_refuses_bad_bytes(bad: bytes) -> None:
    with pytest.raises(cdr.CdrError):
        cdr.decode_joint_state(bad)


def test_clock_round_trip() -> None:
    rng = random.Random(5)
    for _ in range(20):
        sec, nanosec = _stamp(rng)
        msg = deserialize_message(cdr.encode_clock(sec, nanosec), Clock)
        assert (msg.clock.sec, msg.clock.nanosec) == (sec, nanosec)
        theirs = Clock()
        theirs.clock.sec, theirs.clock.nanosec = sec, nanosec
        assert cdr.decode_clock(bytes(serialize_message(theirs))) == (sec, nanosec)


@pytest.mark.parametrize('n', [0, 1, 2, 3, 7])
def test_float64_array_round_trip(n: int) -> None:
    rng = random.Random(n)
    for _ in range(10):
        values = _floats(rng, n)
        msg = deserialize_message(cdr.encode_float64_array(values), Float64MultiArray)
        assert list(msg.data) == values and not msg.layout.dim and msg.layout.data_offset == 0
        assert cdr.decode_float64_array(bytes(serialize_message(msg))) == tuple(values)


def test_wheel_torques_in_both_orders() -> None:
    """``[tau_right, tau_left]`` keeps its order through both codecs."""
    for tau in ([1.5, -2.25], [-2.25, 1.5], [0.0, -0.0], [math.inf, math.nan]):
        data = cdr.encode_float64_array(tau)
        msg = deserialize_message(data, Float64MultiArray)
        got = cdr.decode_float64_array(data)
        for a, b, c in zip(got, msg.data, tau, strict=True):
            assert struct.pack('<d', a) == struct.pack('<d', b) == struct.pack('<d', c)


@pytest.mark.parametrize('labels', [[''], ['x'], ['rows', 'cols'], ['abc', '', 'defgh']])
def test_decode_float64_array_with_layout(labels: list[str]) -> None:
    rng = random.Random(str(labels))
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=rng.randint(0, 9),
                                          stride=rng.randint(0, 99)) for label in labels]
    msg.layout.data_offset = 3
    msg.data = _floats(rng, 5)
    assert cdr.decode_float64_array(bytes(serialize_message(msg))) == tuple(msg.data)


def test_decode_big_endian_float64_array() -> None:
    data = cdr.encode_float64_array([1.25, -3.5])
    swapped = _big_endian(data, [(20, 2)], [12])
    assert cdr.decode_float64_array(swapped) == (1.25, -3.5)


@pytest.mark.parametrize('bad', [b'', b'\x00\x01\x00\x00', b'\x00\x01\x00\x00' + bytes(8),
                                 cdr.encode_float64_array([1.0, 2.0])[:-1],
                                 b'\x00\x01\x00\x00\x05\x00\x00\x00' + bytes(12),
                                 b'\x02\x01\x00\x00' + bytes(32)])
def test_decode_float64_array_refuses_bad_bytes(bad: bytes) -> None:
    with pytest.raises(cdr.CdrError):
        cdr.decode_float64_array(bad)


@pytest.mark.parametrize('sender', [None, 'a1b2c3d4', '/ns/dpf_controller#7f'])
def test_wheel_command_carries_the_stamp_in_the_layout(sender: str | None) -> None:
    """A stamped command is a plain ``[tau_r, tau_l]`` array for any other reader."""
    rng = random.Random(str(sender))
    for _ in range(20):
        sec, nanosec = _stamp(rng)
        tau = _floats(rng, 2)
        data = cdr.encode_wheel_command(tau[0], tau[1], sec, nanosec, sender)
        msg = deserialize_message(data, Float64MultiArray)
        assert list(msg.data) == tau and msg.layout.data_offset == 0
        assert [(d.size, d.stride) for d in msg.layout.dim] == [(2, 2)]
        assert msg.layout.dim[0].label == cdr.stamp_label(sec, nanosec, sender)
        assert cdr.decode_float64_array(data) == tuple(tau)
        # and rclpy's own serialisation of the same message decodes to the same command
        got = cdr.decode_wheel_command(bytes(serialize_message(msg)))
        assert got == cdr.WheelCommand(tuple(tau), (sec, nanosec), sender)


@pytest.mark.parametrize('labels', [[], [''], ['wheels'], ['stamp=1.5'], ['stamp=x.000000001'],
                                    ['stamp=1.000000001 from='], ['stamp=1.000000001 from=a b'],
                                    ['stamp=99999999999.000000000'], ['wheels', 'stamp=1.0'],
                                    ['stamp=--1.000000000'], ['stamp=.000000000'],
                                    ['stamp=1.0000000001'], ['stamp=3000000000.000000000'],
                                    ['stamp=1.000000000 from=\u00e9'],
                                    ['stamp=1.000000000 from=a\tb'],
                                    ['stamp=1.000000000 from=' + 'a' * 65],
                                    ['stamp=1.000000000 from=a from=b c']])
def test_plain_arrays_are_unstamped_commands(labels: list[str]) -> None:
    msg = Float64MultiArray(data=[1.0, -2.0])
    msg.layout.dim = [MultiArrayDimension(label=label, size=2, stride=2) for label in labels]
    got = cdr.decode_wheel_command(bytes(serialize_message(msg)))
    assert got == cdr.WheelCommand((1.0, -2.0), None, None)


def test_stamp_label_round_trip() -> None:
    assert cdr.stamp_label(12, 340_000_000) == 'stamp=12.340000000'
    assert cdr.parse_stamp_label('stamp=12.340000000 from=x') == ((12, 340_000_000), 'x')
    assert cdr.parse_stamp_label('stamp=-3.000000007') == ((-3, 7), None)
    assert cdr.parse_stamp_label('stamp=1.000000000 from=' + 'a' * 64)[1] == 'a' * 64


def test_stamped_command_in_big_endian() -> None:
    msg = Float64MultiArray(data=[1.25, -3.5])
    msg.layout.dim = [MultiArrayDimension(label='stamp=7.000000001 from=x', size=2, stride=2)]
    data = bytearray(serialize_message(msg))
    data[:2] = b'\x00\x00'
    for offset in (4, 8, 40, 44, 48, 52):       # dim count, label length, size ... count
        data[offset:offset + 4] = data[offset:offset + 4][::-1]
    for offset in (60, 68):
        data[offset:offset + 8] = data[offset:offset + 8][::-1]
    assert cdr.decode_wheel_command(bytes(data)) == cdr.WheelCommand((1.25, -3.5), (7, 1), 'x')
@pytest.mark.parametrize('frame', ['', 'odom', 'a_longer_frame'])
@pytest.mark.parametrize('count', [0, 1, 3])
def test_path_round_trip(frame: str, count: int) -> None:
    import math

    from nav_msgs.msg import Path as PathMsg

    poses = [(0.5 * i, -1.0 * i, 0.3 * i - 1.0) for i in range(count)]
    data = cdr.encode_path(frame, poses, sec=4, nanosec=5)
    msg = deserialize_message(data, PathMsg)
    assert msg.header.frame_id == frame and msg.header.stamp.sec == 4
    assert [(p.pose.position.x, p.pose.position.y) for p in msg.poses] == [
        (x, y) for x, y, _ in poses]
    assert [p.header.frame_id for p in msg.poses] == [frame] * count
    back = cdr.decode_path(serialize_message(msg))
    assert back.frame_id == frame
    assert back.pose_frames == ({frame: 0} if count else {})
    for (x, y, yaw), row in zip(poses, back.poses, strict=True):
        assert row[:2] == (x, y)
        assert row[5:] == pytest.approx((math.sin(yaw / 2), math.cos(yaw / 2)))


def test_decode_path_refuses_bad_bytes() -> None:
    data = cdr.encode_path('odom', [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0)])
    for bad in (data[:3], data[:20], data[:-8], b'\x00\x01\x00\x00' + b'\xff' * 40):
        with pytest.raises(cdr.CdrError):
            cdr.decode_path(bad)
