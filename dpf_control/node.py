"""``dpf_controller``: the dynamic path following controller node (thin: messages <-> core).

Topics
  - ``/path`` (nav_msgs/Path, subscribed transient-local): lines and arcs, sparse or dense form
    (see :mod:`dpf_control.paths`); frame ``odom``. A bad path is refused with one error log and
    the previous one is kept.
  - ``/desired_speed`` (std_msgs/Float64, m/s): NaN/inf refused; beyond ``max_speed`` clamped
    (with a warning, at most one a second). Its sign must match the direction of travel set
    by ``L``: forwards (``>= 0``) for ``L > -d``, backwards (``<= 0``) for ``L < -d``; a speed
    of the other sign is refused with an error (at most one a second) and the previous speed
    kept (the ``desired_speed`` parameter likewise, with the reason).
  - ``/odom`` (nav_msgs/Odometry): *every message gets exactly one answer* on
    ``/wheel_torques`` (std_msgs/Float64MultiArray ``[tau_right, tau_left]``, N m), once a
    path has arrived, stamped with the odometry's stamp (the layout label
    ``stamp=<sec>.<nanosec> from=<node>#<token>``, :func:`dpf_control.cdr.encode_wheel_command`;
    readers of plain ``[tau_r, tau_l]`` are unaffected). A copy of the state answered last
    (same stamp, same pose and twist: a lockstep simulator's re-send) gets the same torques
    again without a control step; the simulator applies one answer per state, so answering
    every copy never starts a second request/response chain. A stamp that does not advance
    while the state changes (a stuck clock) is answered with a control step each time and
    reported by a warning (at most one every ``REPEAT_THROTTLE`` s; ``repeated_stamps``
    counts them); time for the law then stands still (trajectory tracking's reference does
    not advance). The path is re-acquired where the robot is (nearest point, followed on in
    the path's direction; an info log says why) when base_link jumps by more than
    ``relocate_distance`` between two messages (``~/reset``, ``/initialpose``, another
    simulator), when the stamp goes backwards (a restarted simulator), and after a ``mode``
    change (trajectory tracking's reference then starts at the robot's progress). Both
    travel as CDR bytes (raw subscription and publisher, :mod:`dpf_control.cdr`): only the
    stamp, pose and twist are decoded.
  - ``~/state`` (diagnostic_msgs/DiagnosticArray, every ``state_decimation``-th step): key-values
    ``mode, regime, segment, h1, h1_dot, speed_error, det_phi, saturated, finished``, the
    ``law`` and its estimates with their bounds (``theta.<m_c|m_w|I_c|I_w|f_v|f_c>[.min|.max]``,
    ``dob.h1``, ``dob.v``, ``integral.h1``, ``integral.v``; :meth:`Controller.law_estimates`).
  - ``~/markers`` (visualization_msgs/MarkerArray, transient-local): the path's segments, at
    most :data:`~dpf_control.paths.MARKER_MAX_POINTS` points in all.

A path is decoded from its CDR bytes, checked, fitted and drawn in a worker thread, never in
the control callback: odometry keeps being answered on the previous path meanwhile, and the
new path is swapped in at the next odometry once it is ready. Every callback is
:func:`~dpf_control.rosutil.guarded`: an exception is logged (throttled) and, for odometry,
answered with zero torque; it never ends the node.
"""

from __future__ import annotations

import gc
import math
import secrets
import sys
from collections.abc import Callable
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64, Float64MultiArray
from visualization_msgs.msg import Marker, MarkerArray

from dpf_control import cdr
from dpf_control.controller import ControllerConfig, ControlOutput
from dpf_control.controller_params import PARAMETERS, config_from_values
from dpf_control.controllers import make_controller, reconfigure
from dpf_control.errors import PathError
from dpf_control.geometry import yaw_from_quaternion, yaws_from_quaternions
from dpf_control.paths import MARKER_MAX_POINTS, Path, from_poses, polylines, rows_array
from dpf_control.qos import LATCHED
from dpf_control.rosutil import (
    LatestWorker,
    Tap,
    guarded,
    refuse_parameters,
    run_node,
    tapped,
)
from dpf_control.topics import STREAM_DEPTH

