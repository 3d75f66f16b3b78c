"""``dpf_controller``: the dynamic path following controller node (thin: messages <-> core).

Topics (names relative to the node's namespace, so ``--ros-args -r __ns:=/r1`` puts the node
under ``/r1`` and ``-r odom:=odom2`` remaps one; :mod:`dpf_control.bags.topics`)
  - ``path`` (nav_msgs/Path, subscribed transient-local): lines and arcs, sparse or dense form (see
    :mod:`dpf_control.core.paths.path`); frame ``odom``. A bad path is refused with one error log
    and the previous one is kept.
  - ``desired_speed`` (std_msgs/Float64, m/s): NaN/inf refused; beyond ``max_speed`` clamped
    (with a warning, at most one a second). Its sign must match the direction of travel set
    by ``L``: forwards (``>= 0``) for ``L > -d``, backwards (``<= 0``) for ``L < -d``; a speed
    of the other sign is refused with an error (at most one a second) and the previous speed
    kept (the ``desired_speed`` parameter likewise, with the reason).
  - ``odom`` (nav_msgs/Odometry): *every message gets exactly one answer* on ``wheel_torques``
    (std_msgs/Float64MultiArray ``[tau_right, tau_left]``, N m), once a path has arrived, stamped
    with the odometry's stamp (the layout label ``stamp=<sec>.<nanosec> from=<node>#<token>``,
    :func:`dpf_control.bags.cdr.encode_wheel_command`; readers of plain ``[tau_r, tau_l]`` are
    unaffected). A copy of the state answered last (same stamp, same pose and twist: a lockstep
    simulator's re-send) gets the same torques again without a control step; the simulator applies
    one answer per state, so answering every copy never starts a second request/response chain. A
    stamp that does not advance while the state changes (a stuck clock) is answered with a control
    step each time and reported by a warning (at most one every ``REPEAT_THROTTLE`` s;
    ``repeated_stamps`` counts them); time for the law then stands still (trajectory tracking's
    reference does not advance). The path is re-acquired where the robot is (nearest point,
    followed on in the path's direction; an info log says why) when base_link jumps by more than
    ``relocate_distance`` between two messages (``~/reset``, ``initialpose``, another simulator),
    when the stamp goes backwards (a restarted simulator), and after a ``mode`` change (trajectory
    tracking's reference then starts at the robot's progress). Both travel as CDR bytes (raw
    subscription and publisher, :mod:`dpf_control.bags.cdr`): only the stamp, pose and twist are
    decoded.
  - ``~/state`` (std_msgs/Float64MultiArray, every ``state_decimation``-th step): numbers
    named by the layout's label, ``t, mode, regime, segment, h1, h1_dot, speed_error,
    det_phi, saturated, finished, law, tau_r, tau_l, desired_speed`` and the law's estimates
    with their bounds (``theta.<m_c|m_w|I_c|I_w|f_v|f_c>[.min|.max]``, ``dob.h1``, ``dob.v``,
    ``integral.h1``, ``integral.v``); fields and codes in :mod:`dpf_control.bags.controller_state`.
  - ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, absolute, every
    ``diagnostics_period`` wall seconds; 0 disables): one status named
    ``<node's fully qualified name>: control``, OK / WARN (no path, stale odometry, near
    singular, saturated) / ERROR (stuck, NaN odometry refused, a second controller), with
    the main numbers as key-values (:mod:`dpf_control.core.nodes.diagnostics`).
  - ``~/markers`` (visualization_msgs/MarkerArray, transient-local): the path's segments, at
    most :data:`~dpf_control.core.paths.path.MARKER_MAX_POINTS` points in all.

Lifecycle (a managed node, ``rclpy.lifecycle``; services ``~/change_state``, ``~/get_state``,
...). ``managed`` false (the default): configured and activated at construction. ``managed``
true: it waits in ``unconfigured`` for a lifecycle manager.

- ``configure``: reads and validates the parameters (an invalid set fails the transition with
  one error log and :attr:`ControllerNode.configure_error`; the node stays unconfigured),
  builds the law, creates the topics above and the path worker.
- ``activate``: answers odometry (once a path has arrived); after a ``deactivate`` the path
  is first re-acquired where the robot is and the law's filters and observers restart (the
  time in between was not controlled).
- ``deactivate``: publishes one zero torque (unstamped), then answers no odometry; path and
  speed messages are still taken.
- ``cleanup``: destroys the topics and the worker, forgets the law and the path;
  ``shutdown``: a zero torque if active, then as ``cleanup``.

Parameters (:data:`dpf_control.core.nodes.controller_params.NODE_SPECS`,
``config/controller.yaml``): rclpy enforces their types, ranges and read-only flags; while
unconfigured any in-range value is accepted (``configure`` checks the set); once configured a
change that makes the set invalid is refused with the reason, and accepted changes are applied
after they are set.

A path is decoded from its CDR bytes, checked, fitted and drawn in a worker thread, never in
the control callback: odometry keeps being answered on the previous path meanwhile, and the
new path is swapped in at the next odometry once it is ready. Every callback is
:func:`~dpf_control.ros.rosutil.guarded`: an exception is logged (throttled) and, for odometry,
answered with zero torque; it never ends the node.
"""

