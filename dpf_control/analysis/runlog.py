"""One recorded run read from a rosbag2 bag into numpy arrays (:class:`RunLog`).

The bag is a rosbag2 directory (``metadata.yaml`` and MCAP or sqlite3 storage), recorded by
``dpf_record`` or by other tools (``ros2 bag record``); messages are decoded with the
definitions stored in the bag, else those of ROS 2 Jazzy (via :mod:`dpf_control.bags.reader`). The
bag is opened once. ``odom``, ``wheel_torques`` and ``joint_states``, most of a run's
messages, are read with the package's own CDR decoders (:mod:`dpf_control.bags.cdr`) when the bag
stores the standard definition of their type (the same numbers as rosbags' typed decoding,
which the tests check, at a fraction of the time); other topics, or a non-standard definition, are
deserialised by rosbags from the definitions in the bag. A damaged bag raises
:class:`RunLogError` naming it.

Namespace: the topics are read under one namespace (``/r1/odom``, ``/r1/path``, ...;
``namespace=``, ``dpf_eval --namespace``); by default the one namespace in which the bag has
an ``odom`` topic of type ``nav_msgs/Odometry`` (``/`` for ``/odom``). A bag with robots in
several namespaces needs the namespace named (the error lists those found). Names below are
given without a namespace.

What is read, and how the topics are put on one time base (``n`` = /odom samples):

``/odom`` (required, ``nav_msgs/Odometry``)
    base_link pose ``(x, y, yaw)`` and ``twist.linear.x``, ``twist.angular.z``. **Time base**:
    the header stamps (simulated time, which starts at 0), unless all stamps are zero or they
    decrease; then the bag's log (receive) times. A message whose time is not later than the
    previous kept one (the simulator re-sends a waiting state with the same stamp) is dropped.
``/path`` (required unless a path is given, ``nav_msgs/Path``)
    The evaluated path is the **last** ``/path`` message of the bag, converted as the
    controller does (:func:`~dpf_control.core.paths.path.from_poses`). The run starts at the first
    ``/odom`` message recorded after the first message of the final streak of identical
    ``/path`` messages: samples before it belonged to an earlier path (or to the robot waiting
    for one). A path published once, transient-local, and recorded once is the common case:
    then every ``/odom`` recorded after it is used. With a path given by the caller, no sample
    is dropped.
``/wheel_torques`` (``std_msgs/Float64MultiArray`` ``[tau_r, tau_l]``)
    In bag order: the torque of sample ``k`` (held over ``[t_k, t_{k+1})``) is the last command
    recorded after ``/odom`` ``k`` and before ``/odom`` ``k + 1`` (the controller answers each
    odometry once); without one the previous torque is held, and zero before the first.
    If the topic is absent: ``/joint_states`` effort, which the simulator stamps at the end of
    the period it was applied over, so sample ``k`` takes the first joint state stamped after
    ``t_k``. Neither: ``nan``.
``/joint_states`` (``sensor_msgs/JointState``, optional)
    Wheel rates ``[right, left]`` (by joint name when the names say ``right``/``left``, else
    in message order): the last joint state stamped at or before ``t_k``.
``/desired_speed`` (``std_msgs/Float64``, optional)
    A step function in bag order: sample ``k`` takes the last message recorded before
    ``/odom`` ``k``; before the first message (or without any) the ``speed`` fallback, else
    ``nan``.
``/dpf_controller/state`` (``std_msgs/Float64MultiArray``, optional)
    The controller's numbers, named by the layout (:mod:`dpf_control.bags.controller_state`), as
    arrays on their ``t`` (:class:`ControllerStateLog`). Older bags, with the state as
    ``diagnostic_msgs/DiagnosticArray`` string key-values, are read too.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from dpf_control.analysis.metrics import RunMetrics, RunSeries, Tolerances, run_series, summarize
from dpf_control.bags import controller_state
from dpf_control.bags import topics as tp
from dpf_control.bags.cdr import (
    CdrError,
    decode_float64_array,
    decode_joint_state,
    decode_odometry,
)
from dpf_control.bags.errors import BagError
from dpf_control.bags.reader import BagReader, BagTopic
from dpf_control.bags.topics import (
    CONTROLLER_STATE,
    DESIRED_SPEED,
    JOINT_STATES,
    ODOM,
    PATH,
    WHEEL_TORQUES,
)
from dpf_control.core.errors import PathError
from dpf_control.core.paths.geometry import yaw_from_quaternion
from dpf_control.core.paths.path import GeometricPath, from_poses
from dpf_sim.params import RobotParams

__all__ = ['ControllerStateLog', 'RunLog', 'RunLogError', 'read_run']

_DEFAULT_ROBOT = RobotParams()
_TOPICS = (ODOM, PATH, WHEEL_TORQUES, JOINT_STATES, DESIRED_SPEED, CONTROLLER_STATE)


class RunLogError(ValueError):
    """A bag cannot be read as a run: unreadable, a required topic missing, a bad path."""


@dataclass(frozen=True, eq=False)
class ControllerStateLog:
    """The controller node's ``~/state`` messages (decimated), on their stamps ``t``.

    ``values`` holds every numeric field by name (:mod:`dpf_control.bags.controller_state`;
    NaN where a message lacks one); the attributes are the common ones."""

    t: np.ndarray
    mode: tuple[str, ...]
    regime: tuple[str, ...]
    segment: np.ndarray
    h1: np.ndarray
    h1_dot: np.ndarray
    speed_error: np.ndarray
    det_phi: np.ndarray
    saturated: np.ndarray
    finished: np.ndarray
    values: dict[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.t)


@dataclass(frozen=True, eq=False)
class RunLog:
    """A run as arrays on the /odom time base (see the module docstring).

    Produced by :func:`read_run` from a bag (``dpf_eval``, ``dpf_run``, ``make demo``); read by
    the evaluation through :meth:`series` and :meth:`metrics`. It holds what a bag holds: the
    measured odometry, the torques held over each sample, the desired speed as published, the
    path as published, the measured wheel rates if recorded, the controller's decimated
    ``~/state`` (:class:`ControllerStateLog`), and where each came from (``*_source``, dropped
    samples). A simulation's true plant states and per-step controller internals are in
    :class:`dpf_control.core.loop.closed_loop.Trace` instead; both become a
    :class:`dpf_control.analysis.metrics.RunSeries` for the metrics.
    """

    name: str
    source: str
    """The bag directory."""
    t: np.ndarray
    """Time (s): odom header stamps or log times, see ``time_source``."""
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    v: np.ndarray
    w: np.ndarray
    tau: np.ndarray
    """``(n, 2)`` torques ``[right, left]`` held over each sample's period."""
    desired_speed: np.ndarray
    path: GeometricPath
    wheel_rates: np.ndarray | None
    """``(n, 2)`` measured wheel rates from /joint_states, or None."""
    state: ControllerStateLog | None
    time_source: str
    """``'header'`` (odom stamps) or ``'log'`` (bag receive times)."""
    torque_source: str
    """``'/wheel_torques'``, ``'/joint_states'`` or ``'none'``."""
    path_source: str
    """``'/path'`` or ``'given'``."""
    path_messages: int
    """Number of /path messages in the bag."""
    dropped_samples: int
    """/odom messages not used: repeated stamps, or recorded before the evaluated path."""

    def __len__(self) -> int:
        return len(self.t)

    def series(self, *, b: float = _DEFAULT_ROBOT.b, r: float = _DEFAULT_ROBOT.r,
               d: float = _DEFAULT_ROBOT.d, L: float = 0.0) -> RunSeries:
        """:func:`~dpf_control.analysis.metrics.run_series` of this run."""
        return run_series(self.t, self.x, self.y, self.yaw, self.v, self.w, self.tau,
                          self.desired_speed, self.path, wheel_rates=self.wheel_rates,
                          b=b, r=r, d=d, L=L)

    def metrics(self, *, b: float = _DEFAULT_ROBOT.b, r: float = _DEFAULT_ROBOT.r,
                d: float = _DEFAULT_ROBOT.d, L: float = 0.0,
                tolerances: Tolerances | None = None) -> RunMetrics:
        """:class:`~dpf_control.analysis.metrics.RunMetrics` of this run (``det Phi`` from the
        state)."""
        det = self.state.det_phi if self.state is not None else None
        return summarize(self.series(b=b, r=r, d=d, L=L), det_phi=det, tolerances=tolerances)


