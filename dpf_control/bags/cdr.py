"""CDR codecs of the messages on the lockstep hot path, in pure Python (``struct``, no ROS).

A typed rclpy subscription deserialises every field of a message into Python objects (for an
Odometry, more work than the control step itself) and a typed publish converts and serialises
them again; the simulator and the controller need a handful of numbers. They subscribe raw
(``raw=True`` delivers the CDR bytes), read those numbers here, and publish bytes built here
(``Publisher.publish(bytes)``).

The format is ROS 2's plain CDR (XCDR1): a 4-byte encapsulation header ``00 01 00 00`` (little
endian; ``00 00 00 00`` is big endian), then the fields in declaration order, each primitive
aligned to its own size *counted from the end of the header*: a string is a ``uint32`` length
(including the terminating NUL), the bytes and the NUL; a sequence is a ``uint32`` count and the
elements; a fixed array only the elements; padding bytes are undefined. Encoders write little
endian and no trailing padding; decoders take either byte order and ignore trailing bytes
(rclpy's buffers may carry some).

Layouts (offsets after the header)::

    builtin_interfaces/Time      int32 sec @0, uint32 nanosec @4
    rosgraph_msgs/Clock          Time clock
    std_msgs/Header              Time stamp, string frame_id
    nav_msgs/Odometry            Header, string child_frame_id, then 8-aligned doubles:
                                 pose (position xyz, orientation xyzw, covariance[36]),
                                 twist (linear xyz, angular xyz, covariance[36])
    sensor_msgs/JointState       Header, string[] name, float64[] position, velocity, effort
                                 (encoded and decoded)
    std_msgs/Float64MultiArray   MultiArrayDimension[] dim (string label, uint32 size,
                                 uint32 stride), uint32 data_offset, float64[] data
    nav_msgs/Path                Header, PoseStamped[] poses (Header, then 8-aligned
                                 position xyz, orientation xyzw)

Wheel commands (:func:`encode_wheel_command`) are ``Float64MultiArray`` ``[tau_r, tau_l]``
whose single layout dimension ``{size 2, stride 2}`` is labelled
``stamp=<sec>.<nanosec> from=<sender>``: the stamp of the odometry state they answer and a
token of the node that sent them (the lockstep protocol of ``dpf_control.ros.simulator_node``).

``test/test_cdr.py`` checks every codec against rclpy's ``serialize_message`` and
``deserialize_message``.
"""

from __future__ import annotations

import math
import re
import struct
from collections.abc import Sequence
from typing import NamedTuple

HEADER_LE = b'\x00\x01\x00\x00'
"""Encapsulation header of little-endian plain CDR."""

_ORDER = {b'\x00\x01': '<', b'\x00\x00': '>'}
_U32 = {e: struct.Struct(e + 'I') for e in '<>'}
_STAMP = {e: struct.Struct(e + 'iI') for e in '<>'}
_POSE = {e: struct.Struct(e + '7d') for e in '<>'}
_TWIST = {e: struct.Struct(e + '6d') for e in '<>'}
_F64 = {e: struct.Struct(e + 'd') for e in '<>'}
_COVARIANCE = struct.Struct('<36d')
_CLOCK = struct.Struct('<4siI')
_ODOM_DOUBLES = 7 + 36 + 6 + 36


class CdrError(ValueError):
    """Bytes that are not a plain-CDR message of the expected type (short, bad header)."""


class OdometryFields(NamedTuple):
    """The numbers of a ``nav_msgs/Odometry`` that a planar controller reads."""

    sec: int
    nanosec: int
    x: float
    y: float
    z: float
    qx: float
    qy: float
    qz: float
    qw: float
    vx: float
    vy: float
    vz: float
    wx: float
    wy: float
    wz: float


def _align(offset: int, size: int) -> int:
    """``offset`` (counted from the start of the buffer) rounded up to alignment ``size``."""
    return 4 + (offset - 4 + size - 1) // size * size


def _order(data: bytes) -> str:
    order = _ORDER.get(bytes(data[:2]))
    if order is None or len(data) < 4:
        raise CdrError(f'not plain CDR: encapsulation header {bytes(data[:4]).hex()!r}')
    return order


def _skip_string(data: bytes, offset: int, order: str) -> int:
    """Offset after the string at (4-aligned) ``offset``."""
    offset = _align(offset, 4)
    (length,) = _U32[order].unpack_from(data, offset)
    end = offset + 4 + length
    if end > len(data):
        raise CdrError(f'string of {length} bytes runs past the end of {len(data)} bytes')
    return end