from __future__ import annotations

import gc
import math
import secrets
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension
from visualization_msgs.msg import Marker, MarkerArray

from dpf_control.bags import cdr, controller_state
from dpf_control.bags import topics as tp
from dpf_control.bags.topics import STREAM_DEPTH
from dpf_control.core.errors import PathError
from dpf_control.core.law.controller import ControllerConfig, ControlOutput
from dpf_control.core.modes import AnyController, make_controller, reconfigure
from dpf_control.core.nodes import diagnostics
from dpf_control.core.nodes.controller_params import (
    NODE_NAME,
    NODE_SPECS,
    PARAMETERS,
    config_from_values,
)
from dpf_control.core.paths.geometry import yaw_from_quaternion, yaws_from_quaternions
from dpf_control.core.paths.path import (
    MARKER_MAX_POINTS,
    GeometricPath,
    from_poses,
    polylines,
    rows_array,
)
from dpf_control.ros.managed import ManagedNode
from dpf_control.ros.qos import LATCHED
from dpf_control.ros.ros_params import declare
from dpf_control.ros.rosutil import (
    LatestWorker,
    Tap,
    guarded,
    refuse_parameters,
    run_node,
    tapped,
)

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


class ControllerNode(ManagedNode):
    """Subscribes path, speed and odometry; publishes one torque command per odometry.

    A managed (lifecycle) node (see the module docstring); with ``managed`` false (the default)
    it configures and activates itself at construction and raises ``ValueError`` (after an
    error log) if the parameters are invalid. ``tap`` receives every message it publishes,
    serialised (see :data:`rosutil.Tap`).
    """

    def __init__(self, *, tap: Tap | None = None, **kwargs: object) -> None:
        super().__init__(NODE_NAME, **kwargs)  # type: ignore[arg-type]
        self._tap = tap
        self._path_worker: LatestWorker | None = None
        try:
            declare(self, NODE_SPECS)
        except ParameterException as err:   # an override of the wrong type or out of range
            self.get_logger().fatal(f'invalid parameters: {err}')
            self.destroy_node()
            raise ValueError(f'invalid parameters: {err}') from err
        self._values = {name: self.get_parameter(name).value for name in PARAMETERS}
        self.controller: AnyController | None = None
        """The control law; None while unconfigured."""
        self.desired_speed = float(self._values['desired_speed'])
        self.active = False
        """Answering odometry (the lifecycle state ``active``)."""
        self._resume = False   # the next answer follows an inactive spell
        self.last_output: ControlOutput | None = None
        self.steps = 0
        self.refused_speeds = 0
        """``/desired_speed`` messages refused (not finite, or the wrong sign for ``L``)."""
        self.repeated_stamps = 0
        """Odometry messages whose stamp did not advance although the state changed."""
        self.configure_error = ''
        """Why the last ``configure`` failed ('' if it did not)."""
        self.refused_paths = 0
        """``path`` messages refused (the previous path, if any, kept)."""
        self.invalid_odometry = 0
        """Odometry messages with NaN/inf (or no orientation), answered with zero torque."""
        self._last_odom: cdr.OdometryFields | None = None   # the state last answered
        self._answer = (0.0, 0.0)
        self._sender = f'{self.get_fully_qualified_name()}#{secrets.token_hex(4)}'
        self._pending_path: GeometricPath | None = None
        self._last_raw: np.ndarray | None = None    # poses of the last path accepted
        self.add_on_set_parameters_callback(
            guarded(self, self._on_set_parameters, refuse_parameters))
        self.add_post_set_parameters_callback(guarded(self, self._apply_parameters))
        self.start()

    # --- lifecycle -----------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Read and validate the parameters, build the law, create topics and the path
        worker; invalid parameters fail the transition (one error log naming them)."""
        values = {name: self.get_parameter(name).value for name in PARAMETERS}
        try:
            controller = make_controller(config_from_values(values))
        except (TypeError, ValueError) as err:
            self.configure_error = f'invalid parameters: {err}'
            self.get_logger().error(f'configure failed, still unconfigured: '
                                    f'{self.configure_error}')
            return TransitionCallbackReturn.FAILURE
        self.configure_error = ''
        self._values, self.controller = values, controller
        self.desired_speed = self._clamp_speed(float(self._values['desired_speed']))
        if self.desired_speed * self.controller.config.direction < 0.0:
            self.get_logger().warning(
                f'{self._wrong_sign(self.desired_speed, self.controller.config)}: the robot '
                'stops on the path until a speed of the right sign arrives')
        tap = self._tap
        with self.configured():   # destroyed by cleanup
            self._torque_pub = tapped(self.create_publisher(
                Float64MultiArray, tp.WHEEL_TORQUES.name, STREAM_DEPTH), tap)
            self._state_pub = tapped(self.create_publisher(Float64MultiArray, '~/state', 10), tap)
            self._marker_pub = tapped(
                self.create_publisher(MarkerArray, '~/markers', LATCHED), tap)
            self._path_worker = LatestWorker(_without_gc(self._prepare_path),
                                             name='dpf_controller path')
            self.create_subscription(PathMsg, tp.PATH.name, guarded(self, self._on_path), LATCHED,
                                     raw=True)
            self.create_subscription(Float64, tp.DESIRED_SPEED.name,
                                     guarded(self, self._on_speed), 10)
            self.create_subscription(Odometry, tp.ODOM.name,
                                     guarded(self, self._on_odom, self._zero), STREAM_DEPTH,
                                     raw=True)
            self.create_timer(PREPARED_POLL, guarded(self, self._take_prepared),
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
            self._setup_diagnostics(tap)
        self.get_logger().info(f'configured ({self.controller.config.mode}); waiting for a path '
                               f'on {self.resolve_topic_name(tp.PATH.name)}')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Start answering odometry."""
        self.active = True
        self._last_odom = None
        self.get_logger().info(f'dpf_controller active ({self.controller.config.mode}); '
                               f'answering {self.resolve_topic_name(tp.ODOM.name)} once a path '
                               f'has arrived on {self.resolve_topic_name(tp.PATH.name)}')
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop answering odometry, after one zero torque (unstamped: a lockstep simulator
        applies it to the state it waits on, a realtime one holds it)."""
        self._stop()
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Destroy topics and the path worker, forget the law and its path."""
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """From any state: a zero torque if active, then as ``cleanup``."""
        if self.active:
            self._stop()
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """A transition raised: release everything and go back to unconfigured."""
        self.log_transition_error(state)
        self.active = False
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def _restart(self, x: float, y: float, yaw: float) -> None:
        """After an inactive spell: the path re-acquired where the robot is, and the law's
        filters and observers restarted (the time since the last step was not controlled)."""
        reason = 'active again after a deactivate'
        restart = getattr(self.controller, 'relocate', None)
        if restart is not None:
            restart(x, y, yaw, reason)
        else:   # the velocity peers: a path taken afresh
            self.controller.set_path(self.controller.path, x, y, yaw)
            self.controller.relocations += 1
        self.get_logger().info(f'path re-acquired where the robot is: {reason}')

    def _stop(self) -> None:
        self._resume = True
        self.active = False
        self._torque_pub.publish(cdr.encode_float64_array((0.0, 0.0)))
        self.get_logger().info('dpf_controller inactive: zero torque sent once, odometry no '
                               'longer answered')

    def _release(self) -> None:
        """Destroy what ``configure`` created (topics, timer, the path worker)."""
        if self._path_worker is not None:
            self._path_worker.stop()
            self._path_worker = None
        self.release_configured()
        self.controller = None
        self._pending_path, self._last_raw, self._last_odom = None, None, None
        self._resume = False

    # --- parameters ----------------------------------------------------------------------------
    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Refuse a change that makes the configuration invalid (type, range and read-only
        are rclpy's checks, before this). Unconfigured, anything in range is accepted:
        ``configure`` validates the whole set."""
        if self.controller is None:
            return SetParametersResult(successful=True)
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
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: list[Parameter]) -> None:
        """Apply accepted changes (configured only; unconfigured, ``configure`` reads them)."""
        names = {p.name for p in params} & set(PARAMETERS)
        if self.controller is None or not names:
            return
        values = dict(self._values)
        values.update({p.name: p.value for p in params if p.name in names})
        config = config_from_values(values)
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

    def _prepare_path(self, msg: bytes) -> tuple[GeometricPath, MarkerArray] | None:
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
        if not self.active or self.controller is None or self.controller.path is None:
            return
        try:
            odom = cdr.decode_odometry(msg)
        except Exception:  # bytes that cannot be read at all: the fallback must not fail
            self._torque_pub.publish(cdr.encode_float64_array((0.0, 0.0)))
            return
        self._publish_torque(0.0, 0.0, odom.sec, odom.nanosec)

    def destroy_node(self) -> None:
        if self._path_worker is not None:
            self._path_worker.stop()
        super().destroy_node()

    def _on_odom(self, msg: bytes) -> None:
        """A serialized Odometry (raw subscription: only the fields used are decoded).

        Every message gets exactly one answer, stamped with its stamp (see the module
        docstring): a copy of the state answered last gets the same torques again, anything
        else a control step. Not answered unless active.
        """
        if not self.active:
            return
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
        if last is None or (odom.sec, odom.nanosec) != (last.sec, last.nanosec):
            self._diag_last_odom = time.monotonic()     # a new state, not a re-send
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
            self._diag_window.refused_odometry += 1
            self._publish_torque(0.0, 0.0, odom.sec, odom.nanosec)
            self._last_odom = None
            return
        if self._resume:
            self._resume = False
            self._restart(x, y, yaw)
        t = odom.sec + 1e-9 * odom.nanosec
        relocations = self.controller.relocations
        out = self.controller.step(t, x, y, yaw, v, w, self.desired_speed)
        if self.controller.relocations != relocations:
            self.get_logger().info(
                f'path re-acquired at segment {out.segment} where the robot is: '
                f'{self.controller.relocation_reason}')
        self.last_output = out
        self._diagnose_step(out, t, x, y)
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
        """``~/state``: the step's numbers, named by the layout (:mod:`controller_state`)."""
        config = self.controller.config
        names, values = controller_state.encode(
            sec + 1e-9 * nanosec, mode=config.mode, regime=out.regime, segment=out.segment,
            h1=out.h1, h1_dot=out.h1_dot, speed_error=out.speed_error, det_phi=out.det_phi,
            saturated=out.saturated, finished=out.finished, law=config.law.law,
            tau_r=out.tau_r, tau_l=out.tau_l, desired_speed=self.desired_speed,
            estimates=self.controller.law_estimates())
        msg = Float64MultiArray(data=values)
        msg.layout.dim = [MultiArrayDimension(label=controller_state.label(names),
                                              size=len(values), stride=len(values))]
        self._state_pub.publish(msg)

    # --- diagnostics ---------------------------------------------------------------------------
    def _setup_diagnostics(self, tap: Tap | None) -> None:
        """Read the ``diagnostics*`` parameters (read-only) and start the report timer."""
        values = {name: self.get_parameter(name).value for name in diagnostics.PARAMETERS}
        period = diagnostics.check_period(values['diagnostics_period'])
        self._diag_thresholds = diagnostics.thresholds_from_values(values)
        self._det_warn = self._diag_thresholds.det_warn
        self._diag_window = diagnostics.Window()
        self._diag_watch = diagnostics.ProgressWatch(self._diag_thresholds.stuck_distance,
                                                     self._diag_thresholds.stuck_speed)
        self._diag_last_odom = -math.inf    # monotonic wall time of the last new state
        self._diag_path: GeometricPath | None = None
        self._diag_pub = None
        if period > 0.0:
            self._diag_pub = tapped(
                self.create_publisher(DiagnosticArray, tp.DIAGNOSTICS.name, 10), tap)
            self.create_timer(period, guarded(self, self._publish_diagnostics),
                              clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _diagnose_step(self, out: ControlOutput, t: float, x: float, y: float) -> None:
        """Count a control step for the next report."""
        if self.controller.path is not self._diag_path:    # a new path: progress anew
            self._diag_path = self.controller.path
            self._diag_watch.reset()
        self._diag_window.add(out.regime, out.det_phi, out.saturated, self._det_warn)
        self._diag_watch.update(t, x, y, self.desired_speed, out.finished)

    def diagnostic_status(self) -> diagnostics.Status:
        """The report on the steps since the last one (:func:`diagnostics.assess`)."""
        out = self.last_output
        last = {} if out is None else {
            'segment': float(out.segment), 'h1': out.h1, 'speed_error': out.speed_error,
            'det_phi': out.det_phi}
        return diagnostics.assess(
            self._diag_window, self._diag_thresholds,
            has_path=self.controller.path is not None or self._pending_path is not None,
            finished=bool(out and out.finished),
            odom_age=time.monotonic() - self._diag_last_odom,
            stalled_for=self._diag_watch.stalled_for,
            torque_publishers=self.count_publishers(self._torque_pub.topic_name),
            regime=out.regime if out is not None else '',
            values={**last, 'desired_speed': self.desired_speed, 'steps_total': self.steps,
                    'refused_speeds': self.refused_speeds,
                    'repeated_stamps': self.repeated_stamps})

    def _publish_diagnostics(self) -> None:
        report = self.diagnostic_status()
        self._diag_window.clear()
        name = self.get_fully_qualified_name()
        status = DiagnosticStatus(name=f'{name}: control', hardware_id=name,
                                  level=bytes([report.level]), message=report.message)
        status.values = [KeyValue(key=k, value=v) for k, v in report.values.items()]
        arr = DiagnosticArray(status=[status])
        arr.header.stamp = self.get_clock().now().to_msg()
        assert self._diag_pub is not None
        self._diag_pub.publish(arr)

    def _markers(self, path: GeometricPath) -> MarkerArray:
        """The path for RViz: a line strip per run of lines (blue) or arcs (orange), at most
        :data:`~dpf_control.core.paths.path.MARKER_MAX_POINTS` points in all; older markers
        deleted."""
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
        for spec in NODE_SPECS:
            extra = f'; {spec.constraints}' if spec.constraints else ''
            print(f'  {spec.name} (default {spec.default!r}): {spec.description}{extra}')
        return 0
    return run_node(ControllerNode, args)


if __name__ == '__main__':
    sys.exit(main())