# --- reading ---------------------------------------------------------------------------------

def _yaw(q: Any) -> float:
    """Yaw of a geometry_msgs Quaternion; NaN for a zero or non-finite one (no orientation)."""
    return _yaw_of(q.x, q.y, q.z, q.w)


def _yaw_of(qx: float, qy: float, qz: float, qw: float) -> float:
    try:
        return yaw_from_quaternion(qx, qy, qz, qw)
    except ValueError:
        return math.nan


def _stamp_ns(header: Any) -> int:
    stamp = header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _path_poses(msg: Any) -> np.ndarray:
    poses = msg.poses
    return np.array([(p.pose.position.x, p.pose.position.y, _yaw(p.pose.orientation))
                     for p in poses], dtype=float).reshape(-1, 3)


def _wheel_order(names: Sequence[str]) -> tuple[int, int]:
    lower = [n.lower() for n in names]
    right = [i for i, n in enumerate(lower) if 'right' in n]
    left = [i for i, n in enumerate(lower) if 'left' in n]
    if len(right) == 1 and len(left) == 1:
        return right[0], left[0]
    return 0, 1


def _float_or_nan(text: str) -> float:
    """A state value as recorded; NaN where it is not a number (a lenient read, no check)."""
    try:
        return float(text)
    except ValueError:
        return math.nan