def _string(text: str) -> bytes:
    raw = text.encode('utf-8') + b'\x00'
    return struct.pack('<I', len(raw)) + raw


def _pad(buf: bytearray, size: int) -> None:
    buf.extend(bytes(_align(len(buf), size) - len(buf)))


# --- Odometry ------------------------------------------------------------------------------

def decode_odometry(data: bytes) -> OdometryFields:
    """Stamp, pose (position, orientation) and twist of a serialized ``nav_msgs/Odometry``.

    Raises:
        CdrError: The bytes are too short or not plain CDR.
    """
    order = _order(data)
    try:
        sec, nanosec = _STAMP[order].unpack_from(data, 4)
        offset = _skip_string(data, 12, order)          # header.frame_id
        offset = _align(_skip_string(data, offset, order), 8)  # child_frame_id
        if offset + 8 * _ODOM_DOUBLES > len(data):
            raise CdrError(f'truncated Odometry ({len(data)} bytes)')
        pose = _POSE[order].unpack_from(data, offset)
        twist = _TWIST[order].unpack_from(data, offset + 8 * (7 + 36))
    except struct.error as err:
        raise CdrError(f'truncated Odometry ({len(data)} bytes): {err}') from err
    return OdometryFields(sec, nanosec, *pose, *twist)


def decode_twist_variances(data: bytes) -> tuple[float, float]:
    """``(var v_x, var w_z)``: the forward-speed and yaw-rate variances of a serialized
    ``nav_msgs/Odometry``'s twist covariance (entries 0 and 35).

    Raises:
        CdrError: The bytes are too short or not plain CDR.
    """
    order = _order(data)
    try:
        offset = _skip_string(data, 12, order)
        offset = _align(_skip_string(data, offset, order), 8)
        if offset + 8 * _ODOM_DOUBLES > len(data):
            raise CdrError(f'truncated Odometry ({len(data)} bytes)')
        base = offset + 8 * (7 + 36 + 6)
        (var_v,) = _F64[order].unpack_from(data, base)
        (var_w,) = _F64[order].unpack_from(data, base + 8 * 35)
    except struct.error as err:
        raise CdrError(f'truncated Odometry ({len(data)} bytes): {err}') from err
    return var_v, var_w


class OdometryEncoder:
    """Serialises ``nav_msgs/Odometry`` with fixed frames; covariances kept between calls."""

    def __init__(self, frame_id: str, child_frame_id: str) -> None:
        buf = bytearray(HEADER_LE)
        buf.extend(bytes(8))  # stamp
        buf.extend(_string(frame_id))
        _pad(buf, 4)
        buf.extend(_string(child_frame_id))
        _pad(buf, 8)
        self._pose = len(buf)
        self._pose_covariance = self._pose + 8 * 7
        self._twist = self._pose_covariance + 8 * 36
        self._twist_covariance = self._twist + 8 * 6
        buf.extend(bytes(8 * _ODOM_DOUBLES))
        self._buf = buf

    def set_covariance(self, pose: Sequence[float], twist: Sequence[float]) -> None:
        """Row-major 6x6 covariances of pose and twist (36 values each)."""
        _COVARIANCE.pack_into(self._buf, self._pose_covariance, *pose)
        _COVARIANCE.pack_into(self._buf, self._twist_covariance, *twist)

    def encode(self, sec: int, nanosec: int, pose: Sequence[float], twist: Sequence[float]
               ) -> bytes:
        """The message with ``pose = (x, y, z, qx, qy, qz, qw)``, ``twist = (vx, vy, vz, wx,
        wy, wz)``."""
        buf = self._buf
        _STAMP['<'].pack_into(buf, 4, sec, nanosec)
        _POSE['<'].pack_into(buf, self._pose, *pose)
        _TWIST['<'].pack_into(buf, self._twist, *twist)
        return bytes(buf)


# --- JointState ----------------------------------------------------------------------------

class JointStateEncoder:
    """Serialises ``sensor_msgs/JointState`` for fixed joint names, empty ``frame_id``; each of
    position, velocity and effort has one value per joint."""

    def __init__(self, names: Sequence[str], frame_id: str = '') -> None:
        n = len(names)
        buf = bytearray(HEADER_LE)
        buf.extend(bytes(8))  # stamp
        buf.extend(_string(frame_id))
        _pad(buf, 4)
        buf.extend(struct.pack('<I', n))
        for name in names:
            _pad(buf, 4)
            buf.extend(_string(name))
        self._arrays = []
        for _ in range(3):
            _pad(buf, 4)
            buf.extend(struct.pack('<I', n))
            if n:
                _pad(buf, 8)
            self._arrays.append(len(buf))
            buf.extend(bytes(8 * n))
        self._doubles = struct.Struct(f'<{n}d')
        self._buf = buf

    def encode(self, sec: int, nanosec: int, position: Sequence[float],
               velocity: Sequence[float], effort: Sequence[float]) -> bytes:
        buf, pack = self._buf, self._doubles.pack_into
        _STAMP['<'].pack_into(buf, 4, sec, nanosec)
        for offset, values in zip(self._arrays, (position, velocity, effort), strict=True):
            pack(buf, offset, *values)
        return bytes(buf)