LOG_THROTTLE = 1.0
"""Least wall seconds between two logs of one repeated input problem."""
REPEAT_THROTTLE = 10.0
"""Least wall seconds between two warnings about odometry stamps that do not advance."""
PREPARED_POLL = 0.02
"""Wall seconds between two looks for a path the worker has prepared."""

def _without_gc(work: Callable[[bytes], Any]) -> Callable[[bytes], Any]:
    """``work`` with Python's cyclic garbage collector paused: building a large path allocates
    hundreds of thousands of objects, which would run several full collections, each holding
    the GIL (and so the control callback) for long."""
    def run(msg: bytes) -> Any:
        enabled = gc.isenabled()
        gc.disable()
        try:
            return work(msg)
        finally:
            if enabled:
                gc.enable()
    return run


class ControllerNode(Node):
    """Subscribes path, speed and odometry; publishes one torque command per odometry.

    ``tap`` receives every message it publishes, serialised (see :data:`rosutil.Tap`).
    """

    def __init__(self, *, tap: Tap | None = None, **kwargs: object) -> None:
        super().__init__('dpf_controller', **kwargs)  # type: ignore[arg-type]
        for name, (default, doc) in PARAMETERS.items():
            self.declare_parameter(name, default, ParameterDescriptor(description=doc))
        self._values = {name: self.get_parameter(name).value for name in PARAMETERS}
        self.controller = make_controller(config_from_values(self._values))
        self.desired_speed = self._clamp_speed(float(self._values['desired_speed']))
        if self.desired_speed * self.controller.config.direction < 0.0:
            self.get_logger().warning(
                f'{self._wrong_sign(self.desired_speed, self.controller.config)}: the robot '
                'stops on the path until a speed of the right sign arrives')
        self.add_on_set_parameters_callback(
            guarded(self, self._on_set_parameters, refuse_parameters))
        self.last_output: ControlOutput | None = None
        self.steps = 0
        self.refused_speeds = 0
        """``/desired_speed`` messages refused (not finite, or the wrong sign for ``L``)."""
        self.repeated_stamps = 0
        """Odometry messages whose stamp did not advance although the state changed."""
        self.refused_paths = 0
        """``/path`` messages refused (the previous path, if any, kept)."""
        self.invalid_odometry = 0
        """Odometry messages with NaN/inf (or no orientation), answered with zero torque."""
        self._last_odom: cdr.OdometryFields | None = None   # the state last answered
        self._answer = (0.0, 0.0)
        self._sender = f'{self.get_fully_qualified_name()}#{secrets.token_hex(4)}'
        self._pending_path: Path | None = None
        self._last_raw: np.ndarray | None = None    # poses of the last path accepted

        self._torque_pub = tapped(
            self.create_publisher(Float64MultiArray, '/wheel_torques', STREAM_DEPTH), tap)
        self._state_pub = tapped(self.create_publisher(DiagnosticArray, '~/state', 10), tap)
        self._marker_pub = tapped(self.create_publisher(MarkerArray, '~/markers', LATCHED), tap)
        self._path_worker = LatestWorker(_without_gc(self._prepare_path),
                                         name='dpf_controller path')
        self.create_subscription(PathMsg, '/path', guarded(self, self._on_path), LATCHED,
                                 raw=True)
        self.create_subscription(Float64, '/desired_speed', guarded(self, self._on_speed), 10)
        self.create_subscription(Odometry, '/odom', guarded(self, self._on_odom, self._zero),
                                 STREAM_DEPTH, raw=True)
        self.create_timer(PREPARED_POLL, guarded(self, self._take_prepared),
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f'dpf_controller ready ({self.controller.config.mode}); '
                               'waiting for a path on /path')

    # --- parameters ----------------------------------------------------------------------------
    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        values = dict(self._values)
        for p in params:
            if p.name in values:
                values[p.name] = p.value
        try:
            config = config_from_values(values)
        except (TypeError, ValueError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        names = {p.name for p in params}
        if 'desired_speed' in names and float(values['desired_speed']) * config.direction < 0:
            return SetParametersResult(successful=False, reason=self._wrong_sign(
                float(values['desired_speed']), config))
        self._values = values
        controller = reconfigure(self.controller, config)
        if controller is not self.controller:   # another mode: the new law takes the path
            self._pending_path = self._pending_path or self.controller.path
            self.controller = controller
        if 'desired_speed' in names:
            self.desired_speed = self._clamp_speed(float(values['desired_speed']))
        elif self.desired_speed * config.direction < 0:
            self.get_logger().warning(
                f'{self._wrong_sign(self.desired_speed, config)}: the robot stops on the path '
                'until a speed of the right sign arrives')
        return SetParametersResult(successful=True)

    # --- inputs --------------------------------------------------------------------------------
    def _clamp_speed(self, speed: float) -> float:
        limit = self.controller.config.max_speed
        if abs(speed) > limit:
            self.get_logger().warning(f'desired speed {speed} m/s clamped to +-{limit} m/s',
                                      throttle_duration_sec=LOG_THROTTLE)
            return math.copysign(limit, speed)
        return speed

    @staticmethod
    def _wrong_sign(speed: float, config: ControllerConfig) -> str:
        if config.direction > 0:
            return (f'desired speed {speed} m/s refused: with L = {config.L} > -d the robot '
                    'drives forwards (speed >= 0); backwards needs L < -d and a negative speed')
        return (f'desired speed {speed} m/s refused: with L = {config.L} < -d the robot drives '
                'backwards (speed <= 0); forwards needs L > -d and a positive speed')

    def _on_speed(self, msg: Float64) -> None:
        speed = msg.data
        if not math.isfinite(speed):
            self.refused_speeds += 1
            self.get_logger().error(f'desired speed {speed} refused: not finite; '
                                    f'keeping {self.desired_speed} m/s',
                                    throttle_duration_sec=LOG_THROTTLE)
            return
        if speed * self.controller.config.direction < 0.0:
            self.refused_speeds += 1
            self.get_logger().error(f'{self._wrong_sign(speed, self.controller.config)}; '
                                    f'keeping {self.desired_speed} m/s',
                                    throttle_duration_sec=LOG_THROTTLE)
            return
        self.desired_speed = self._clamp_speed(speed)

    def _on_path(self, msg: bytes) -> None:
        """A serialized nav_msgs/Path: prepared by the worker (:meth:`_prepare_path`)."""
        self._path_worker.submit(msg)

    def _prepare_path(self, msg: bytes) -> tuple[Path, MarkerArray] | None:
        """Decode, check, fit and draw a path (the worker's thread: no publishing here); None
        for the poses of the path in use again."""
        frame = str(self._values['frame_id'])
        try:
            fields = cdr.decode_path(msg)
        except cdr.CdrError as err:
            raise PathError(f'undecodable: {err}') from err
        if fields.frame_id and fields.frame_id != frame:
            raise PathError(f"path frame '{fields.frame_id}' is not '{frame}'")
        for name, i in fields.pose_frames.items():
            if name and name != frame:
                raise PathError(f"pose {i} frame '{name}' is not '{frame}'")
        raw = rows_array(fields.poses, 7)
        if self._last_raw is not None and np.array_equal(raw, self._last_raw):
            return None     # the path in use, sent again: its progress is kept
        poses = np.column_stack((raw[:, :2], np.zeros(len(raw))))
        if len(raw) >= 2:
            poses[:, 2] = yaws_from_quaternions(raw[:, 3:7])
        path = from_poses(poses, fit_tolerance=float(self._values['fit_tolerance']))
        path.acquire(*path.start)     # builds its search tables here, not in the control step
        markers = self._markers(path)
        self._last_raw = raw
        return path, markers

    def _take_prepared(self) -> None:
        """Swap in the last path the worker has prepared (and log why others were refused)."""
        latest = None
        for msg, result, error in self._path_worker.results():
            if error is not None:
                self.refused_paths += 1
                count = self._pose_count(msg)
                kept = 'keeping the previous path' if self.controller.path else 'no path yet'
                reason = (str(error) if isinstance(error, ValueError)
                          else f'{type(error).__name__}: {error}')
                self.get_logger().error(f'path refused ({count} poses): {reason}; {kept}')
            elif result is not None:
                latest = result
        if latest is None:
            return
        path, markers = latest
        self._pending_path = path
        self._marker_pub.publish(markers)
        self.get_logger().info(f'new path: {len(path.segments)} segments, {path.length:.3f} m')

    @staticmethod
    def _pose_count(msg: bytes) -> str:
        try:
            return str(len(cdr.decode_path(msg).poses))
        except cdr.CdrError:
            return '?'

    def _zero(self, msg: bytes) -> None:
        """Answer to odometry whose handling failed: zero torque, once a path has arrived,
        stamped with the state when its stamp can be read (else unstamped: a lockstep
        simulator applies it to its current state)."""
        if self.controller.path is None:
            return
        try:
            odom = cdr.decode_odometry(msg)
        except Exception:  # bytes that cannot be read at all: the fallback must not fail
            self._torque_pub.publish(cdr.encode_float64_array((0.0, 0.0)))
            return
        self._publish_torque(0.0, 0.0, odom.sec, odom.nanosec)

    def destroy_node(self) -> None:
        self._path_worker.stop()
        super().destroy_node()

    def _on_odom(self, msg: bytes) -> None:
        """A serialized Odometry (raw subscription: only the fields used are decoded).

        Every message gets exactly one answer, stamped with its stamp (see the module
        docstring): a copy of the state answered last gets the same torques again, anything
        else a control step.
        """
        try:
            odom = cdr.decode_odometry(msg)
        except cdr.CdrError as err:
            self.get_logger().error(f'undecodable odometry ignored: {err}',
                                    throttle_duration_sec=LOG_THROTTLE)
            return
        x, y, v, w = odom.x, odom.y, odom.vx, odom.wz
        try:
            yaw = yaw_from_quaternion(odom.qx, odom.qy, odom.qz, odom.qw)
        except ValueError:
            yaw = math.nan   # a zero or non-finite quaternion: refused below, zero torque
        last = self._last_odom
        if self._pending_path is not None:
            self.controller.set_path(self._pending_path, x, y, yaw)
            self._pending_path = None
        elif last is not None and (odom.sec, odom.nanosec) == (last.sec, last.nanosec):
            if odom == last:
                # the same state again (a lockstep simulator re-sends it when our answer did
                # not reach it): the same answer; the simulator applies one per state
                self._publish_torque(*self._answer, odom.sec, odom.nanosec)
                return
            self.repeated_stamps += 1
            self.get_logger().warning(
                f'odometry stamp {odom.sec}.{odom.nanosec:09d} repeated with a different state '
                f'({self.repeated_stamps} so far): stamps must increase; each message is '
                'answered as a new state (trajectory tracking\'s reference does not advance '
                'while time stands still)', throttle_duration_sec=REPEAT_THROTTLE)
        if self.controller.path is None:
            return
        if not all(map(math.isfinite, (x, y, yaw, v, w))):
            self.invalid_odometry += 1
            self.get_logger().error('odometry with NaN/inf: zero torque sent',
                                    throttle_duration_sec=LOG_THROTTLE)
            self._publish_torque(0.0, 0.0, odom.sec, odom.nanosec)
            self._last_odom = None
            return
        t = odom.sec + 1e-9 * odom.nanosec
        relocations = self.controller.relocations
        out = self.controller.step(t, x, y, yaw, v, w, self.desired_speed)
        if self.controller.relocations != relocations:
            self.get_logger().info(
                f'path re-acquired at segment {out.segment} where the robot is: '
                f'{self.controller.relocation_reason}')
        self.last_output = out
        self._publish_torque(out.tau_r, out.tau_l, odom.sec, odom.nanosec)
        self._last_odom, self._answer = odom, (out.tau_r, out.tau_l)
        self.steps += 1
        if self.steps % int(self._values['state_decimation']) == 0:
            self._publish_state(out, odom.sec, odom.nanosec)

    # --- outputs -------------------------------------------------------------------------------
    def _publish_torque(self, tau_r: float, tau_l: float, sec: int, nanosec: int) -> None:
        """``[tau_r, tau_l]`` stamped with the state ``(sec, nanosec)`` it answers."""
        self._torque_pub.publish(
            cdr.encode_wheel_command(tau_r, tau_l, sec, nanosec, self._sender))

    def _publish_state(self, out: ControlOutput, sec: int, nanosec: int) -> None:
        status = DiagnosticStatus(name='dpf_controller', hardware_id='dpf_controller')
        status.level = DiagnosticStatus.WARN if out.saturated else DiagnosticStatus.OK
        status.message = out.regime
        items = {
            'mode': self.controller.config.mode, 'regime': out.regime,
            'segment': str(out.segment), 'h1': f'{out.h1:.6g}', 'h1_dot': f'{out.h1_dot:.6g}',
            'speed_error': f'{out.speed_error:.6g}', 'det_phi': f'{out.det_phi:.6g}',
            'saturated': str(out.saturated).lower(), 'finished': str(out.finished).lower(),
            'law': self.controller.config.law.law,
            **{k: f'{v:.6g}' for k, v in self.controller.law_estimates().items()},
        }
        status.values = [KeyValue(key=k, value=v) for k, v in items.items()]
        arr = DiagnosticArray()
        arr.header.stamp.sec, arr.header.stamp.nanosec = sec, nanosec
        arr.status = [status]
        self._state_pub.publish(arr)

    def _markers(self, path: Path) -> MarkerArray:
        """The path for RViz: a line strip per run of lines (blue) or arcs (orange), at most
        :data:`~dpf_control.paths.MARKER_MAX_POINTS` points in all; older markers deleted."""
        arr = MarkerArray()
        clear = Marker()
        clear.ns, clear.action = 'dpf_path', Marker.DELETEALL
        arr.markers.append(clear)
        for i, (is_line, points) in enumerate(polylines(path, MARKER_MAX_POINTS)):
            m = Marker()
            m.header.frame_id = str(self._values['frame_id'])
            m.ns, m.id, m.type, m.action = 'dpf_path', i, Marker.LINE_STRIP, Marker.ADD
            m.scale.x = 0.03
            m.pose.orientation.w = 1.0
            m.color.r, m.color.g, m.color.b, m.color.a = (
                (0.1, 0.5, 1.0, 1.0) if is_line else (1.0, 0.5, 0.1, 1.0))
            m.points = [Point(x=px, y=py, z=0.0) for px, py in points.tolist()]
            arr.markers.append(m)
        return arr


def main(args: list[str] | None = None) -> int:
    argv = sys.argv[1:] if args is None else args
    if '-h' in argv or '--help' in argv:
        print(__doc__)
        print('usage: dpf_controller [--ros-args --params-file config/controller.yaml ...]')
        print('parameters:')
        for name, (default, doc) in PARAMETERS.items():
            print(f'  {name} (default {default!r}): {doc}')
        return 0
    return run_node(ControllerNode, args)


if __name__ == '__main__':
    sys.exit(main())