def _state_log(rows: list[tuple[int, dict[str, str]]]) -> ControllerStateLog:
    def col(key: str) -> np.ndarray:
        return np.array([_float_or_nan(values.get(key, 'nan')) for _, values in rows])

    def flag(key: str) -> np.ndarray:
        return np.array([values.get(key, '').lower() == 'true' for _, values in rows])

    segment = col('segment')
    return ControllerStateLog(
        t=np.array([t for t, _ in rows], dtype=float) * 1e-9,
        mode=tuple(values.get('mode', '') for _, values in rows),
        regime=tuple(values.get('regime', '') for _, values in rows),
        segment=np.where(np.isfinite(segment), segment, -1).astype(int),
        h1=col('h1'), h1_dot=col('h1_dot'), speed_error=col('speed_error'),
        det_phi=col('det_phi'), saturated=flag('saturated'), finished=flag('finished'))


def _numeric_state_log(rows: list[dict[str, float]]) -> ControllerStateLog:
    """The log of numeric ``~/state`` messages (:mod:`dpf_control.bags.controller_state`)."""
    names = list(dict.fromkeys(k for row in rows for k in row))
    values = {k: np.array([row.get(k, math.nan) for row in rows]) for k in names}
    nan = np.full(len(rows), math.nan)

    def col(key: str) -> np.ndarray:
        return values.get(key, nan)

    segment = col('segment')
    return ControllerStateLog(
        t=col('t'),
        mode=tuple(controller_state.name_of(v, controller_state.MODES) for v in col('mode')),
        regime=tuple(controller_state.name_of(v, controller_state.REGIMES)
                     for v in col('regime')),
        segment=np.where(np.isfinite(segment), segment, -1).astype(int),
        h1=col('h1'), h1_dot=col('h1_dot'), speed_error=col('speed_error'),
        det_phi=col('det_phi'), saturated=col('saturated') == 1.0,
        finished=col('finished') == 1.0, values=values)


@dataclass
class _Raw:
    """Messages in bag order; ``pos`` is the position in the merged stream."""

    odom: list[tuple[int, int, int, tuple[float, ...]]]  # pos, log, stamp, (x, y, yaw, v, w)
    paths: list[tuple[int, np.ndarray]]                   # pos, poses
    torques: list[tuple[int, tuple[float, float]]]        # pos, (r, l)
    joints: list[tuple[int, int, tuple[float, ...], tuple[float, ...]]]  # log, stamp, vel, eff
    speeds: list[tuple[int, float]]                       # pos, value
    states: list[tuple[int, dict[str, str]]]              # stamp, key-values (old bags)
    numeric_states: list[dict[str, float]] = field(default_factory=list)   # field -> value


def bag_namespaces(topics: dict[str, BagTopic]) -> list[str]:
    """The namespaces in which ``topics`` have an ``odom`` of type ``nav_msgs/Odometry``."""
    found = (tp.namespace_of(name, ODOM) for name, topic in topics.items()
             if topic.msgtype == ODOM.msgtype)
    return sorted(ns for ns in found if ns is not None)


