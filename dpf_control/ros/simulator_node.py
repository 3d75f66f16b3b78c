"""`dpf_simulator`: the LABMATE dynamics simulator node (a thin ROS wrapper around dpf_sim).

The physics is ``dpf_sim.integrate.Plant`` (reduced dynamics of section 2.2, eq. 12, RK4 with
the torque held over a control period); this module only converts messages and keeps time. The
messages on the per-step path travel as CDR bytes (:mod:`dpf_control.bags.cdr`): the published ones
are built in place, the torques are read from a raw subscription; no message object is made.

Topics and services (names relative to the node's namespace, except ``/clock``; so
``--ros-args -r __ns:=/r1`` runs a second robot beside the first, and ``-r odom:=odom2``
remaps one):

- subscribes ``wheel_torques`` (``std_msgs/Float64MultiArray``): ``[tau_right, tau_left]`` N m;
  a wrong length or a non-finite entry is rejected (throttled error log) and not applied.
  A command may carry the stamp of the state it answers in its layout (one dimension
  ``{label: "stamp=<sec>.<nanosec> from=<sender>", size: 2, stride: 2}``,
  :func:`dpf_control.bags.cdr.encode_wheel_command`; ``dpf_controller`` always sends it). Without a
  stamp (any other layout) it is a plain command, applied as in the modes below.
- publishes ``odom`` (``nav_msgs/Odometry``): pose of base_link ``P_o`` in ``odom_frame``;
  twist in ``base_frame`` (``linear.x`` forward speed of ``P_o``, ``angular.z`` yaw rate);
  the covariance diagonal holds the noise variances (zeros when noise is off).
- publishes ``joint_states`` (``sensor_msgs/JointState``): both wheels in ``wheel_joints``
  order; effort is the torque applied (saturated) over the period that ended at the stamp.
- publishes ``/clock`` (``rosgraph_msgs/Clock``, absolute as ROS requires): simulated time,
  ``step * control_period``, starting at 0; every stamp is simulated time. Two simulators on
  one graph both publish ``/clock``: remap one (``-r /clock:=/r2/clock``) when a node uses sim
  time. The clock is monotonic: resets move the robot
  and take one period, they never set the time back.
- subscribes ``initialpose`` (``geometry_msgs/PoseWithCovarianceStamped``): base_link pose,
  the robot is put there at rest (yaw from the quaternion). Non-finite poses are rejected.
- service ``~/reset`` (``std_srvs/Trigger``): back to ``initial_pose`` at ``initial_speed``.
  Both publish the new state at once, as the next step (one control period later, nothing
  integrated): a new state always has a new stamp.

Modes:

- ``lockstep`` (deterministic): after publishing step ``k`` the node waits for a torque; the
  command that answers step ``k`` integrates one period and publishes step ``k+1`` (inside the
  subscription callback). While waiting, the last state is re-sent every ``resend_period``
  wall seconds so that a controller that joins late gets started; a re-sent state has the
  same stamp as the original. *One chain, whatever restarts or joins*: a stamped command is
  applied only if it answers the current state and is the first to do so; any other (a
  second answer, a late answer to a state already answered, replaced by a reset, or to a
  state not published yet) is ignored with a throttled warning (:attr:`ignored_commands`),
  so a state is advanced exactly once and a restarted or delayed controller cannot start a
  second request/response chain. An unstamped command is applied to the current state (each
  one advances a step, as any plain lockstep client expects).
- ``realtime``: a steady-clock timer steps at ``real_time_factor / control_period`` steps per
  wall second, holding the latest torque. A torque older than ``command_timeout`` seconds of
  *simulated* time (so the timeout scales with the real-time factor) is replaced by zero; this
  is logged once until fresh commands arrive.

In both modes, commands from two senders (``from=``) answering the same state mean two
controllers: a throttled error log and :attr:`conflicting_commands` report it (lockstep
applies the first answer only; realtime holds the latest command, as for any command).

Parameters (:data:`dpf_control.core.nodes.sim_params.SIM_SPECS`, written to ``config/sim.yaml``;
ranges and read-only flags are enforced by rclpy). Read-only, fixed at start: ``robot.*``,
``plant.torque_limit`` (0 or .inf = no limit), ``plant.wheel_friction``,
``plant.coulomb_friction``, ``plant.coulomb_speed``, ``plant.command_delay``,
``control_period``, ``substeps``, ``mode``, ``wheel_joints``, ``odom_frame``, ``base_frame``.
Changeable at run time (validated, refused with a reason otherwise): ``plant.payload_*`` (a
load put on the robot while it moves: applies from the next step), ``real_time_factor``,
``command_timeout``, ``resend_period``, ``noise.*`` (a new seed restarts the noise sequence),
``initial_pose`` and ``initial_speed`` (used by the next ``~/reset``).

Lifecycle (a managed node, ``rclpy.lifecycle``; services ``~/change_state``, ``~/get_state``,
...). ``managed`` false (the default): configured and activated at construction; true: it
waits in ``unconfigured`` for a lifecycle manager. ``configure`` validates the parameters (an
invalid set fails the transition, :attr:`SimulatorNode.configure_error`), builds the plant at
``initial_pose`` (step 0), creates the topics, ``~/reset`` and the timer, and publishes
nothing; ``activate`` publishes the current state and steps; ``deactivate`` holds (no steps,
nothing published, torques ignored; ``~/reset`` and ``initialpose`` still set the state, which
goes out at ``activate``); ``cleanup`` and ``shutdown`` destroy topics, service and timer.
``/diagnostics`` (``diagnostic_msgs/DiagnosticArray``, every ``diagnostics_period`` wall
seconds, read-only, default 1; 0 disables): ``<node name>: simulation``, ERROR when two
controllers answer the same states, WARN for rejected or ignored commands
(:mod:`dpf_control.core.nodes.sim_diagnostics`).

``plant.command_delay`` (an integer number of control periods): each step integrates the
command received that many steps earlier (zero torque before; a reset or a new pose clears the
commands in flight), so lockstep runs stay deterministic.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from dpf_control.bags import cdr
from dpf_control.bags.topics import CLOCK, DIAGNOSTICS, STREAM_DEPTH
from dpf_control.core import validate
from dpf_control.core.nodes import sim_diagnostics as diagnostics
from dpf_control.core.nodes.sim_params import MODES, NODE_NAME, PARAMETERS, SIM_SPECS
from dpf_control.core.paths.geometry import yaw_from_quaternion
from dpf_control.ros.managed import ManagedNode
from dpf_control.ros.ros_params import declare
from dpf_control.ros.rosutil import Tap, guarded, refuse_parameters, run_node, tapped
from dpf_sim import model
from dpf_sim.integrate import Plant
from dpf_sim.noise import Measurement, MeasurementNoise, NoiseOptions
from dpf_sim.params import CommandDelay, PlantOptions, RobotParams

LOG_THROTTLE = 1.0
"""Minimum wall seconds between two repeated error logs of one kind."""
MAX_CATCH_UP = 20
"""Most steps one realtime tick runs to catch up with the wall clock before re-anchoring."""
ANSWERS_KEPT = 64
"""How many recent states' first answers are remembered to detect a second controller."""
DIVERGED = 1e100
"""A state component this large (or non-finite) means the integration blew up."""

