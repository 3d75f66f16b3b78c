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
  - ``~/markers`` (visualization_msgs/MarkerArray, transient-local): the path's segments.
"""

from __future__ import annotations

import math
import secrets
import sys

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64, Float64MultiArray
from visualization_msgs.msg import Marker, MarkerArray

from dpf_control import cdr
from dpf_control.controller import ControllerConfig, ControlOutput
from dpf_control.controller_params import PARAMETERS, config_from_values
from dpf_control.controllers import make_controller, reconfigure
from dpf_control.errors import PathError
from dpf_control.paths import Path, from_poses
from dpf_control.rosutil import Tap, run_node, tapped
from dpf_control.topics import STREAM_DEPTH

LOG_THROTTLE = 1.0
"""Least wall seconds between two logs of one repeated input problem."""
REPEAT_THROTTLE = 10.0
"""Least wall seconds between two warnings about odometry stamps that do not advance."""
MARKER_POINTS = 2000
"""Most points per segment in ``~/markers``."""

LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     reliability=ReliabilityPolicy.RELIABLE)


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Yaw (rotation about z) of a unit quaternion."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def yaw_of(q: object) -> float:
    """Yaw of a geometry_msgs Quaternion (rotation about z)."""
    return yaw_from_quaternion(q.x, q.y, q.z, q.w)  # type: ignore[attr-defined]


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
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.last_output: ControlOutput | None = None
        self.steps = 0
        self.refused_speeds = 0
        """``/desired_speed`` messages refused (not finite, or the wrong sign for ``L``)."""
        self.repeated_stamps = 0
        """Odometry messages whose stamp did not advance although the state changed."""
        self._last_odom: cdr.OdometryFields | None = None   # the state last answered
        self._answer = (0.0, 0.0)
        self._sender = f'{self.get_fully_qualified_name()}#{secrets.token_hex(4)}'
        self._pending_path: Path | None = None

        self._torque_pub = tapped(
            self.create_publisher(Float64MultiArray, '/wheel_torques', STREAM_DEPTH), tap)
        self._state_pub = tapped(self.create_publisher(DiagnosticArray, '~/state', 10), tap)
        self._marker_pub = tapped(self.create_publisher(MarkerArray, '~/markers', LATCHED), tap)
        self.create_subscription(PathMsg, '/path', self._on_path, LATCHED)
        self.create_subscription(Float64, '/desired_speed', self._on_speed, 10)
        self.create_subscription(Odometry, '/odom', self._on_odom, STREAM_DEPTH, raw=True)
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

    def _on_path(self, msg: PathMsg) -> None:
        frame = self._values['frame_id']
        try:
            if msg.header.frame_id and msg.header.frame_id != frame:
                raise PathError(f"path frame '{msg.header.frame_id}' is not '{frame}'")
            for i, ps in enumerate(msg.poses):
                if ps.header.frame_id and ps.header.frame_id != frame:
                    raise PathError(f"pose {i} frame '{ps.header.frame_id}' is not '{frame}'")
            poses = np.array([(ps.pose.position.x, ps.pose.position.y,
                               yaw_of(ps.pose.orientation)) for ps in msg.poses], dtype=float)
            path = from_poses(poses, fit_tolerance=float(self._values['fit_tolerance']))
        except (PathError, ValueError) as err:
            kept = 'keeping the previous path' if self.controller.path else 'no path yet'
            self.get_logger().error(f'path refused ({len(msg.poses)} poses): {err}; {kept}')
            return
        self._pending_path = path
        self._publish_markers(path)
        self.get_logger().info(f'new path: {len(path.segments)} segments, '
                               f'{path.length:.3f} m')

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
        yaw = yaw_from_quaternion(odom.qx, odom.qy, odom.qz, odom.qw)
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

    def _publish_markers(self, path: Path) -> None:
        arr = MarkerArray()
        for i, seg in enumerate(path.segments):
            m = Marker()
            m.header.frame_id = str(self._values['frame_id'])
            m.ns, m.id, m.type, m.action = 'dpf_path', i, Marker.LINE_STRIP, Marker.ADD
            m.scale.x = 0.03
            m.pose.orientation.w = 1.0
            is_line = type(seg).__name__ == 'Line'
            m.color.r, m.color.g, m.color.b, m.color.a = (
                (0.1, 0.5, 1.0, 1.0) if is_line else (1.0, 0.5, 0.1, 1.0))
            n = min(MARKER_POINTS, max(2, math.ceil(seg.length / 0.05) + 1))
            pts = [seg.point_at(seg.length * j / (n - 1)) for j in range(n)]
            m.points = [Point(x=float(px), y=float(py), z=0.0) for px, py in pts]
            arr.markers.append(m)
        self._marker_pub.publish(arr)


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
