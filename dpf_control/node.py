"""``dpf_controller``: the dynamic path following controller node (thin: messages <-> core).

Topics
  - ``/path`` (nav_msgs/Path, subscribed transient-local): lines and arcs, sparse or dense form
    (see :mod:`dpf_control.paths`); frame ``odom``. A bad path is refused with one error log and
    the previous one is kept.
  - ``/desired_speed`` (std_msgs/Float64, m/s): NaN/inf refused; beyond ``max_speed`` clamped
    (with a warning).
  - ``/odom`` (nav_msgs/Odometry): each message is answered by exactly one ``/wheel_torques``
    (std_msgs/Float64MultiArray ``[tau_right, tau_left]``, N m), once a path has arrived.
  - ``~/state`` (diagnostic_msgs/DiagnosticArray, every ``state_decimation``-th step): key-values
    ``mode, regime, segment, h1, h1_dot, speed_error, det_phi, saturated, finished``.
  - ``~/markers`` (visualization_msgs/MarkerArray, transient-local): the path's segments.
"""

from __future__ import annotations

import math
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

from dpf_control.controller import Controller, ControllerConfig, ControlOutput, Gains
from dpf_control.errors import PathError
from dpf_control.paths import Path, from_poses
from dpf_control.rosutil import run_node
from dpf_sim.params import RobotParams

LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     reliability=ReliabilityPolicy.RELIABLE)
ROBOT_KEYS = ('b', 'd', 'a', 'm_c', 'm_w', 'I_c', 'I_w', 'I_m', 'r')
_DEFAULT_ROBOT = RobotParams()

PARAMETERS: dict[str, tuple[object, str]] = {
    'mode': ('path_following', "'path_following' (Type IV) or 'trajectory_tracking' (Type I)"),
    'k_p': (1.0, 'distance loop stiffness (1/s^2)'),
    'k_d': (2.5, 'distance loop damping (1/s)'),
    'k_v': (1.0, 'speed loop gain (1/s)'),
    'k_heading_p': (4.0, 'heading loop stiffness of the align regime (1/s^2)'),
    'k_heading_d': (4.0, 'heading loop damping of the align regime (1/s)'),
    'k_stop': (1.0, 'end-of-path stop stiffness (1/s^2)'),
    'L': (0.0, 'P_l ahead of P_c on the X axis (m); L = -d is singular'),
    **{f'model.{k}': (getattr(_DEFAULT_ROBOT, k), f'model robot parameter {k} (SI)')
       for k in ROBOT_KEYS},
    'model.m_c_factor': (1.0, 'factor applied to the model m_c (modelling-error study)'),
    'model.m_w_factor': (1.0, 'factor applied to the model m_w'),
    'desired_speed': (1.0, 'forward speed used until /desired_speed arrives (m/s)'),
    'max_speed': (6.0, '|desired speed| is clamped to this (m/s)'),
    'torque_limit': (200.0, 'per-wheel torque limit (N m); both are scaled together'),
    'fit_tolerance': (0.01, 'max deviation when fitting a dense path into lines/arcs (m)'),
    'stop_at_end': (True, 'decelerate to rest at the last point of the path'),
    'follow_enter_angle_deg': (70.0, 'enter Type IV when the heading error is below this'),
    'follow_exit_angle_deg': (80.0, 'leave Type IV (align) when the heading error exceeds this'),
    'approach_angle_deg': (45.0, 'largest approach angle to the path'),
    'approach_distance': (1.0, 'distance scale of the approach angle (m)'),
    'frame_id': ('odom', 'the frame paths must be given in'),
    'state_decimation': (10, 'publish ~/state every N control steps'),
}


def config_from_values(values: dict[str, object]) -> ControllerConfig:
    """Build (and so validate) a ``ControllerConfig`` from flat parameter values."""
    robot = RobotParams(**{k: float(values[f'model.{k}']) for k in ROBOT_KEYS})  # type: ignore
    model = robot.with_mass_factors(float(values['model.m_c_factor']),  # type: ignore[arg-type]
                                    float(values['model.m_w_factor']))  # type: ignore[arg-type]
    gains = Gains(**{k: float(values[k]) for k in  # type: ignore[arg-type]
                     ('k_p', 'k_d', 'k_v', 'k_heading_p', 'k_heading_d', 'k_stop')})
    fit = float(values['fit_tolerance'])  # type: ignore[arg-type]
    if not (math.isfinite(fit) and fit > 0.0):
        raise ValueError(f'fit_tolerance must be positive, got {fit}')
    if int(values['state_decimation']) < 1:  # type: ignore[call-overload]
        raise ValueError('state_decimation must be >= 1')
    speed = float(values['desired_speed'])  # type: ignore[arg-type]
    if not math.isfinite(speed):
        raise ValueError(f'desired_speed must be finite, got {speed}')
    return ControllerConfig(
        mode=str(values['mode']),
        gains=gains,
        L=float(values['L']),  # type: ignore[arg-type]
        model=model,
        torque_limit=float(values['torque_limit']),  # type: ignore[arg-type]
        max_speed=float(values['max_speed']),  # type: ignore[arg-type]
        stop_at_end=bool(values['stop_at_end']),
        follow_enter_angle=math.radians(float(values['follow_enter_angle_deg'])),  # type: ignore
        follow_exit_angle=math.radians(float(values['follow_exit_angle_deg'])),  # type: ignore
        approach_angle=math.radians(float(values['approach_angle_deg'])),  # type: ignore
        approach_distance=float(values['approach_distance']),  # type: ignore[arg-type]
    )