PLANT_EFFECTS = ('wheel_friction', 'coulomb_friction', 'coulomb_speed', 'command_delay',
                 'payload_mass', 'payload_x', 'payload_y', 'payload_inertia', 'slip', 'mu')
"""The ``plant.*`` parameters that are :class:`PlantOptions` fields of the same name."""

@dataclass(frozen=True)
class SimConfig:
    """Validated node configuration (see ``build_config``)."""

    robot: RobotParams
    plant: PlantOptions
    noise: NoiseOptions
    initial_pose: tuple[float, float, float]
    initial_speed: float
    control_period: float
    substeps: int
    mode: str
    real_time_factor: float
    command_timeout: float
    resend_period: float
    stop_time: float
    wheel_joints: tuple[str, str]
    odom_frame: str
    base_frame: str

    def initial_state(self) -> tuple[float, ...]:
        """State for ``initial_pose`` moving straight at ``initial_speed``."""
        x, y, yaw = self.initial_pose
        return model.state_from_pose(x, y, yaw, self.robot, speed=self.initial_speed)


def _finite(name: str, value: Any) -> float:
    return validate.number(value, f'parameter {name}')


def _positive(name: str, value: Any, allow_inf: bool = False) -> float:
    return validate.number(value, f'parameter {name}', positive=True, allow_inf=allow_inf)