def _names(bag: FsPath, topics: dict[str, BagTopic], namespace: str | None) -> dict[str, str]:
    """Spec name -> the bag's topic name, in ``namespace`` (default: the bag's one)."""
    if namespace is None:
        found = bag_namespaces(topics)
        if len(found) > 1:
            raise RunLogError(f'{bag}: robots in several namespaces ({", ".join(found)}); '
                              'choose one with --namespace')
        namespace = found[0] if found else '/'
    names = {spec.name: tp.resolve(spec.name, namespace) for spec in _TOPICS}
    return names


def _check_topics(bag: FsPath, topics: dict[str, BagTopic], need_path: bool,
                  names: dict[str, str]) -> set[str]:
    """The spec names of the usable topics (``names`` maps them to the bag's names)."""
    present = {name: topic for name, topic in topics.items() if topic.message_count}
    listing = ', '.join(f'{n} ({t.msgtype})' for n, t in sorted(present.items())) or 'none'
    required = [ODOM] + ([PATH] if need_path else [])
    missing = [spec for spec in required if names[spec.name] not in present]
    if missing:
        what = ' and '.join(f'{names[s.name]} ({s.msgtype})' for s in missing)
        hint = ' (or give the path with --path-spec)' if PATH in missing else ''
        raise RunLogError(f'{bag}: no {what} messages in the bag{hint}; '
                          f'topics with messages: {listing}')
    usable = set()
    for spec in _TOPICS:
        topic = present.get(names[spec.name])
        if topic is None:
            continue
        if topic.msgtype != spec.msgtype and not (
                spec is CONTROLLER_STATE and topic.msgtype == tp.LEGACY_CONTROLLER_STATE_TYPE):
            if spec in required:
                raise RunLogError(f'{bag}: {names[spec.name]} is {topic.msgtype}, '
                                  f'expected {spec.msgtype}')
            continue
        usable.add(spec.name)
    return usable


def _fast_odom(data: bytes) -> tuple[int, tuple[float, ...]]:
    f = decode_odometry(data)
    yaw = _yaw_of(f.qx, f.qy, f.qz, f.qw)   # exactly as the typed path reads it
    return f.sec * 1_000_000_000 + f.nanosec, (f.x, f.y, yaw, f.vx, f.wz)


def _typed_odom(msg: Any) -> tuple[int, tuple[float, ...]]:
    pose, twist = msg.pose.pose, msg.twist.twist
    return _stamp_ns(msg.header), (
        float(pose.position.x), float(pose.position.y), _yaw(pose.orientation),
        float(twist.linear.x), float(twist.angular.z))


