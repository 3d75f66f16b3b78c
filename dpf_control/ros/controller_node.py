"""``dpf_controller``: the dynamic path following controller node (README, "The nodes").

Topics, the answer protocol, lifecycle and parameters: README ("``dpf_controller``",
"Lifecycle (managed nodes)"; ``config/controller.yaml``). This module converts messages and
keeps time; the decisions are the node's pure half in :mod:`dpf_control.core.nodes`
(:mod:`~.answerer`, :mod:`~.speed_policy`, :mod:`~.path_intake` and :mod:`~.preparation`: paths
and speed plans made in worker threads, never on the thread that answers odometry;
:mod:`~.diagnostics`, :mod:`~.controller_params`). Every callback is guarded: an exception is
logged (throttled) and, for odometry, answered with zero torque.
"""

from __future__ import annotations

import argparse
import math
import secrets
import sys
import time
from operator import attrgetter
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension
from visualization_msgs.msg import MarkerArray

from dpf_control.bags import cdr, controller_state
from dpf_control.bags import topics as tp
from dpf_control.bags.topics import STREAM_DEPTH
from dpf_control.core.errors import PathError
from dpf_control.core.law.controller import ControllerConfig, ControlOutput
from dpf_control.core.law.traction import Wheels
from dpf_control.core.modes import PathController, make_controller
from dpf_control.core.nodes import diagnostics, input_health, speed_policy
from dpf_control.core.nodes.answerer import (
    Counts,
    Kind,
    OdometryAnswerer,
    repeated_stamp_warning,
)
from dpf_control.core.nodes.controller_params import (
    DEFAULTS,
    NODE_NAME,
    NODE_SPECS,
    changed_config,
    config_from_values,
    wheel_joint_names,
)
from dpf_control.core.nodes.joint_states import JointStates
from dpf_control.core.nodes.odometry_sources import SourceWatch
from dpf_control.core.nodes.path_intake import PathIntake, PreparedPath
from dpf_control.core.nodes.preparation import Preparation
from dpf_control.core.nodes.protection_report import ProtectionWatch
from dpf_control.core.nodes.throttle import Throttle
from dpf_control.core.nodes.torque_senders import SenderTally
from dpf_control.core.nodes.worker import LatestWorker
from dpf_control.core.paths.geometry import yaw_from_quaternion
from dpf_control.core.paths.path import GeometricPath
from dpf_control.ros.input_watch import InputWatch
from dpf_control.ros.managed import ManagedNode
from dpf_control.ros.path_message import markers_message
from dpf_control.ros.qos import LATCHED, profile
from dpf_control.ros.ros_params import parameter_help
from dpf_control.ros.rosutil import (
    Tap,
    diagnostic_array,
    guarded,
    parse_own_arguments,
    refuse_parameters,
    run_node,
    tapped,
)

LOG_THROTTLE = 1.0
"""Least wall seconds between two logs of one repeated input problem."""
REPEAT_THROTTLE = 10.0
"""Least wall seconds between two warnings about odometry stamps that do not advance."""
PREPARED_POLL = 0.02
"""Wall seconds between two looks for a path or plan the workers have prepared."""


