"""``dpf_simulator``: the LABMATE dynamics simulator node (README, "The nodes").

Topics, the lockstep protocol, the modes, lifecycle and parameters: README
("``dpf_simulator``", "Lifecycle (managed nodes)"; ``config/sim.yaml``). This module converts
messages and keeps time: it steps a :class:`dpf_sim.engine.Engine` (the ``engine`` parameter,
:func:`~dpf_control.core.nodes.sim_config.make_engine`), and its decisions are the node's pure
half in :mod:`dpf_control.core.nodes` (:mod:`~.sim_config`; :mod:`~.lockstep`, which command
advances the simulation; :mod:`~.pacing`, realtime's clock; :mod:`~.sim_diagnostics`). The
messages on the per-step path travel as CDR bytes (:mod:`dpf_control.bags.cdr`), built in
place; the torques are read from a raw subscription.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from operator import attrgetter
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from dpf_control.bags import cdr
from dpf_control.bags.topics import CLOCK, DIAGNOSTICS, STREAM_DEPTH
from dpf_control.core.nodes import input_health, plausibility
from dpf_control.core.nodes import sim_diagnostics as diagnostics
from dpf_control.core.nodes.pacing import MAX_CATCH_UP
from dpf_control.core.nodes.sim_config import SimConfig, build_config, odometry_covariance
from dpf_control.core.nodes.sim_params import NODE_NAME, SIM_DEFAULTS, SIM_SPECS
from dpf_control.core.nodes.simulation import Notes, Simulation
from dpf_control.core.nodes.throttle import Throttle
from dpf_control.core.paths.geometry import yaw_from_quaternion
from dpf_control.ros.input_watch import InputWatch
from dpf_control.ros.managed import ManagedNode
from dpf_control.ros.rosutil import (
    Tap,
    diagnostic_array,
    guarded,
    parse_own_arguments,
    refuse_parameters,
    run_node,
    tapped,
)
from dpf_sim.engine import Engine, NativeEngine, Observation
from dpf_sim.noise import Measurement, MeasurementNoise

LOG_THROTTLE = 1.0
"""Minimum wall seconds between two repeated error logs of one kind."""
__all__ = ['MAX_CATCH_UP', 'SIM_DEFAULTS', 'SimConfig', 'SimulatorNode', 'build_config', 'main']


def _failed_reset(request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
    response.success = False
    response.message = 'reset failed (see the simulator log)'
    return response


class SimulatorNode(ManagedNode):
    """The simulator node; keyword arguments go to ``rclpy.node.Node`` (context, overrides...).

    ``tap`` receives every message it publishes (``/clock``, ``odom``, ``joint_states``, as
    CDR bytes, with their resolved names), e.g. a recorder's in the same process. Unmanaged
    (the default) it configures and activates itself at construction (``ValueError`` for
    invalid parameters).
    """

    def __init__(self, node_name: str = NODE_NAME, *, tap: Tap | None = None,
                 **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self._tap = tap
        self._sim: Simulation | None = None
        self._inputs: InputWatch | None = None            # while configured
        self._input_problems = input_health.InputProblems()
        self.declare_specs(SIM_SPECS)
        self.add_on_set_parameters_callback(
            guarded(self, self._validate_parameters, refuse_parameters))
        self.add_post_set_parameters_callback(guarded(self, self._apply_parameters))
        self.start()

    # --- lifecycle -------------------------------------------------------------------------

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Validate the parameters (invalid: the transition fails), build the engine at
        ``initial_pose`` (step 0), create topics, ``~/reset`` and the timer; publish nothing."""
        try:
            cfg = build_config(self._parameter_values())
        except ValueError as err:
            return self.configure_failed(f'invalid parameters: {err}')
        self.configure_error = ''
        self._sim = sim = Simulation(cfg)
        self._obs = sim.engine.observe()
        self._noise = MeasurementNoise(cfg.noise)
        self.rejected_poses = 0
        """``/initialpose`` messages rejected (not finite, or a zero quaternion)."""
        self._throttle = Throttle(LOG_THROTTLE)
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._last_publish_wall = -math.inf
        # the messages are published as CDR bytes, built in place (dpf_control.bags.cdr)
        self._odom = cdr.OdometryEncoder(cfg.odom_frame, cfg.base_frame)
        self._joints = cdr.JointStateEncoder(cfg.wheel_joints)
        self._odom_fields: tuple[int, int, tuple[float, ...], tuple[float, ...]] | None = None
        self._messages = (b'', b'', b'')  # clock, odom, joint states of the current step
        self._odom.set_covariance(*odometry_covariance(cfg.noise))
        tap = self._tap
        with self.configured():   # destroyed by cleanup
            self._odom_pub = tapped(self.create_publisher(Odometry, 'odom', STREAM_DEPTH), tap)
            self._joint_pub = tapped(
                self.create_publisher(JointState, 'joint_states', STREAM_DEPTH), tap)
            self._clock_pub = tapped(
                self.create_publisher(ClockMsg, CLOCK.name, STREAM_DEPTH), tap)
            # every callback guarded: an exception is logged (throttled), never ends the node
            self.create_subscription(Float64MultiArray, 'wheel_torques',
                                     guarded(self, self._on_torque), STREAM_DEPTH, raw=True)
            # watched: a 0-byte message cannot silence a publisher (ros.input_watch)
            self._inputs = InputWatch(self, self._input_stalled)
            self._inputs.subscribe(PoseWithCovarianceStamped, 'initialpose',
                                   guarded(self, self._on_initialpose), 10)
            self.create_service(Trigger, '~/reset', guarded(self, self._on_reset, _failed_reset))
            if cfg.mode == 'lockstep':
                self._timer = self.create_timer(cfg.resend_period, guarded(self, self._on_resend),
                                                clock=self._wall)
            else:
                self._timer = self.create_timer(cfg.control_period / cfg.real_time_factor,
                                                guarded(self, self._on_tick), clock=self._wall)
            self._timer.cancel()   # runs while active
            self._setup_diagnostics(tap)
        self.get_logger().info(
            f'{cfg.mode} simulation ({cfg.engine} engine), period {cfg.control_period} s x '
            f'{cfg.substeps} RK4 substeps, start {list(cfg.initial_pose)} at '
            f'{cfg.initial_speed} m/s')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Publish the current state and start stepping (lockstep: on each answer, with the
        re-send timer; realtime: the timer, anchored to the wall clock afresh)."""
        assert self._sim is not None
        self.active = True
        self._sim.pacer.restart()
        self._timer.reset()
        self._publish(fresh=True)
        return super().on_activate(state)

    def hold(self) -> None:
        """Hold: the timer stops, torque commands are not applied, nothing is published; the
        state and the simulated time stay where they are until ``activate``."""
        super().hold()
        if self._sim is not None:
            self._timer.cancel()

    def release(self) -> None:
        """Destroy topics, ``~/reset`` and the timer; forget the engine and its state."""
        super().release()
        if self._inputs is not None:
            self._inputs.destroy()
            self._inputs = None
        self._sim = None

    def destroy_node(self) -> None:
        inputs = getattr(self, '_inputs', None)          # (None before configure)
        if inputs is not None:
            inputs.destroy()
            self._inputs = None
        super().destroy_node()

    # --- exposed for tests and tools -------------------------------------------------------
    # step_count: control periods since start (integrated, or taken by a state reset);
    # rejected_commands: torque messages rejected as malformed; ignored_commands (lockstep):
    # stamped commands not applied; conflicting_commands: answers to a state that another
    # sender answered first (two controllers); applied_torque: the saturated torque over the
    # last period (zero before the first step); sim_time: of the current state (s); stopped:
    # at stop_time (the last state is still re-sent)
    step_count = property(attrgetter('_sim.step'))
    rejected_commands = property(attrgetter('_sim.rejected'))
    ignored_commands = property(attrgetter('_sim.arbiter.ignored'))
    conflicting_commands = property(attrgetter('_sim.arbiter.conflicts'))
    applied_torque = property(attrgetter('_obs.effort'))
    sim_time = property(attrgetter('_sim.sim_time'))
    stopped = property(attrgetter('_sim.stopped'))

    @property
    def config(self) -> SimConfig | None:
        return None if self._sim is None else self._sim.config

    @property
    def engine(self) -> Engine:
        """What is stepped (while configured)."""
        assert self._sim is not None
        return self._sim.engine

    @property
    def state(self) -> tuple[float, ...]:
        """The native engine's true (noise-free) state ``(x_c, y_c, phi, theta_r, theta_l,
        theta_r', theta_l')``."""
        engine = self.engine
        assert isinstance(engine, NativeEngine), 'the state of the native engine only'
        return engine.state

    # --- diagnostics -----------------------------------------------------------------------

    def _setup_diagnostics(self, tap: Tap | None) -> None:
        """Report on ``/diagnostics`` every ``diagnostics_period`` (read-only; 0: never)."""
        period = float(self.get_parameter('diagnostics_period').value)
        self._diag_counters = self._counters()
        if period > 0.0:
            self._diag_pub = tapped(
                self.create_publisher(DiagnosticArray, DIAGNOSTICS.name, 10), tap)
            self.create_timer(period, guarded(self, self._publish_diagnostics),
                              clock=self._wall)

    def _counters(self) -> diagnostics.Counters:
        return diagnostics.Counters(self.rejected_commands, self.ignored_commands,
                                    self.conflicting_commands)

    def diagnostic_status(self) -> diagnostics.SimStatus:
        """The report on the commands since the last one (:mod:`.sim_diagnostics`)."""
        assert self._sim is not None
        report = diagnostics.simulator_status(
            self._counters(), self._diag_counters, mode=self._sim.config.mode,
            sim_time=self.sim_time, steps=self.step_count, stopped=self.stopped)
        return diagnostics.SimStatus(*input_health.merge(*report, self._input_problems))

    def _publish_diagnostics(self) -> None:
        report = self.diagnostic_status()
        self._diag_counters = self._counters()
        self._input_problems.clear()
        self._diag_pub.publish(diagnostic_array(self, 'simulation', report.level,
                                                report.message, report.values))

    # --- stepping --------------------------------------------------------------------------

    def _log(self, notes: Notes) -> None:
        """Log what the simulation says, each kind throttled (kind '': every time)."""
        for kind, message in notes.errors:
            if not kind or self._throttle.ready(kind):
                self.get_logger().error(message)
        for kind, message in notes.warnings:
            if not kind or self._throttle.ready(kind):
                self.get_logger().warning(message)
        for _, message in notes.infos:
            self.get_logger().info(message)

    def _publish(self, fresh: bool) -> None:
        """Publish clock, joint states and odom (the controller answers odom, so the joint
        states of its state are there first); ``fresh=False`` re-sends the last messages."""
        if fresh:
            self._fill_messages()
        if not self.active:   # held: the state goes out at activate
            return
        clock, odom, joints = self._messages
        self._clock_pub.publish(clock)
        self._joint_pub.publish(joints)
        self._odom_pub.publish(odom)
        self._last_publish_wall = time.monotonic()

    def _fill_messages(self) -> None:
        assert self._sim is not None
        obs: Observation = self._sim.engine.observe()
        self._obs = obs
        m = self._noise.apply(Measurement(
            x=obs.x, y=obs.y, yaw=obs.yaw, linear=obs.v, angular=obs.w,
            wheel_position=obs.wheel_position, wheel_velocity=obs.wheel_velocity))
        sec, nanosec = divmod(self._sim.stamp_ns, 1_000_000_000)
        pose = (m.x, m.y, 0.0, 0.0, 0.0, math.sin(0.5 * m.yaw), math.cos(0.5 * m.yaw))
        twist = (m.linear, obs.v_lat, 0.0, 0.0, 0.0, m.angular)
        self._odom_fields = (sec, nanosec, pose, twist)
        self._messages = (
            cdr.encode_clock(sec, nanosec),
            self._odom.encode(sec, nanosec, pose, twist),
            self._joints.encode(sec, nanosec, m.wheel_position, m.wheel_velocity, obs.effort),
        )

    def _set_state(self, x: float, y: float, yaw: float, speed: float = 0.0) -> None:
        """The robot put at a pose (reset, initialpose): a new state, published at once."""
        assert self._sim is not None
        self._sim.place(x, y, yaw, speed)
        self._publish(fresh=True)

    # --- callbacks -------------------------------------------------------------------------

    def _on_torque(self, msg: bytes) -> None:
        """A serialized Float64MultiArray: ``data`` and the stamp in the layout label
        (:func:`dpf_control.bags.cdr.decode_wheel_command`)."""
        sim = self._sim
        if sim is None:
            return
        try:
            data, stamp, sender = cdr.decode_wheel_command(msg)
            undecodable = ''
        except cdr.CdrError as err:
            data, stamp, sender, undecodable = (), None, None, str(err)
        advanced, notes = sim.command(data, stamp, sender, undecodable, held=not self.active)
        self._log(notes)
        if advanced:
            self._publish(fresh=True)

    def _on_resend(self) -> None:
        """Lockstep: re-send the waiting state if nothing was published for a resend period."""
        assert self._sim is not None
        if time.monotonic() - self._last_publish_wall >= 0.99 * self._sim.config.resend_period:
            self._publish(fresh=False)

    def _on_tick(self) -> None:
        """Realtime: run the steps due by the wall clock, holding the latest torque."""
        sim = self._sim
        assert sim is not None
        count, notes = sim.due(time.monotonic())
        self._log(notes)
        for _ in range(count):
            if sim.stopped:
                return
            self._log(sim.held_step())
            self._publish(fresh=True)

    def _input_stalled(self, topic: str) -> None:
        self._input_problems.stall(topic)
        self.get_logger().warning(f'{topic}: no message from a publisher that is still heard '
                                  'on the wire (a 0-byte message stalls a reliable reader): '
                                  'subscription recreated, its latest message taken')

    def _on_initialpose(self, data: bytes) -> None:
        """A serialized ``PoseWithCovarianceStamped``: the robot put there, at rest."""
        try:
            msg = deserialize_message(data, PoseWithCovarianceStamped)
        except Exception as err:  # rclpy raises its RMWError for bytes it cannot read
            topic = self.resolve_topic_name('initialpose')
            self._input_problems.refused(topic)
            self._log(Notes(warnings=((f'undecodable {topic}',
                                       f'undecodable message on {topic} refused: {err}'),)))
            return
        pos, q = msg.pose.pose.position, msg.pose.pose.orientation
        problem = plausibility.pose_problem(pos.x, pos.y, q.x, q.y, q.z, q.w)
        if problem:   # refused, nothing changes
            self.rejected_poses += 1
            self._input_problems.refusals[f'initialpose refused: {problem}'] += 1
            self._log(Notes(warnings=(('initialpose', f'initialpose refused: {problem}; the '
                                       'robot stays where it is'),)))
            return
        yaw = yaw_from_quaternion(q.x, q.y, q.z, q.w)
        self._set_state(pos.x, pos.y, yaw)
        self.get_logger().info(f'robot placed at ({pos.x:.3f}, {pos.y:.3f}, {yaw:.3f}) at rest')

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        assert self._sim is not None
        cfg = self._sim.config
        self._set_state(*cfg.initial_pose, speed=cfg.initial_speed)
        response.success = True
        response.message = (f'reset to initial_pose {list(cfg.initial_pose)} at '
                            f'{cfg.initial_speed} m/s (t = {self.sim_time:.6f} s)')
        self.get_logger().info(response.message)
        return response

    # --- parameters ------------------------------------------------------------------------

    def _parameter_values(self, changes: Sequence[Parameter] = ()) -> dict[str, Any]:
        values = {name: self.get_parameter(name).value for name in SIM_DEFAULTS}
        values.update({p.name: p.value for p in changes if p.name in SIM_DEFAULTS})
        return values

    def _validate_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Refuse run-time changes that would make the configuration invalid."""
        mine = [p for p in params if p.name in SIM_DEFAULTS]
        for p in mine:
            if p.type_ == Parameter.Type.NOT_SET:
                return SetParametersResult(successful=False,
                                           reason=f'parameter {p.name} cannot be undeclared')
        try:
            if mine:
                build_config(self._parameter_values(mine))
        except ValueError as err:
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: list[Parameter]) -> None:
        """Apply accepted run-time changes (read-only parameters never get here)."""
        sim = self._sim
        if not {p.name for p in params} & set(SIM_DEFAULTS) or sim is None:
            return   # unconfigured: read at configure
        cfg = build_config(self._parameter_values())
        change = sim.reconfigure(cfg)
        if change.noise:
            self._noise = MeasurementNoise(cfg.noise)
            self._odom.set_covariance(*odometry_covariance(cfg.noise))
            if self._odom_fields is not None:  # a re-send carries the new covariance
                clock, _, joints = self._messages
                self._messages = (clock, self._odom.encode(*self._odom_fields), joints)
        if change.timer_period:
            # a new timer period counts from now (rclpy keeps the next call time otherwise)
            if cfg.mode == 'realtime':
                sim.pacer.reanchor(time.monotonic(), sim.step)
            self._timer.timer_period_ns = round(change.timer_period * 1e9)
            if self.active:
                self._timer.reset()


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=NODE_NAME,
        description='LABMATE dynamics simulator node (Yun and Sarkar, section 2.2): '
                    'subscribes wheel_torques [tau_right, tau_left] (Float64MultiArray) and '
                    'initialpose; publishes odom, joint_states, /clock and /diagnostics; '
                    'service ~/reset. Names are relative: --ros-args -r __ns:=/r1.',
        epilog='ROS arguments follow --ros-args, e.g. '
               '--ros-args --params-file config/sim.yaml -p mode:=realtime '
               '(-p managed:=true: wait unconfigured for a lifecycle manager)',
    )
    parser.add_argument('--debug', action='store_true',
                        help='show the traceback of a start-up failure')
    return parser


def main(args: list[str] | None = None) -> int:
    """Entry point; ``args`` like ``sys.argv`` (program name first), as for ``rclpy.init``.

    ``--help`` prints the usage and exits 0 without initialising ROS; errors are one line and
    an exit code (:func:`dpf_control.ros.rosutil.run_node`).
    """
    argv = list(sys.argv if args is None else args)
    parser = build_parser()
    own = parse_own_arguments(parser, argv)
    return run_node(SimulatorNode, argv, prog=NODE_NAME, parser=parser, debug=own.debug)


if __name__ == '__main__':
    sys.exit(main())