def _read_raw(bag: FsPath, need_path: bool, skip_path: bool, *, fast: bool = True,
              namespace: str | None = None) -> tuple[_Raw, set[str], dict[str, str]]:
    """Open the bag once: check its topics, then read them in bag order.

    ``fast``: decode standard /odom and /wheel_torques with :mod:`dpf_control.bags.cdr` (False:
    rosbags' typed decoding for every topic, the reference the tests compare with).
    """
    raw = _Raw([], [], [], [], [], [])
    try:
        with BagReader(bag) as reader:
            names = _names(bag, reader.topics, namespace)
            usable = _check_topics(bag, reader.topics, need_path, names)
            if skip_path:
                usable.discard(PATH.name)
            fast_odom = fast and ODOM.name in usable and reader.is_standard(names[ODOM.name])
            fast_torque = (fast and WHEEL_TORQUES.name in usable
                           and reader.is_standard(names[WHEEL_TORQUES.name]))
            fast_joints = (fast and JOINT_STATES.name in usable
                           and reader.is_standard(names[JOINT_STATES.name]))
            deserialize = reader.deserialize
            spec_of = {names[n]: n for n in usable}     # the bag's name -> the spec's
            for pos, item in enumerate(reader.messages(set(spec_of))):
                topic, log, data = spec_of[item.topic], item.timestamp, item.data
                if topic == ODOM.name:
                    stamp, pose_twist = (_fast_odom(data) if fast_odom
                                         else _typed_odom(deserialize(data, item.msgtype)))
                    raw.odom.append((pos, log, stamp, pose_twist))
                    continue
                if topic == WHEEL_TORQUES.name:
                    torque = (decode_float64_array(data) if fast_torque else
                              [float(v) for v in deserialize(data, item.msgtype).data])
                    if len(torque) == 2:
                        raw.torques.append((pos, (torque[0], torque[1])))
                    continue
                if topic == JOINT_STATES.name:
                    if fast_joints:
                        js = decode_joint_state(data)
                        joint_names, vel, eff = list(js.name), list(js.velocity), list(js.effort)
                        stamp = js.sec * 1_000_000_000 + js.nanosec
                    else:
                        msg = deserialize(data, item.msgtype)
                        joint_names = list(msg.name)
                        vel, eff = list(msg.velocity), list(msg.effort)
                        stamp = _stamp_ns(msg.header)
                    i, j = _wheel_order(list(joint_names))
                    raw.joints.append((
                        log, stamp,
                        (float(vel[i]), float(vel[j])) if len(vel) > max(i, j) else (),
                        (float(eff[i]), float(eff[j])) if len(eff) > max(i, j) else ()))
                    continue
                msg = deserialize(data, item.msgtype)
                if topic == PATH.name:
                    raw.paths.append((pos, _path_poses(msg)))
                elif topic == DESIRED_SPEED.name:
                    raw.speeds.append((pos, float(msg.data)))
                elif topic == CONTROLLER_STATE.name and item.msgtype == CONTROLLER_STATE.msgtype:
                    dims = msg.layout.dim
                    with contextlib.suppress(ValueError):   # not a state message: ignored
                        raw.numeric_states.append(controller_state.decode(
                            dims[0].label if dims else '', msg.data))
                elif topic == CONTROLLER_STATE.name:
                    for status in msg.status:
                        status_values = {kv.key: kv.value for kv in status.values}
                        if 'det_phi' in status_values or 'regime' in status_values:
                            raw.states.append((_stamp_ns(msg.header), status_values))
                            break
    except BagError as err:
        raise RunLogError(str(err)) from err
    except CdrError as err:
        raise RunLogError(f'{bag} is damaged: a message does not decode ({err})') from err
    return raw, usable, names


def _evaluated_path(raw: _Raw, fit_tolerance: float, bag: FsPath) -> tuple[GeometricPath, int]:
    """The last /path and the stream position from which the run counts."""
    last = raw.paths[-1][1]
    first = len(raw.paths) - 1
    while first > 0 and np.array_equal(raw.paths[first - 1][1], last):
        first -= 1
    try:
        path = from_poses(last, fit_tolerance=fit_tolerance)
    except PathError as err:
        raise RunLogError(f'{bag}: the last /path message ({len(last)} poses) is not a '
                          f'usable path: {err}') from err
    return path, raw.paths[first][0]


def _after(query: np.ndarray, times: np.ndarray, values: np.ndarray) -> np.ndarray:
    """For each query, the value of the first time strictly after it (the last one if none)."""
    idx = np.minimum(np.searchsorted(times, query, side='right'), len(times) - 1)
    return values[idx]


def _at_or_before(query: np.ndarray, times: np.ndarray, values: np.ndarray) -> np.ndarray:
    """For each query, the value of the last time at or before it (nan before the first)."""
    idx = np.searchsorted(times, query, side='right') - 1
    out = values[np.maximum(idx, 0)].astype(float)
    out[idx < 0] = np.nan
    return out