class JointStateFields(NamedTuple):
    """The stamp and arrays of a ``sensor_msgs/JointState``."""

    sec: int
    nanosec: int
    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


def decode_joint_state(data: bytes) -> JointStateFields:
    """Stamp, joint names, positions, velocities and efforts of a ``sensor_msgs/JointState``.

    Raises:
        CdrError: The bytes are too short or not plain CDR.
    """
    order = _order(data)
    u32 = _U32[order]
    try:
        sec, nanosec = _STAMP[order].unpack_from(data, 4)
        offset = _skip_string(data, 12, order)  # header.frame_id
        offset = _align(offset, 4)
        (count,) = u32.unpack_from(data, offset)
        offset += 4
        names = []
        for _ in range(count):
            start = _align(offset, 4)
            offset = _skip_string(data, start, order)
            names.append(bytes(data[start + 4:offset - 1]).decode('utf-8', 'replace'))
        arrays = []
        for _ in range(3):
            offset = _align(offset, 4)
            (n,) = u32.unpack_from(data, offset)
            offset = _align(offset + 4, 8) if n else offset + 4
            if offset + 8 * n > len(data):
                raise CdrError(f'JointState array of {n} values in {len(data)} bytes')
            arrays.append(struct.unpack_from(f'{order}{n}d', data, offset))
            offset += 8 * n
    except struct.error as err:
        raise CdrError(f'truncated JointState ({len(data)} bytes): {err}') from err
    return JointStateFields(sec, nanosec, tuple(names), *arrays)


# --- Clock ---------------------------------------------------------------------------------

def encode_clock(sec: int, nanosec: int) -> bytes:
    """A serialized ``rosgraph_msgs/Clock``."""
    return _CLOCK.pack(HEADER_LE, sec, nanosec)


def decode_clock(data: bytes) -> tuple[int, int]:
    """``(sec, nanosec)`` of a serialized ``rosgraph_msgs/Clock`` (or any stamp at its start)."""
    order = _order(data)
    try:
        sec, nanosec = _STAMP[order].unpack_from(data, 4)
    except struct.error as err:
        raise CdrError(f'truncated Clock ({len(data)} bytes): {err}') from err
    return sec, nanosec


# --- Float64MultiArray ---------------------------------------------------------------------

_ARRAY_HEAD = struct.Struct('<4sIII')  # header, dim count 0, data_offset 0, data count
_ARRAY2 = struct.Struct('<4sIII4x2d')


def encode_float64_array(values: Sequence[float]) -> bytes:
    """A serialized ``std_msgs/Float64MultiArray`` with an empty layout and ``data = values``."""
    n = len(values)
    if n == 2:  # the wheel torques
        return _ARRAY2.pack(HEADER_LE, 0, 0, 2, values[0], values[1])
    head = _ARRAY_HEAD.pack(HEADER_LE, 0, 0, n)
    if not n:
        return head
    return head + bytes(4) + struct.pack(f'<{n}d', *values)


def decode_float64_array(data: bytes) -> tuple[float, ...]:
    """``data`` of a serialized ``std_msgs/Float64MultiArray`` (the layout is skipped).

    Raises:
        CdrError: The bytes are too short or not plain CDR.
    """
    return _decode_array(data)[0]


def _decode_array(data: bytes) -> tuple[tuple[float, ...], str | None]:
    """``data`` and the label of the first layout dimension (``None`` without dimensions)."""
    order = _order(data)
    u32 = _U32[order]
    label = None
    try:
        if data[4:8] == b'\x00\x00\x00\x00' and len(data) >= 16:  # no dimensions
            offset = 12
        else:
            (dims,) = u32.unpack_from(data, 4)
            offset = 8
            for i in range(dims):
                end = _skip_string(data, offset, order)
                if i == 0:
                    start = _align(offset, 4) + 4
                    label = bytes(data[start:max(start, end - 1)]).decode('utf-8', 'replace')
                offset = _align(end, 4) + 8  # label, size, stride
                if offset > len(data):
                    raise CdrError(f'truncated Float64MultiArray ({len(data)} bytes)')
            offset = _align(offset, 4) + 4  # data_offset
        (count,) = u32.unpack_from(data, offset)
        offset = _align(offset + 4, 8)
        if offset + 8 * count > len(data):
            raise CdrError(f'Float64MultiArray of {count} values in {len(data)} bytes')
        return struct.unpack_from(f'{order}{count}d', data, offset), label
    except struct.error as err:
        raise CdrError(f'truncated Float64MultiArray ({len(data)} bytes): {err}') from err