def yaw_of(q: object) -> float:
    """Yaw of a geometry_msgs Quaternion (rotation about z)."""
    x, y, z, w = q.x, q.y, q.z, q.w  # type: ignore[attr-defined]
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class ControllerNode(Node):
    """Subscribes path, speed and odometry; publishes one torque command per odometry."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__('dpf_controller', **kwargs)  # type: ignore[arg-type]
        for name, (default, doc) in PARAMETERS.items():
            self.declare_parameter(name, default, ParameterDescriptor(description=doc))
        self._values = {name: self.get_parameter(name).value for name in PARAMETERS}
        self.controller = Controller(config_from_values(self._values))
        self.desired_speed = self._clamp_speed(float(self._values['desired_speed']))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.last_output: ControlOutput | None = None
        self.steps = 0
        self._pending_path: Path | None = None

        self._torque_pub = self.create_publisher(Float64MultiArray, '/wheel_torques', 10)
        self._state_pub = self.create_publisher(DiagnosticArray, '~/state', 10)
        self._marker_pub = self.create_publisher(MarkerArray, '~/markers', LATCHED)
        self.create_subscription(PathMsg, '/path', self._on_path, LATCHED)
        self.create_subscription(Float64, '/desired_speed', self._on_speed, 10)
        self.create_subscription(Odometry, '/odom', self._on_odom, 10)
        self._torque_msg = Float64MultiArray()
        self._torque_msg.data = [0.0, 0.0]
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
        self._values = values
        self.controller.configure(config)
        if any(p.name == 'desired_speed' for p in params):
            self.desired_speed = self._clamp_speed(float(values['desired_speed']))
        return SetParametersResult(successful=True)

    # --- inputs --------------------------------------------------------------------------------
    def _clamp_speed(self, speed: float) -> float:
        limit = self.controller.config.max_speed
        if abs(speed) > limit:
            self.get_logger().warning(f'desired speed {speed} m/s clamped to +-{limit} m/s')
            return math.copysign(limit, speed)
        return speed

    def _on_speed(self, msg: Float64) -> None:
        if not math.isfinite(msg.data):
            self.get_logger().error(f'desired speed {msg.data} refused: not finite; '
                                    f'keeping {self.desired_speed} m/s')
            return
        self.desired_speed = self._clamp_speed(msg.data)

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

    def _on_odom(self, msg: Odometry) -> None:
        pose, twist = msg.pose.pose, msg.twist.twist
        x, y, yaw = pose.position.x, pose.position.y, yaw_of(pose.orientation)
        v, w = twist.linear.x, twist.angular.z
        if self._pending_path is not None:
            self.controller.set_path(self._pending_path, x, y, yaw)
            self._pending_path = None
        if self.controller.path is None:
            return
        if not all(map(math.isfinite, (x, y, yaw, v, w))):
            self.get_logger().error('odometry with NaN/inf: zero torque sent',
                                    throttle_duration_sec=1.0)
            self._publish_torque(0.0, 0.0)
            return
        t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        out = self.controller.step(t, x, y, yaw, v, w, self.desired_speed)
        self.last_output = out
        self._publish_torque(out.tau_r, out.tau_l)
        self.steps += 1
        if self.steps % int(self._values['state_decimation']) == 0:
            self._publish_state(out, msg)

    # --- outputs -------------------------------------------------------------------------------
    def _publish_torque(self, tau_r: float, tau_l: float) -> None:
        self._torque_msg.data[0] = tau_r
        self._torque_msg.data[1] = tau_l
        self._torque_pub.publish(self._torque_msg)

    def _publish_state(self, out: ControlOutput, odom: Odometry) -> None:
        status = DiagnosticStatus(name='dpf_controller', hardware_id='dpf_controller')
        status.level = DiagnosticStatus.WARN if out.saturated else DiagnosticStatus.OK
        status.message = out.regime
        items = {
            'mode': self.controller.config.mode, 'regime': out.regime,
            'segment': str(out.segment), 'h1': f'{out.h1:.6g}', 'h1_dot': f'{out.h1_dot:.6g}',
            'speed_error': f'{out.speed_error:.6g}', 'det_phi': f'{out.det_phi:.6g}',
            'saturated': str(out.saturated).lower(), 'finished': str(out.finished).lower(),
        }
        status.values = [KeyValue(key=k, value=v) for k, v in items.items()]
        arr = DiagnosticArray()
        arr.header.stamp = odom.header.stamp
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
            n = max(2, math.ceil(seg.length / 0.05) + 1)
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