def read_run(
    bag: str | os.PathLike[str],
    *,
    path: GeometricPath | None = None,
    speed: float | None = None,
    name: str | None = None,
    fit_tolerance: float = 0.01,
    fast: bool = True,
    namespace: str | None = None,
) -> RunLog:
    """Read the run recorded in ``bag`` (rules in the module docstring).

    Args:
        bag: The bag directory.
        path: The desired path; replaces the bag's /path (which is then not required).
        speed: Desired speed (m/s) before the first /desired_speed message, or throughout if
            there is none.
        name: The run's name, default the bag directory's name.
        fit_tolerance: For dense /path messages, as the controller's ``fit_tolerance``.
        fast: Decode standard /odom and /wheel_torques with the package's decoders (False:
            rosbags' typed decoding throughout; the same result).
        namespace: The robot's namespace (``/r1``); default: the bag's only one.

    Raises:
        RunLogError: Not a readable bag, /odom (or /path) missing, or an unusable path.
    """
    bag_dir = FsPath(bag)
    raw, _, names = _read_raw(bag_dir, need_path=path is None, skip_path=path is not None,
                              fast=fast, namespace=namespace)
    if not raw.odom:
        raise RunLogError(f'{bag_dir}: no {names[ODOM.name]} messages could be read')

    start_pos = -1
    path_source = 'given'
    if path is None:
        path, start_pos = _evaluated_path(raw, fit_tolerance, bag_dir)
        path_source = names[PATH.name]

    stamps = np.array([o[2] for o in raw.odom], dtype=np.int64)
    use_header = bool(np.any(stamps != 0) and np.all(np.diff(stamps) >= 0))
    times = stamps if use_header else np.array([o[1] for o in raw.odom], dtype=np.int64)
    keep: list[int] = []
    for k, (pos, _, _, _) in enumerate(raw.odom):
        if pos < start_pos or (keep and times[k] <= times[keep[-1]]):
            continue
        keep.append(k)
    if not keep:
        raise RunLogError(f'{bag_dir}: no {names[ODOM.name]} messages after the last '
                          f'{names[PATH.name]} message')
    odom = [raw.odom[k] for k in keep]
    n = len(odom)
    t_ns = times[keep]
    values = np.array([o[3] for o in odom], dtype=float).reshape(n, 5)
    odom_pos = np.array([o[0] for o in odom], dtype=np.int64)
    # interval of sample k in bag order: [odom_pos[k], next_pos[k]); every later odom message,
    # also a dropped repeat, belongs to it
    next_pos = np.append(odom_pos[1:], np.iinfo(np.int64).max)

    torque_source = 'none'
    tau = np.full((n, 2), np.nan)
    if raw.torques:
        torque_source = names[WHEEL_TORQUES.name]
        cmd_pos = np.array([p for p, _ in raw.torques], dtype=np.int64)
        cmds = np.array([c for _, c in raw.torques], dtype=float)
        idx = np.searchsorted(cmd_pos, next_pos, side='left') - 1  # last command before k+1
        tau = np.where(idx[:, None] >= 0, cmds[np.maximum(idx, 0)], 0.0)
    joint_time = None
    if raw.joints:
        joint_time = np.array([j[1] if use_header else j[0] for j in raw.joints], dtype=np.int64)
        order = np.argsort(joint_time, kind='stable')
        joint_time = joint_time[order]
        joints = [raw.joints[i] for i in order]
    if torque_source == 'none' and joint_time is not None:
        eff = [(i, j[3]) for i, j in enumerate(joints) if len(j[3]) == 2]
        if eff:
            torque_source = names[JOINT_STATES.name]
            tau = _after(t_ns, joint_time[[i for i, _ in eff]],
                         np.array([e for _, e in eff], dtype=float))
    wheel_rates = None
    if joint_time is not None:
        vel = [(i, j[2]) for i, j in enumerate(joints) if len(j[2]) == 2]
        if vel:
            wheel_rates = _at_or_before(t_ns, joint_time[[i for i, _ in vel]],
                                        np.array([v for _, v in vel], dtype=float))

    fallback = math.nan if speed is None else float(speed)
    desired = np.full(n, fallback)
    if raw.speeds:
        sp_pos = np.array([p for p, _ in raw.speeds], dtype=np.int64)
        sp_val = np.array([s for _, s in raw.speeds], dtype=float)
        idx = np.searchsorted(sp_pos, odom_pos, side='left') - 1  # last message before k
        desired = np.where(idx >= 0, sp_val[np.maximum(idx, 0)], fallback)

    return RunLog(
        name=name if name is not None else (bag_dir.resolve().name or str(bag_dir)),
        source=str(bag_dir),
        t=t_ns.astype(float) * 1e-9,
        x=values[:, 0], y=values[:, 1], yaw=values[:, 2], v=values[:, 3], w=values[:, 4],
        tau=tau,
        desired_speed=desired,
        path=path,
        wheel_rates=wheel_rates,
        state=(_numeric_state_log(raw.numeric_states) if raw.numeric_states
               else _state_log(raw.states) if raw.states else None),
        time_source='header' if use_header else 'log',
        torque_source=torque_source,
        path_source=path_source,
        path_messages=len(raw.paths),
        dropped_samples=len(raw.odom) - n,
    )