# --- wheel commands: [tau_right, tau_left] stamped with the state they answer ---------------

_STAMP_LABEL = re.compile(r'stamp=(-?\d{1,10})\.(\d{9})(?: from=([!-~]{1,64}))?')


class WheelCommand(NamedTuple):
    """A decoded wheel-torque command (see :func:`encode_wheel_command`)."""

    data: tuple[float, ...]
    stamp: tuple[int, int] | None   # (sec, nanosec) of the state answered; None: unstamped
    sender: str | None              # the commanding node's token; None if not given


def stamp_label(sec: int, nanosec: int, sender: str | None = None) -> str:
    """The layout label that stamps a command: ``stamp=<sec>.<nanosec, 9 digits>`` and, if
    given, `` from=<sender>`` (printable ASCII without spaces, at most 64 characters)."""
    label = f'stamp={sec}.{nanosec:09d}'
    return label if sender is None else f'{label} from={sender}'


def parse_stamp_label(label: str | None) -> tuple[tuple[int, int] | None, str | None]:
    """``(stamp, sender)`` of a :func:`stamp_label`; ``(None, None)`` for any other label."""
    if label is None:
        return None, None
    match = _STAMP_LABEL.fullmatch(label)
    if match is None:
        return None, None
    sec, nanosec, sender = int(match[1]), int(match[2]), match[3]
    if not -2**31 <= sec < 2**31:
        return None, None
    return (sec, nanosec), sender


def encode_wheel_command(tau_r: float, tau_l: float, sec: int, nanosec: int,
                         sender: str | None = None) -> bytes:
    """A ``std_msgs/Float64MultiArray`` ``[tau_r, tau_l]`` answering the state stamped
    ``(sec, nanosec)``.

    The stamp travels in the layout: one dimension ``{label: stamp_label(...), size: 2,
    stride: 2}`` (a correct description of the 2-vector, so plain ``[tau_r, tau_l]``
    readers such as ros2_control's JointGroupEffortController are unaffected);
    ``data_offset`` stays 0.
    """
    suffix = b'' if sender is None else b' from=' + sender.encode('ascii')
    return _pack_command(b'stamp=%d.%09d%s\x00' % (sec, nanosec, suffix), tau_r, tau_l)


_COMMAND_STRUCTS: dict[int, struct.Struct] = {}


def _pack_command(label: bytes, tau_r: float, tau_l: float) -> bytes:
    """Header, one dimension labelled ``label`` (NUL included), size/stride 2, no offset, 2
    doubles; one ``struct`` per label length."""
    n = len(label)
    packer = _COMMAND_STRUCTS.get(n)
    if packer is None:
        after_label = _align(4 + 8 + n, 4) - 4
        pad1 = after_label - (8 + n)
        pad2 = _align(4 + after_label + 16, 8) - 4 - (after_label + 16)
        packer = _COMMAND_STRUCTS[n] = struct.Struct(f'<4sII{n}s{pad1}xIIII{pad2}x2d')
    return packer.pack(HEADER_LE, 1, n, label, 2, 2, 0, 2, tau_r, tau_l)


def decode_wheel_command(data: bytes) -> WheelCommand:
    """``data`` of a serialized ``Float64MultiArray`` and the stamp in its first dimension's
    label (:func:`stamp_label`); ``stamp`` is ``None`` when there is none.

    Raises:
        CdrError: The bytes are too short or not plain CDR.
    """
    if data[:4] == HEADER_LE and data[4:8] == b'\x01\x00\x00\x00':  # the usual: 1 dimension
        fast = _decode_stamped(data)
        if fast is not None:
            return fast
    values, label = _decode_array(data)
    stamp, sender = parse_stamp_label(label)
    return WheelCommand(values, stamp, sender)


_SIZES_AND_COUNT = struct.Struct('<IIII')
_TWO = struct.Struct('<2d')