class ControllerNode(ManagedNode):
    """Subscribes path, speed and odometry; publishes one torque command per odometry.

    Unmanaged (the default) it configures and activates itself at construction (``ValueError``
    for invalid parameters); ``tap`` receives every message it publishes (:data:`rosutil.Tap`).
    """

    def __init__(self, *, tap: Tap | None = None, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._tap = tap
        self._prep: Preparation | None = None              # the workers, while configured
        self.declare_specs(NODE_SPECS)
        self._values = self._parameter_values()
        self._answerer: OdometryAnswerer | None = None     # while configured
        self._config: ControllerConfig | None = None       # the configuration in use
        self._counts = Counts()
        self.desired_speed = float(self._values['desired_speed'])
        self.last_output: ControlOutput | None = None
        self.refused_speeds = 0
        """``/desired_speed`` messages refused (not finite, or the wrong sign for ``L``)."""
        self.refused_paths = 0
        """``path`` messages refused (the previous path, if any, kept)."""
        self._sender = f'{self.get_fully_qualified_name()}#{secrets.token_hex(4)}'
        self._senders = SenderTally(self._sender)
        self._torque_watch: Any = None   # a subscription to wheel_torques while shared
        self._intake = PathIntake()
        self._inputs: InputWatch | None = None            # while configured
        self._input_problems = input_health.InputProblems()
        self._sources = SourceWatch()                     # two sources of odometry?
        self.two_source_answers = 0
        """States answered with zero torque because odometry had two sources."""
        self._throttle = Throttle(LOG_THROTTLE)
        self.add_on_set_parameters_callback(
            guarded(self, self._on_set_parameters, refuse_parameters))
        self.add_post_set_parameters_callback(guarded(self, self._apply_parameters))
        self.start()

    # --- state exposed for tests and tools -----------------------------------------------------
    @property
    def controller(self) -> PathController | None:
        """The control law; None while unconfigured."""
        return None if self._answerer is None else self._answerer.controller

    # the answers so far (core.nodes.answerer.Counts)
    steps = property(attrgetter('_counts.steps'))
    repeated_stamps = property(attrgetter('_counts.repeated_stamps'))
    invalid_odometry = property(attrgetter('_counts.invalid_odometry'))

    @property
    def path_worker(self) -> LatestWorker | None:
        """The worker that prepares paths (fitting, speed plan) off the executor."""
        return None if self._prep is None else self._prep.paths

    @property
    def pending_path(self) -> GeometricPath | None:
        """A path prepared, waiting to be swapped in at the next odometry."""
        pending = None if self._answerer is None else self._answerer.pending
        return None if pending is None else pending.path

    def _parameter_values(self) -> dict[str, Any]:
        return {name: self.get_parameter(name).value for name in DEFAULTS}

    # --- lifecycle -----------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Validate the parameters (invalid: the transition fails), build the law and topics."""
        values = self._parameter_values()
        try:
            config = config_from_values(values)
            joints = wheel_joint_names(values['wheel_joints'])
        except (TypeError, ValueError) as err:
            return self.configure_failed(f'invalid parameters: {err}')
        self.configure_error = ''
        self._values, self._config = values, config
        self._answerer = OdometryAnswerer(make_controller(config), self._counts)
        self._joints = JointStates(joints)
        self._protection = ProtectionWatch()
        self._use_speed(speed_policy.clamp(float(values['desired_speed']), config))
        self._warn(speed_policy.stops_robot(self.desired_speed, config), 'sign')
        tap = self._tap
        with self.configured():   # destroyed by cleanup
            self._torque_pub = tapped(self.create_publisher(
                Float64MultiArray, tp.WHEEL_TORQUES.name, STREAM_DEPTH), tap)
            self._state_pub = tapped(self.create_publisher(Float64MultiArray, '~/state', 10), tap)
            self._marker_pub = tapped(
                self.create_publisher(MarkerArray, '~/markers', LATCHED), tap)
            self._prep = Preparation(self._prepare_path, self._pose_count)
            self.create_subscription(PathMsg, tp.PATH.name, guarded(self, self._on_path), LATCHED,
                                     raw=True)
            # watched: a 0-byte message cannot silence a publisher (ros.input_watch)
            self._inputs = InputWatch(self, self._input_stalled)
            self._inputs.subscribe(Float64, tp.DESIRED_SPEED.name,
                                   guarded(self, self._on_speed), 10)
            self._sources = SourceWatch()
            self._inputs.subscribe(Odometry, tp.ODOM.name,
                                   guarded(self, self._on_odom, self._zero), STREAM_DEPTH,
                                   on_taken=self._odom_sequence, watch_depth=STREAM_DEPTH)
            self.create_subscription(JointState, tp.JOINT_STATES.name,
                                     guarded(self, self._on_joints), STREAM_DEPTH, raw=True)
            self.create_timer(PREPARED_POLL, guarded(self, self._take_prepared),
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
            self._setup_diagnostics(tap)
        self.get_logger().info(f'configured ({config.mode}); waiting for a path '
                               f'on {self.resolve_topic_name(tp.PATH.name)}')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Start answering odometry."""
        assert self._answerer is not None and self._config is not None
        self.active = True
        self._answerer.forget_state()
        self.get_logger().info(f'dpf_controller active ({self._config.mode}); '
                               f'answering {self.resolve_topic_name(tp.ODOM.name)} once a path '
                               f'has arrived on {self.resolve_topic_name(tp.PATH.name)}')
        return super().on_activate(state)

    def hold(self) -> None:
        """Stop answering odometry, after one zero torque (unstamped: a lockstep simulator
        applies it to the state it waits on, a realtime one holds it)."""
        super().hold()
        if self._answerer is not None:
            self._answerer.resume = True
        self._publish_unstamped_zero()
        self.get_logger().info('dpf_controller inactive: zero torque sent once, odometry no '
                               'longer answered')

    def release(self) -> None:
        """Destroy topics, timers and the workers; forget the law and its path."""
        if self._prep is not None:
            self._prep.stop()
            self._prep = None
        super().release()
        if self._inputs is not None:
            self._inputs.destroy()
            self._inputs = None
        self._answerer = None
        self._torque_watch = None     # (destroyed with what configure created)
        self._intake.forget()

    def destroy_node(self) -> None:
        if self._prep is not None:
            self._prep.stop()
        inputs = getattr(self, '_inputs', None)          # (None before configure)
        if inputs is not None:
            inputs.destroy()
            self._inputs = None
        super().destroy_node()

    # --- parameters ----------------------------------------------------------------------------
    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Refuse a change that makes the configuration invalid (type, range and read-only
        are rclpy's checks, before this). Unconfigured, anything in range is accepted:
        ``configure`` validates the whole set."""
        if self._answerer is not None:
            try:
                changed_config(self._values, {p.name: p.value for p in params})
            except (TypeError, ValueError) as err:
                return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: list[Parameter]) -> None:
        """Apply accepted changes (configured only); a new speed plan comes from the worker."""
        changes = {p.name: p.value for p in params if p.name in DEFAULTS}
        if self._answerer is None or not changes:
            return
        self._values, config = changed_config(self._values, changes)
        self._config = config
        self._answerer.reconfigure(config)
        if 'desired_speed' in changes:
            self._use_speed(speed_policy.clamp(float(self._values['desired_speed']), config))
        else:
            self._warn(speed_policy.stops_robot(self.desired_speed, config), 'sign')
        assert self._prep is not None
        self._prep.request(self._answerer)

    # --- inputs --------------------------------------------------------------------------------
    def _error(self, message: str, kind: str) -> None:
        """Log ``message`` (if any), at most one of its ``kind`` per :data:`LOG_THROTTLE`."""
        if message and self._throttle.ready(kind):
            self.get_logger().error(message)

    def _warn(self, message: str, kind: str, period: float | None = None) -> None:
        if message and self._throttle.ready(kind, period):
            self.get_logger().warning(message)

    def _use_speed(self, update: speed_policy.SpeedUpdate) -> None:
        if update.error:
            self.refused_speeds += 1
        self.desired_speed = update.speed
        self._error(update.error, 'speed refused')
        self._warn(update.warning, 'speed clamped')

    def _input_stalled(self, topic: str) -> None:
        self._input_problems.stall(topic)
        self.get_logger().warning(f'{topic}: no message from a publisher that is still heard '
                                  'on the wire (a 0-byte message stalls a reliable reader): '
                                  'subscription recreated, its latest message taken')

    def _refused_input(self, topic: str, err: Exception) -> None:
        self._input_problems.refused(topic)
        self._warn(f'undecodable message on {topic} refused: {err}', f'undecodable {topic}')

    def _on_speed(self, msg: bytes) -> None:
        assert self._config is not None
        try:
            speed = deserialize_message(msg, Float64).data
        except Exception as err:  # rclpy raises its RMWError for bytes it cannot read
            self._refused_input(self.resolve_topic_name(tp.DESIRED_SPEED.name), err)
            return
        self._use_speed(speed_policy.from_topic(speed, self.desired_speed, self._config))

    def _on_path(self, msg: bytes) -> None:
        assert self._prep is not None
        self._prep.submit(msg)

    def _prepare_path(self, msg: bytes) -> tuple[PreparedPath, MarkerArray] | None:
        """Decode, check, fit, draw and plan a path (in the path worker); None: the same."""
        try:
            fields = cdr.decode_path(msg)
        except cdr.CdrError as err:
            raise PathError(f'undecodable: {err}') from err
        assert self._config is not None
        frame = str(self._values['frame_id'])
        prepared = self._intake.prepare(
            fields.frame_id, fields.pose_frames, fields.poses, frame=frame,
            fit_tolerance=float(self._values['fit_tolerance']), config=self._config)
        return None if prepared is None else (prepared, markers_message(prepared.strips, frame))

    def _take_prepared(self) -> None:
        """Hand what the workers prepared to the answerer; publish a new path's markers."""
        assert self._prep is not None and self._answerer is not None
        taken = self._prep.take(self._answerer)
        self.refused_paths += taken.refused
        for error in taken.errors:
            self.get_logger().error(error)
        if taken.path is not None:
            self._marker_pub.publish(taken.drawing)
            self.get_logger().info(f'new path: {len(taken.path.path.segments)} segments, '
                                   f'{taken.path.path.length:.3f} m')

    @staticmethod
    def _pose_count(msg: bytes) -> str:
        try:
            return str(len(cdr.decode_path(msg).poses))
        except cdr.CdrError:
            return '?'

    def _zero(self, msg: bytes) -> None:
        """Odometry whose handling failed: zero torque once a path has arrived, stamped if the
        stamp can be read (else unstamped: a lockstep simulator applies it to its state)."""
        if not self.active or self.controller is None or self.controller.path is None:
            return
        try:
            odom = cdr.decode_odometry(msg)
        except Exception:  # bytes that cannot be read at all: the fallback must not fail
            self._publish_unstamped_zero()
            return
        self._publish_torque(0.0, 0.0, odom.sec, odom.nanosec)

    def _odom_sequence(self, number: int, now: float) -> None:
        """The input watcher took an odometry message numbered ``number`` by its writer."""
        self._two_sources(self._sources.sequence(number, now))

    def _two_sources(self, conflict: bool) -> bool:
        """Log (and report at once) when two sources of odometry begin; ``conflict``."""
        if conflict and self._sources.announce():
            self.get_logger().error(self._sources.message())
            if self._diag_pub is not None:
                self._publish_diagnostics()
        return conflict

    def _on_joints(self, msg: bytes) -> None:
        """A serialized JointState: the wheels of the state whose odometry follows."""
        try:
            js = cdr.decode_joint_state(msg)
        except cdr.CdrError as err:
            self._error(f'undecodable joint_states ignored: {err}', 'joints undecodable')
            return
        self._error(self._joints.take(js.sec, js.nanosec, js.name, js.velocity, js.effort),
                    'joints refused')

    def _wheels(self, odom: cdr.OdometryFields, msg: bytes) -> Wheels | None:
        """The joint states of the state ``odom`` describes (None: none of its stamp)."""
        controller = self.controller
        if controller is None or not controller.config.protect:
            return None
        var_v, var_w = cdr.decode_twist_variances(msg)
        return self._joints.wheels(odom.sec, odom.nanosec, odom.vy, var_v, var_w,
                                   controller.config.model.b)

    def _on_odom(self, msg: bytes) -> None:
        """A serialized Odometry, answered as :meth:`OdometryAnswerer.answer` decides (zero
        torque while odometry has two sources, :mod:`.odometry_sources`)."""
        answerer = self._answerer
        if not self.active or answerer is None:
            return
        try:
            odom = cdr.decode_odometry(msg)
        except cdr.CdrError as err:
            self._error(f'undecodable odometry ignored: {err}', 'odometry undecodable')
            self._input_problems.refused(self.resolve_topic_name(tp.ODOM.name))
            return
        if self._two_sources(self._sources.stamp(odom.sec * 1_000_000_000 + odom.nanosec,
                                                 time.monotonic())):
            if answerer.has_path:
                self.two_source_answers += 1
                self._publish_torque(0.0, 0.0, odom.sec, odom.nanosec)
            return
        try:
            yaw = yaw_from_quaternion(odom.qx, odom.qy, odom.qz, odom.qw)
        except ValueError:
            yaw = math.nan   # a zero or non-finite quaternion: refused, zero torque
        ans = answerer.answer(odom.sec, odom.nanosec, odom.x, odom.y, yaw, odom.vx, odom.wz,
                              self.desired_speed, odom, self._wheels(odom, msg))
        if ans.new_state:
            self._monitor.new_state()
        if ans.repeated_stamp:
            warning = repeated_stamp_warning(odom.sec, odom.nanosec, self.repeated_stamps)
            self._warn(warning, 'stamp', REPEAT_THROTTLE)
        for note in ans.notes:
            self.get_logger().info(note)
        if ans.kind is Kind.NONE:
            return
        if ans.kind is Kind.ZERO:
            self._error('odometry with NaN/inf: zero torque sent', 'odometry invalid')
            self._monitor.window.refused_odometry += 1
        self._publish_torque(ans.tau_r, ans.tau_l, odom.sec, odom.nanosec)
        out = ans.output
        if out is not None:
            self.last_output = out
            t = odom.sec + 1e-9 * odom.nanosec
            self._monitor.step(out, t, odom.x, odom.y, self.desired_speed,
                               answerer.controller.path, odom.vx)
            self._protection.step(answerer.controller.protection(), t)
            if self._counts.steps % int(self._values['state_decimation']) == 0:
                self._publish_state(out, odom.sec, odom.nanosec)

    # --- outputs -------------------------------------------------------------------------------
    def _publish_torque(self, tau_r: float, tau_l: float, sec: int, nanosec: int) -> None:
        """``[tau_r, tau_l]`` stamped with the state ``(sec, nanosec)`` it answers."""
        self._torque_pub.publish(
            cdr.encode_wheel_command(tau_r, tau_l, sec, nanosec, self._sender))

    def _publish_unstamped_zero(self) -> None:
        """Zero torque without a stamp (a lockstep simulator applies it to its state)."""
        if self._torque_watch is not None:
            self._senders.sent_unnamed()
        self._torque_pub.publish(cdr.encode_float64_array((0.0, 0.0)))

    def _publish_state(self, out: ControlOutput, sec: int, nanosec: int) -> None:
        """``~/state``: the step's numbers, named by the layout (:mod:`controller_state`)."""
        controller = self.controller
        assert controller is not None
        config = controller.config
        names, values = controller_state.encode(
            sec + 1e-9 * nanosec, mode=config.mode, regime=out.regime.label,
            segment=out.segment, h1=out.h1, h1_dot=out.h1_dot, speed_error=out.speed_error,
            det_phi=out.det_phi, saturated=out.saturated, finished=out.finished,
            law=config.law.law, tau_r=out.tau_r, tau_l=out.tau_l,
            desired_speed=self.desired_speed,
            estimates={**controller.law_estimates(), **controller.protection().values()})
        msg = Float64MultiArray(data=values)
        msg.layout.dim = [MultiArrayDimension(label=controller_state.label(names),
                                              size=len(values), stride=len(values))]
        self._state_pub.publish(msg)

    # --- diagnostics ---------------------------------------------------------------------------
    def _setup_diagnostics(self, tap: Tap | None) -> None:
        """Read the ``diagnostics*`` parameters (read-only) and start the report timer."""
        values = {name: self.get_parameter(name).value for name in diagnostics.DEFAULTS}
        period = diagnostics.check_period(values['diagnostics_period'])
        self._monitor = diagnostics.Monitor(diagnostics.thresholds_from_values(values))
        self._diag_pub = None
        if period > 0.0:
            self._diag_pub = tapped(
                self.create_publisher(DiagnosticArray, tp.DIAGNOSTICS.name, 10), tap)
            self.create_timer(period, guarded(self, self._publish_diagnostics),
                              clock=Clock(clock_type=ClockType.STEADY_TIME))

    def diagnostic_status(self) -> diagnostics.Status:
        """The report on the steps since the last one (:func:`diagnostics.assess`)."""
        publishers = self.count_publishers(self._torque_pub.topic_name)
        sources = self._sources.update(time.monotonic())
        self._input_problems.errors[:] = [self._sources.message()] if sources else []
        report = self._protection.report(self._monitor.status(
            self.last_output, has_path=self._answerer is not None and self._answerer.has_path,
            torque_publishers=self._torque_senders(publishers),
            values={'desired_speed': self.desired_speed, 'steps_total': self.steps,
                    'refused_speeds': self.refused_speeds,
                    'repeated_stamps': self.repeated_stamps,
                    'torque_topic_publishers': publishers}))
        return diagnostics.Status(*input_health.merge(report.level, report.message,
                                                      report.values, self._input_problems))

    def _torque_senders(self, publishers: int) -> int:
        """Publishers on ``wheel_torques`` whose commands arrived since the last report, this
        node included (:class:`SenderTally`): while the graph shows others, the topic is
        listened to (from the next report on); an idle publisher is not a second controller."""
        if publishers <= 1:
            if self._torque_watch is not None:
                self._configured.remove(self._torque_watch)
                self.destroy_subscription(self._torque_watch)
                self._torque_watch = None
            return publishers
        if self._torque_watch is None:
            self._senders.clear()
            with self.configured():   # destroyed by cleanup, if not before
                self._torque_watch = self.create_subscription(
                    Float64MultiArray, self._torque_pub.topic_name,
                    guarded(self, self._on_torque_seen), profile(100, reliable=False),
                    raw=True)
        return self._senders.count

    def _on_torque_seen(self, msg: bytes) -> None:
        """A command on ``wheel_torques`` (the node's own too): who sent it."""
        try:
            sender = cdr.decode_wheel_command(msg).sender
        except cdr.CdrError:
            sender = None      # not ours (ours are readable): someone else publishes
        known = len(self._senders.others) + self._senders.unnamed
        self._senders.seen(sender)
        if len(self._senders.others) + self._senders.unnamed > known:
            self._error(f'commands from another sender on {self._torque_pub.topic_name} '
                        f'({", ".join(self._senders.names())}): another controller drives '
                        'this robot', 'second sender')

    def _publish_diagnostics(self) -> None:
        report = self.diagnostic_status()
        self._monitor.window.clear()
        self._senders.clear()
        self._input_problems.clear()
        self._protection.clear()
        assert self._diag_pub is not None
        self._diag_pub.publish(diagnostic_array(self, 'control', report.level, report.message,
                                                report.values))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=NODE_NAME, formatter_class=argparse.RawDescriptionHelpFormatter,
        description=__doc__,
        epilog='ROS arguments follow --ros-args, e.g. --ros-args --params-file '
               'config/controller.yaml -p desired_speed:=0.5 (-p managed:=true: wait '
               'unconfigured for a lifecycle manager)\n\n' + parameter_help(NODE_SPECS))
    parser.add_argument('--debug', action='store_true',
                        help='show the traceback of a start-up failure')
    return parser


def main(args: list[str] | None = None) -> int:
    """Entry point; ``args`` like ``sys.argv`` (program name first), as for ``rclpy.init``.

    ``--help`` prints the usage and the parameters and exits 0 without initialising ROS;
    errors are one line and an exit code (:func:`dpf_control.ros.rosutil.run_node`).
    """
    argv = list(sys.argv if args is None else args)
    parser = build_parser()
    own = parse_own_arguments(parser, argv)
    return run_node(ControllerNode, argv, prog=NODE_NAME, parser=parser, debug=own.debug)


if __name__ == '__main__':
    sys.exit(main())