def _non_negative(name: str, value: Any) -> float:
    return validate.number(value, f'parameter {name}', minimum=0.0)


def build_config(values: Mapping[str, Any]) -> SimConfig:
    """Validate parameter values (keys as in ``PARAMETERS``); ``ValueError`` names the culprit."""
    missing = sorted(set(PARAMETERS) - set(values))
    if missing:
        raise ValueError(f'missing parameter(s) {missing}')
    try:
        robot = RobotParams.from_mapping(
            {f.name: values[f'robot.{f.name}'] for f in fields(RobotParams)})
    except ValueError as err:
        raise ValueError(f'parameter robot.*: {err}') from err
    limit = values['plant.torque_limit']
    try:
        limit = float(limit)
        plant = PlantOptions(torque_limit=math.inf if limit == 0.0 else limit,
                             **{key: values[f'plant.{key}'] for key in PLANT_EFFECTS})
    except (TypeError, ValueError) as err:
        raise ValueError(f'parameter plant.*: {err} (plant.torque_limit: 0 or .inf for none)'
                         ) from err
    noise_values = {key: values[f'noise.{key}'] for key in (
        'position', 'yaw', 'linear', 'angular', 'wheel_position', 'wheel_velocity')}
    seed = values['noise.seed']
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f'parameter noise.seed must be an integer >= 0, got {seed!r}')
    try:
        noise = NoiseOptions(**noise_values, seed=seed)
    except (TypeError, ValueError) as err:
        raise ValueError(f'parameter noise.*: {err}') from err
    pose = list(values['initial_pose'])
    if len(pose) != 3:
        raise ValueError(f'parameter initial_pose must be [x, y, yaw], got {pose!r}')
    initial_pose = tuple(_finite('initial_pose', v) for v in pose)
    substeps = values['substeps']
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise ValueError(f'parameter substeps must be an integer >= 1, got {substeps!r}')
    mode = values['mode']
    if mode not in MODES:
        raise ValueError(f'parameter mode must be one of {list(MODES)}, got {mode!r}')
    joints = list(values['wheel_joints'])
    if len(joints) != 2 or not all(isinstance(j, str) and j for j in joints) or \
            joints[0] == joints[1]:
        raise ValueError('parameter wheel_joints must be two distinct non-empty names '
                         f'[right, left], got {joints!r}')
    frames = {}
    for key in ('odom_frame', 'base_frame'):
        if not isinstance(values[key], str) or not values[key]:
            raise ValueError(f'parameter {key} must be a non-empty string, got {values[key]!r}')
        frames[key] = values[key]
    period = _positive('control_period', values['control_period'])
    if round(period * 1e9) < 1:
        raise ValueError(f'parameter control_period must be at least 1 ns, got {period}')
    return SimConfig(
        robot=robot,
        plant=plant,
        noise=noise,
        initial_pose=initial_pose,  # type: ignore[arg-type]
        initial_speed=_finite('initial_speed', values['initial_speed']),
        control_period=period,
        substeps=substeps,
        mode=mode,
        real_time_factor=_positive('real_time_factor', values['real_time_factor']),
        command_timeout=_positive('command_timeout', values['command_timeout'],
                                  allow_inf=True),
        resend_period=_positive('resend_period', values['resend_period']),
        stop_time=_non_negative('stop_time', values['stop_time']),
        wheel_joints=(joints[0], joints[1]),
        odom_frame=frames['odom_frame'],
        base_frame=frames['base_frame'],
    )