def _decode_stamped(data: bytes) -> WheelCommand | None:
    """Little-endian, one dimension with a stamp label, 2 values (what ``dpf_controller``
    sends), parsed without the general decoder; ``None`` for anything else."""
    try:
        (n,) = _U32['<'].unpack_from(data, 8)
        label = data[12:11 + n]
        if label[:6] != b'stamp=' or data[11 + n:12 + n] != b'\x00':
            return None
        head, has_sender, sender = label[6:].partition(b' from=')
        sec_text, _, nanosec_text = head.partition(b'.')
        digits = sec_text[1:] if sec_text[:1] == b'-' else sec_text
        if not (len(nanosec_text) == 9 and nanosec_text.isdigit() and 0 < len(digits) <= 10
                and digits.isdigit()):
            return None
        name = None
        if has_sender:
            name = sender.decode('ascii', 'replace')
            if not (0 < len(name) <= 64 and name.isprintable() and ' ' not in name
                    and name.isascii()):
                return None
        offset = _align(12 + n, 4)
        if _SIZES_AND_COUNT.unpack_from(data, offset)[3] != 2:
            return None
        values = _TWO.unpack_from(data, _align(offset + 16, 8))
    except struct.error:
        return None
    sec = int(sec_text)
    if not -2**31 <= sec < 2**31:
        return None
    return WheelCommand(values, (sec, int(nanosec_text)), name)
# --- Path ----------------------------------------------------------------------------------

class PathFields(NamedTuple):
    """What a controller reads of a ``nav_msgs/Path``: frames, positions, orientations."""

    frame_id: str
    pose_frames: dict[str, int]
    """Each distinct ``frame_id`` of the poses, with the index of its first pose."""
    poses: list[tuple[float, ...]]
    """Per pose ``(x, y, z, qx, qy, qz, qw)``."""


_PATH_RECORD_MIN = 8 + 4 + 1 + 56   # stamp, string length, NUL, 7 doubles (no padding)


def decode_path(data: bytes) -> PathFields:
    """Header frame, pose frames and poses of a serialized ``nav_msgs/Path``.

    Layout: ``Header``, then ``uint32`` count and per ``PoseStamped``: ``Header`` (Time, string
    frame_id), 8-aligned ``pose`` (position xyz, orientation xyzw).

    Raises:
        CdrError: The bytes are truncated, not plain CDR, or the pose count does not fit.
    """
    order = _order(data)
    u32, stamp_size, pose = _U32[order], _STAMP[order].size, _POSE[order]
    size = len(data)
    try:
        offset = _skip_string(data, 4 + stamp_size, order)
        frame_id = _text(data, 4 + stamp_size, order)
        offset = _align(offset, 4)
        (count,) = u32.unpack_from(data, offset)
        offset += 4
        if count * _PATH_RECORD_MIN > size - offset:
            raise CdrError(f'Path of {count} poses cannot fit in {size} bytes')
        frames: dict[str, int] = {}
        poses: list[tuple[float, ...]] = []
        last_raw = b''
        for i in range(count):
            start = _align(offset, 4) + stamp_size
            (length,) = u32.unpack_from(data, start)
            end = start + 4 + length
            if end > size:
                raise CdrError(f'pose {i}: string runs past the end of {size} bytes')
            raw = data[start + 4:end]
            if raw != last_raw:
                last_raw = raw
                frames.setdefault(raw.rstrip(b'\x00').decode('utf-8', 'replace'), i)
            offset = _align(end, 8)
            poses.append(pose.unpack_from(data, offset))
            offset += pose.size
    except struct.error as err:
        raise CdrError(f'truncated Path ({size} bytes): {err}') from err
    return PathFields(frame_id, frames, poses)


def _text(data: bytes, offset: int, order: str) -> str:
    offset = _align(offset, 4)
    (length,) = _U32[order].unpack_from(data, offset)
    return bytes(data[offset + 4:offset + 4 + length]).rstrip(b'\x00').decode('utf-8', 'replace')


def encode_path(frame_id: str, poses: Sequence[Sequence[float]], sec: int = 0,
                nanosec: int = 0) -> bytes:
    """A serialized ``nav_msgs/Path`` of planar poses ``(x, y, yaw)``: every pose stamped as
    the header and in ``frame_id``, orientation ``(0, 0, sin(yaw/2), cos(yaw/2))``."""
    buf = bytearray(HEADER_LE)
    buf += struct.pack('<iI', sec, nanosec) + _string(frame_id)
    _pad(buf, 4)
    buf += struct.pack('<I', len(poses))
    head = struct.pack('<iI', sec, nanosec) + _string(frame_id)
    pose = struct.Struct('<7d')
    for x, y, yaw in poses:
        _pad(buf, 4)
        buf += head
        _pad(buf, 8)
        buf += pose.pack(x, y, 0.0, 0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))
    return bytes(buf)