def _failed_reset(request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
    response.success = False
    response.message = 'reset failed (see the simulator log)'
    return response


def _is_finite(values: Sequence[float]) -> bool:
    return all(math.isfinite(v) for v in values)


def _is_sane(x: Sequence[float]) -> bool:
    """Finite and far from overflow (so every published quantity is finite too)."""
    return all(abs(v) < DIVERGED for v in x)  # False for NaN


class _Throttle:
    """Wall-time throttle for repeated log messages (independent of the node's clock)."""

    def __init__(self, period: float) -> None:
        self.period = period
        self._last: dict[str, float] = {}

    def ready(self, key: str) -> bool:
        now = time.monotonic()
        if now - self._last.get(key, -math.inf) < self.period:
            return False
        self._last[key] = now
        return True


class SimulatorNode(ManagedNode):
    """The simulator node; keyword arguments go to ``rclpy.node.Node`` (context, overrides...).

    ``tap`` receives every message it publishes (``/clock``, ``odom``, ``joint_states``, as
    CDR bytes, with their resolved names), e.g.
    :meth:`dpf_control.ros.recorder.RecorderNode.record` in the same process.

    A managed (lifecycle) node (see the module docstring); with ``managed`` false (the
    default) it configures and activates itself at construction and raises ``ValueError``
    (after logging it) if the parameters are invalid.
    """

    def __init__(self, node_name: str = NODE_NAME, *, tap: Tap | None = None,
                 **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self._tap = tap
        self.active = False
        """Stepping and publishing (the lifecycle state ``active``)."""
        self.configure_error = ''
        """Why the last ``configure`` failed ('' if it did not)."""
        self._cfg: SimConfig | None = None
        try:
            declare(self, SIM_SPECS)
        except ParameterException as err:
            # e.g. an override of the wrong type: 'initial_pose: [0, 0, 0]' (ints)
            self.get_logger().fatal(f'invalid parameters: {err}')
            self.destroy_node()
            raise ValueError(f'invalid parameters: {err}') from err
        # every callback guarded: an exception is logged (throttled), never ends the node
        self.add_on_set_parameters_callback(
            guarded(self, self._validate_parameters, refuse_parameters))
        self.add_post_set_parameters_callback(guarded(self, self._apply_parameters))
        self.start()

    # --- lifecycle -------------------------------------------------------------------------

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Read and validate the parameters, build the plant at ``initial_pose`` (step 0),
        create topics, ``~/reset`` and the timer (not running); nothing is published yet.
        Invalid parameters fail the transition (one error log naming them)."""
        try:
            cfg = build_config(self._parameter_values())
        except ValueError as err:
            self.configure_error = str(err)
            self.get_logger().fatal(f'invalid parameters: {err}')
            return TransitionCallbackReturn.FAILURE
        self.configure_error = ''
        self._cfg = cfg
        self._plant = Plant(cfg.robot, cfg.plant)
        self._delay = CommandDelay(cfg.plant.command_delay)
        self._noise = MeasurementNoise(cfg.noise)
        self._period_ns = round(cfg.control_period * 1e9)
        self._x: tuple[float, ...] = cfg.initial_state()
        self._step = 0
        self._applied = (0.0, 0.0)
        self._rejected = 0
        self._ignored = 0
        self._conflicts = 0
        self.rejected_poses = 0
        """``/initialpose`` messages rejected (not finite, or a zero quaternion)."""
        self._lockstep = cfg.mode == 'lockstep'
        self._answered_by: dict[int, str | None] = {}  # stamp (ns) -> sender of its 1st answer
        self._throttle = _Throttle(LOG_THROTTLE)
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        # realtime bookkeeping
        self._command: tuple[float, float] | None = None
        self._command_time = 0.0
        self._timed_out_logged = False
        self._anchor_wall: float | None = None  # set by the first realtime tick
        self._anchor_step = 0
        self._last_publish_wall = -math.inf

        # the messages are published as CDR bytes, built in place (dpf_control.bags.cdr)
        self._odom = cdr.OdometryEncoder(cfg.odom_frame, cfg.base_frame)
        self._joints = cdr.JointStateEncoder(cfg.wheel_joints)
        self._odom_fields: tuple[int, int, tuple[float, ...], tuple[float, ...]] | None = None
        self._messages = (b'', b'', b'')  # clock, odom, joint states of the current step
        self._set_covariance(cfg.noise)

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
            self.create_subscription(PoseWithCovarianceStamped, 'initialpose',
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
            f'{cfg.mode} simulation, period {cfg.control_period} s x {cfg.substeps} RK4 '
            f'substeps, start {list(cfg.initial_pose)} at {cfg.initial_speed} m/s')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Publish the current state and start stepping (lockstep: on each answer, with the
        re-send timer; realtime: the timer, anchored to the wall clock afresh)."""
        self.active = True
        self._anchor_wall = None
        self._timer.reset()
        self._publish(fresh=True)
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Hold: the timer stops, torque commands are not applied, nothing is published;
        the state and the simulated time stay where they are until ``activate``."""
        self._hold()
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Destroy topics, ``~/reset`` and the timer; forget the plant and its state."""
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._hold()
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """A transition raised: release everything and go back to unconfigured."""
        self.log_transition_error(state)
        self._hold()
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def _hold(self) -> None:
        self.active = False
        if self._cfg is not None:
            self._timer.cancel()

    def _release(self) -> None:
        """Destroy what ``configure`` created."""
        self.release_configured()
        self._cfg = None

    # --- exposed for tests and tools -------------------------------------------------------

    @property
    def config(self) -> SimConfig:
        return self._cfg

    @property
    def state(self) -> tuple[float, ...]:
        """True (noise-free) state ``(x_c, y_c, phi, theta_r, theta_l, theta_r', theta_l')``."""
        return self._x

    @property
    def step_count(self) -> int:
        """Number of control periods since start (integrated, or taken by a state reset)."""
        return self._step

    @property
    def sim_time(self) -> float:
        """Simulated time (s) of the current state: ``step_count * control_period``."""
        return self._step * self._period_ns * 1e-9

    @property
    def applied_torque(self) -> tuple[float, float]:
        """Saturated torque applied over the last period (zero before the first step)."""
        return self._applied

    @property
    def rejected_commands(self) -> int:
        """Number of torque messages rejected as malformed."""
        return self._rejected

    @property
    def ignored_commands(self) -> int:
        """Lockstep: well-formed stamped commands not applied (a state answered already, or
        not published yet)."""
        return self._ignored

    @property
    def conflicting_commands(self) -> int:
        """Commands answering a state that another sender answered first (two controllers)."""
        return self._conflicts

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
        return diagnostics.Counters(self._rejected, self._ignored, self._conflicts)

    def diagnostic_status(self) -> diagnostics.SimStatus:
        """The report on the commands since the last one
        (:mod:`dpf_control.core.nodes.sim_diagnostics`)."""
        return diagnostics.simulator_status(
            self._counters(), self._diag_counters, mode=self._cfg.mode,
            sim_time=self.sim_time, steps=self._step, stopped=self.stopped)

    def _publish_diagnostics(self) -> None:
        report = self.diagnostic_status()
        self._diag_counters = self._counters()
        name = self.get_fully_qualified_name()
        status = DiagnosticStatus(name=f'{name}: simulation', hardware_id=name,
                                  level=bytes([report.level]), message=report.message)
        status.values = [KeyValue(key=k, value=v) for k, v in report.values.items()]
        arr = DiagnosticArray(status=[status])
        arr.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(arr)

    # --- stepping --------------------------------------------------------------------------

    def _advance(self, tau: tuple[float, float]) -> None:
        """Integrate one control period with ``tau`` held; guard against a non-finite state."""
        cfg = self._cfg
        applied = self._plant.saturate(*self._delay.push(tau))
        try:
            x: tuple[float, ...] | None = self._plant.step(
                self._x, applied, cfg.control_period, cfg.substeps)
        except (ArithmeticError, ValueError):  # math.cos(inf), overflow: same as non-finite
            x = None
        if x is None or not _is_sane(x):
            old = self._x
            x = (old[0], old[1], old[2], old[3], old[4], 0.0, 0.0)
            if self._throttle.ready('nonfinite'):
                self.get_logger().error(
                    f'state became non-finite at step {self._step + 1} with torque {applied}; '
                    'robot put at rest at its last finite pose')
        self._x = x
        self._applied = applied
        self._step += 1

    def _publish(self, fresh: bool) -> None:
        """Publish odom, joint states and clock; ``fresh=False`` re-sends the last messages."""
        if fresh:
            self._fill_messages()
        if not self.active:   # held: the state goes out at activate
            return
        clock, odom, joints = self._messages
        self._clock_pub.publish(clock)
        self._odom_pub.publish(odom)
        self._joint_pub.publish(joints)
        self._last_publish_wall = time.monotonic()

    def _fill_messages(self) -> None:
        p, x = self._cfg.robot, self._x
        xo, yo, yaw = model.base_pose(x, p)
        m = self._noise.apply(Measurement(
            x=xo, y=yo, yaw=yaw,
            linear=model.forward_speed(x[5], x[6], p),
            angular=model.yaw_rate(x[5], x[6], p),
            wheel_position=(x[3], x[4]),
            wheel_velocity=(x[5], x[6]),
        ))
        sec, nanosec = divmod(self._step * self._period_ns, 1_000_000_000)
        pose = (m.x, m.y, 0.0, 0.0, 0.0, math.sin(0.5 * m.yaw), math.cos(0.5 * m.yaw))
        twist = (m.linear, 0.0, 0.0, 0.0, 0.0, m.angular)
        self._odom_fields = (sec, nanosec, pose, twist)
        self._messages = (
            cdr.encode_clock(sec, nanosec),
            self._odom.encode(sec, nanosec, pose, twist),
            self._joints.encode(sec, nanosec, m.wheel_position, m.wheel_velocity,
                                self._applied),
        )

    def _set_covariance(self, noise: NoiseOptions) -> None:
        pose = [0.0] * 36
        pose[0] = pose[7] = noise.position**2
        pose[35] = noise.yaw**2
        twist = [0.0] * 36
        twist[0] = noise.linear**2
        twist[35] = noise.angular**2
        self._odom.set_covariance(pose, twist)
        if self._odom_fields is not None:  # a re-send carries the new covariance
            clock, _, joints = self._messages
            self._messages = (clock, self._odom.encode(*self._odom_fields), joints)

    def _set_state(self, x: tuple[float, ...]) -> None:
        """Replace the state (reset, initialpose): a new state, so it takes the next stamp
        (one control period, nothing integrated, zero torque applied) and an answer to the
        state it replaces cannot be applied to it."""
        self._x = x
        self._applied = (0.0, 0.0)
        self._step += 1
        self._delay.clear()
        self._publish(fresh=True)

    # --- callbacks -------------------------------------------------------------------------

    def _on_torque(self, msg: bytes) -> None:
        """A serialized Float64MultiArray (raw subscription: only ``data`` and the stamp in
        the layout label are decoded, :func:`dpf_control.bags.cdr.decode_wheel_command`)."""
        error = None
        try:
            data, stamp, sender = cdr.decode_wheel_command(msg)
        except cdr.CdrError as err:
            data, stamp, sender, error = (), None, None, err
        if len(data) != 2 or not _is_finite(data):
            self._rejected += 1
            if self._throttle.ready('torque'):
                what = f'(undecodable: {error})' if error else str(list(data))
                self.get_logger().error(
                    f'rejected wheel_torques {what}: need 2 finite values '
                    f'[tau_right, tau_left] ({self._rejected} rejected so far)')
            return
        tau = (data[0], data[1])
        if self.stopped or not self.active:
            return
        if stamp is not None and not self._check_answer(stamp[0] * 1_000_000_000 + stamp[1],
                                                        sender):
            return
        if self._cfg.mode == 'lockstep':
            self._advance(tau)
            self._publish(fresh=True)
            return
        self._command = tau
        self._command_time = self.sim_time
        if self._timed_out_logged:
            self.get_logger().info('torque commands resumed')
            self._timed_out_logged = False

    def _check_answer(self, stamp_ns: int, sender: str | None) -> bool:
        """Whether a command stamped ``stamp_ns`` by ``sender`` is applied (lockstep: only an
        answer to the current state, the first one; realtime: any). Counts and reports the
        others, and answers from two senders to one state."""
        current = self._step * self._period_ns
        answered = stamp_ns in self._answered_by
        first = self._answered_by.get(stamp_ns)
        if not answered and stamp_ns <= current:  # (never a state still to come)
            self._answered_by[stamp_ns] = sender
            if len(self._answered_by) > ANSWERS_KEPT:
                del self._answered_by[next(iter(self._answered_by))]
        elif sender is not None and first is not None and sender != first:
            self._conflicts += 1
            applied = ('only the first answer to each state is applied' if self._lockstep
                       else 'the latest command is held')
            if self._throttle.ready('conflict'):
                self.get_logger().error(
                    f'two controllers answer the same states ({first} and {sender}, at t = '
                    f'{stamp_ns * 1e-9:.6f} s; {self._conflicts} such commands so far): '
                    f'{applied}; stop one of them')
        if not self._lockstep:
            return True
        if stamp_ns == current and not answered:
            return True
        self._ignored += 1
        if self._throttle.ready('ignored'):
            why = ('answered already' if stamp_ns == current or stamp_ns < current
                   else 'not sent yet')
            self.get_logger().warning(
                f'ignored a command for the state at t = {stamp_ns * 1e-9:.6f} s ({why}; '
                f'waiting for t = {current * 1e-9:.6f} s; {self._ignored} ignored so far)')
        return False

    @property
    def stopped(self) -> bool:
        """``stop_time`` reached: no more steps (the last state is still re-sent)."""
        stop = self._cfg.stop_time
        return stop > 0.0 and self.sim_time >= stop - 0.5 * self._cfg.control_period

    def _on_resend(self) -> None:
        """Lockstep: re-send the waiting state if nothing was published for a resend period."""
        if time.monotonic() - self._last_publish_wall >= 0.99 * self._cfg.resend_period:
            self._publish(fresh=False)

    def _on_tick(self) -> None:
        """Realtime: run the steps due by the wall clock, holding the latest torque."""
        cfg = self._cfg
        now = time.monotonic()
        if self._anchor_wall is None:  # first tick: one step is due now
            self._reanchor(now - cfg.control_period / cfg.real_time_factor, self._step)
        assert self._anchor_wall is not None
        due = self._anchor_step + int((now - self._anchor_wall) * cfg.real_time_factor
                                      / cfg.control_period) - self._step
        if due <= 0:
            return
        if due > MAX_CATCH_UP:
            if self._throttle.ready('behind'):
                self.get_logger().warning(
                    f'{due} steps behind real time; dropping them (real_time_factor too high?)')
            due = 1
            self._reanchor(now, self._step + 1)
        for _ in range(due):
            if self.stopped:
                return
            self._advance(self._held_torque())
            self._publish(fresh=True)

    def _held_torque(self) -> tuple[float, float]:
        if self._command is None:
            return (0.0, 0.0)
        if self.sim_time - self._command_time > self._cfg.command_timeout:
            if not self._timed_out_logged:
                self.get_logger().warning(
                    f'last torque command is older than command_timeout '
                    f'{self._cfg.command_timeout} s: applying zero torque until fresh '
                    'commands arrive')
                self._timed_out_logged = True
            return (0.0, 0.0)
        return self._command

    def _reanchor(self, now: float, step: int) -> None:
        self._anchor_wall = now
        self._anchor_step = step

    def _on_initialpose(self, msg: PoseWithCovarianceStamped) -> None:
        pos, q = msg.pose.pose.position, msg.pose.pose.orientation
        values = (pos.x, pos.y, q.x, q.y, q.z, q.w)
        if not _is_finite(values) or q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w < 1e-12:
            self.rejected_poses += 1
            if self._throttle.ready('initialpose'):
                self.get_logger().error(f'rejected initialpose {values}: not finite or zero '
                                        'quaternion')
            return
        yaw = yaw_from_quaternion(q.x, q.y, q.z, q.w)
        self._set_state(model.state_from_pose(pos.x, pos.y, yaw, self._cfg.robot))
        self.get_logger().info(f'robot placed at ({pos.x:.3f}, {pos.y:.3f}, {yaw:.3f}) at rest')

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        cfg = self._cfg
        self._set_state(cfg.initial_state())
        response.success = True
        response.message = (f'reset to initial_pose {list(cfg.initial_pose)} at '
                            f'{cfg.initial_speed} m/s (t = {self.sim_time:.6f} s)')
        self.get_logger().info(response.message)
        return response

    # --- parameters ------------------------------------------------------------------------

    def _parameter_values(self, changes: Sequence[Parameter] = ()) -> dict[str, Any]:
        values = {name: self.get_parameter(name).value for name in PARAMETERS}
        values.update({p.name: p.value for p in changes if p.name in PARAMETERS})
        return values

    def _validate_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Refuse run-time changes that would make the configuration invalid."""
        mine = [p for p in params if p.name in PARAMETERS]
        if not mine:
            return SetParametersResult(successful=True)
        for p in mine:
            if p.type_ == Parameter.Type.NOT_SET:
                return SetParametersResult(successful=False,
                                           reason=f'parameter {p.name} cannot be undeclared')
        try:
            build_config(self._parameter_values(mine))
        except ValueError as err:
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: list[Parameter]) -> None:
        """Apply accepted run-time changes (read-only parameters never get here)."""
        names = {p.name for p in params}
        if not names & set(PARAMETERS) or self._cfg is None:   # unconfigured: read at configure
            return
        old = self._cfg
        cfg = build_config(self._parameter_values())
        self._cfg = cfg
        if cfg.plant != old.plant:
            self._plant.set_options(cfg.plant)
        if cfg.noise != old.noise:
            self._noise = MeasurementNoise(cfg.noise)
            self._set_covariance(cfg.noise)
        # a new timer period counts from now (rclpy keeps the next call time otherwise)
        if cfg.mode == 'realtime' and cfg.real_time_factor != old.real_time_factor:
            self._reanchor(time.monotonic(), self._step)
            self._timer.timer_period_ns = round(
                cfg.control_period / cfg.real_time_factor * 1e9)
            if self.active:
                self._timer.reset()
        if cfg.mode == 'lockstep' and cfg.resend_period != old.resend_period:
            self._timer.timer_period_ns = round(cfg.resend_period * 1e9)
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
    return parser


def main(args: list[str] | None = None) -> int:
    """Entry point; ``args`` like ``sys.argv`` (program name first), as for ``rclpy.init``.

    ``--help`` prints the usage and exits 0 without initialising ROS.
    """
    argv = list(sys.argv if args is None else args)[1:]
    own = argv[:argv.index('--ros-args')] if '--ros-args' in argv else argv
    build_parser().parse_args(own)
    return run_node(SimulatorNode, args)


if __name__ == '__main__':
    sys.exit(main())
