"""Wire-level fuzzing of both nodes: random and mutated CDR bytes on every topic they subscribe,
random calls of every lifecycle and parameter service (``test/test_wire_fuzz.py``; ``make fuzz``
runs it for minutes).

The controller and the simulator run in one process, each in a namespace of its own (``/c``,
``/s``: no loop between them, each is driven by the fuzzer alone). A round publishes a burst
of random inputs (raw publishers: the bytes go out unchecked), then restores each node to
``active`` (by label: configure, activate; parameters back to their start values if configure
refuses them) and probes it with valid messages: the controller must answer a valid odometry
(a torque stamped with it) and take a valid desired speed, the simulator must put the robot at
a valid ``initialpose`` and answer a valid torque command. Throughout: no callback escapes
into the executor (the node would die), every service call is answered, the controller never
publishes a non-finite torque and the simulator never a non-finite state.

Shutdown transitions are left out of the random calls (a finalized node is meant to stay so).
"""

from __future__ import annotations

import math
import random
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import rclpy
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetAvailableStates, GetAvailableTransitions, GetState
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterValue
from rcl_interfaces.srv import (
    DescribeParameters,
    GetParameters,
    GetParameterTypes,
    ListParameters,
    SetParameters,
    SetParametersAtomically,
)
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from dpf_control.bags import cdr
from dpf_control.ros.controller_node import ControllerNode
from dpf_control.ros.qos import LATCHED
from dpf_control.ros.rosutil import spin_until
from dpf_control.ros.simulator_node import SimulatorNode

WAIT = 10.0
SHUTDOWN_IDS = {Transition.TRANSITION_UNCONFIGURED_SHUTDOWN,
                Transition.TRANSITION_INACTIVE_SHUTDOWN, Transition.TRANSITION_ACTIVE_SHUTDOWN}
LABELS = ('configure', 'activate', 'deactivate', 'cleanup', '', 'Configure', 'unconfigured',
          'active', 'error', 'transition_on_configure_success')
SPECIAL_DOUBLES = (math.nan, math.inf, -math.inf, 0.0, -0.0, 1e308, -1e308, 5e-324, 1.0, -1.0,
                   1e4, 100.0)


@dataclass
class Findings:
    """What a run did and found."""

    seed: int
    messages: int = 0
    calls: int = 0
    probes: int = 0
    rounds: int = 0
    absent: int = 0
    """Calls of a service the node does not offer in its state (unanswered, rightly)."""
    unsent: int = 0
    """Random byte strings the publishing side refused to send."""
    failures: list[str] = field(default_factory=list)

    @property
    def inputs(self) -> int:
        return self.messages + self.calls

    def summary(self) -> str:
        return (f'wire fuzz seed {self.seed}: {self.rounds} rounds, {self.inputs} inputs '
                f'({self.messages} messages, {self.calls} service calls), {self.probes} '
                f'probes ({self.unsent} byte strings refused by the sending rmw, '
                f'{self.absent} calls of a service not offered in the state), '
                f'{len(self.failures)} failures')


def _path() -> PathMsg:
    msg = PathMsg()
    msg.header.frame_id = 'odom'
    for k in range(5):
        ps = PoseStamped()
        ps.header.frame_id = 'odom'
        ps.pose.position.x = float(k)
        ps.pose.orientation.w = 1.0
        msg.poses.append(ps)
    return msg


def _odometry(sec: int, x: float = 0.0) -> bytes:
    odom = Odometry()
    odom.header.stamp.sec = sec
    odom.header.frame_id, odom.child_frame_id = 'odom', 'base_link'
    odom.pose.pose.position.x = x
    odom.pose.pose.orientation.w = 1.0
    odom.twist.twist.linear.x = 0.1
    return serialize_message(odom)


def _pose(x: float, y: float) -> bytes:
    pose = PoseWithCovarianceStamped()
    pose.header.frame_id = 'odom'
    pose.pose.pose.position.x, pose.pose.pose.position.y = x, y
    pose.pose.pose.orientation.w = 1.0
    return serialize_message(pose)


TEMPLATES: dict[str, list[bytes]] = {
    'path': [serialize_message(_path()), cdr.encode_path('odom', [(0, 0, 0), (1, 0, 0)])],
    'desired_speed': [serialize_message(Float64(data=0.5))],
    'odom': [_odometry(3, 0.5)],
    'wheel_torques': [cdr.encode_wheel_command(0.1, -0.1, 1, 0, '/c/x#1'),
                      cdr.encode_float64_array((0.5, 0.5))],
    'initialpose': [_pose(1.0, 2.0)],
}


def mutate(rng: random.Random, data: bytes) -> bytes:
    """One random change of ``data`` (CDR bytes): flips, overwritten words (lengths, doubles),
    truncation, extension, a damaged header; or bytes with no relation to it."""
    buf = bytearray(data)
    kind = rng.randrange(9)
    if kind == 0:
        return bytes(rng.getrandbits(8) for _ in range(rng.randrange(0, 600)))
    if kind == 1:
        return bytes(buf[:rng.randrange(0, len(buf) + 1)])
    if kind == 2:
        return bytes(buf + bytes(rng.getrandbits(8) for _ in range(rng.randrange(1, 64))))
    if kind == 3 and len(buf) >= 4:
        buf[:4] = bytes(rng.getrandbits(8) for _ in range(4))
        return bytes(buf)
    if kind == 4 and len(buf) > 8:
        at = 4 + 4 * rng.randrange((len(buf) - 8) // 4)
        word = rng.choice((0xFFFFFFFF, 0x7FFFFFFF, 0x80000000, rng.getrandbits(32), 0))
        buf[at:at + 4] = struct.pack('<I', word)
        return bytes(buf)
    if kind == 5 and len(buf) > 12:
        at = 4 + 8 * rng.randrange((len(buf) - 12) // 8)
        buf[at:at + 8] = struct.pack('<d', rng.choice(SPECIAL_DOUBLES))
        return bytes(buf)
    if kind == 6:
        return b''
    for _ in range(rng.randrange(1, 16)):
        if buf:
            buf[rng.randrange(len(buf))] ^= 1 << rng.randrange(8)
    return bytes(buf)


def _random_value(rng: random.Random) -> ParameterValue:
    t = rng.choice((*range(0, 10), rng.randrange(10, 256)))
    value = ParameterValue(type=t)
    value.bool_value = rng.random() < 0.5
    value.integer_value = rng.choice((0, 1, -1, 2**63 - 1, -2**63, rng.randrange(-100, 100)))
    value.double_value = rng.choice((*SPECIAL_DOUBLES, rng.uniform(-10, 10)))
    value.string_value = rng.choice(('', 'native', 'lockstep', 'realtime', 'paper', 'x' * 300,
                                     '\u00e9\u0000', 'managed'))
    value.double_array_value = [rng.choice(SPECIAL_DOUBLES) for _ in range(rng.randrange(5))]
    value.integer_array_value = [rng.randrange(-5, 5) for _ in range(rng.randrange(5))]
    value.bool_array_value = [rng.random() < 0.5 for _ in range(rng.randrange(4))]
    value.string_array_value = ['a' * rng.randrange(5) for _ in range(rng.randrange(4))]
    return value


class Fuzzer:
    """The graph: both nodes, the fuzzer's node with its raw publishers and clients."""

    def __init__(self, context: rclpy.Context, executor: Any, rng: random.Random,
                 findings: Findings) -> None:
        self.rng, self.findings, self.executor = rng, findings, executor
        self.ctl = ControllerNode(context=context, cli_args=['--ros-args', '-r', '__ns:=/c'],
                                  parameter_overrides=[Parameter('diagnostics_period',
                                                                 value=0.2)])
        self.sim = SimulatorNode(context=context, cli_args=['--ros-args', '-r', '__ns:=/s'],
                                 parameter_overrides=[Parameter('mode', value='lockstep')])
        self.node = rclpy.create_node('wire_fuzzer', context=context)
        for n in (self.ctl, self.sim, self.node):
            executor.add_node(n)
        self.start_values = {n: self._values(n) for n in (self.ctl, self.sim)}
        pub = self.node.create_publisher
        self.pubs: dict[str, list[tuple[str, Any]]] = {
            'path': [('/c/path', pub(PathMsg, '/c/path', LATCHED))],
            'desired_speed': [('/c/desired_speed', pub(Float64, '/c/desired_speed', 10))],
            'odom': [('/c/odom', pub(Odometry, '/c/odom', 10))],
            'wheel_torques': [
                ('/c/wheel_torques', pub(Float64MultiArray, '/c/wheel_torques', 10)),
                ('/s/wheel_torques', pub(Float64MultiArray, '/s/wheel_torques', 10))],
            'initialpose': [('/s/initialpose', pub(PoseWithCovarianceStamped, '/s/initialpose',
                                                   10))],
        }
        self.torques: list[cdr.WheelCommand] = []
        self.odoms: list[cdr.OdometryFields] = []
        self.node.create_subscription(Float64MultiArray, '/c/wheel_torques', self._on_torque,
                                      1000, raw=True)
        self.node.create_subscription(Odometry, '/s/odom', self._on_odom, 1000, raw=True)
        self._clients: dict[tuple[str, str], Any] = {}
        self.stamp = 10

    @staticmethod
    def _values(node: Any) -> dict[str, Any]:
        return {name: p.value for name, p in node._parameters.items()
                if not node.describe_parameter(name).read_only}

    def _on_torque(self, data: bytes) -> None:
        try:
            command = cdr.decode_wheel_command(data)
        except cdr.CdrError:
            return   # the fuzzer's own garbage
        if command.sender == self.ctl._sender:
            self.torques.append(command)
            if not all(map(math.isfinite, command.data)):
                self.fail(f'the controller published a non-finite torque {command.data}')

    def _on_odom(self, data: bytes) -> None:
        odom = cdr.decode_odometry(data)
        self.odoms.append(odom)
        if not all(map(math.isfinite, (odom.x, odom.y, odom.qz, odom.qw, odom.vx, odom.wz))):
            self.fail(f'the simulator published a non-finite state {odom}')

    def fail(self, message: str) -> None:
        if len(self.findings.failures) < 50:
            self.findings.failures.append(message)

    # --- spinning and services ------------------------------------------------------------
    def spin(self, predicate: Callable[[], bool], timeout: float) -> bool:
        try:
            return spin_until(self.executor, predicate, timeout)
        except Exception as err:   # a callback escaped into the executor: the node would die
            self.fail(f'a callback escaped into the executor: {type(err).__name__}: {err}')
            return False

    def call(self, node: str, srv_type: Any, service: str, request: Any) -> Any:
        key = (node, service)
        client = self._clients.get(key)
        if client is None:
            client = self._clients[key] = self.node.create_client(srv_type,
                                                                   f'{node}/{service}')
        if not self.spin(client.service_is_ready, 2.0):   # (~/reset: only while configured)
            self.findings.absent += 1
            return None
        self.findings.calls += 1
        future = client.call_async(request)
        if not self.spin(future.done, WAIT):
            client.remove_pending_request(future)
            if not client.service_is_ready():   # not offered in this state (~/reset while
                self.findings.absent += 1       # unconfigured): nobody to answer
                return None
            self.fail(f'{node}/{service} unanswered ({request})')
            return None
        return future.result()

    # --- random inputs --------------------------------------------------------------------
    def random_message(self) -> None:
        topic = self.rng.choice(sorted(self.pubs))
        _, pub = self.rng.choice(self.pubs[topic])
        try:
            pub.publish(mutate(self.rng, self.rng.choice(TEMPLATES[topic])))
        except Exception:   # rmw refuses to send some bytes (RCLError 'cannot publish data')
            self.findings.unsent += 1
            return
        self.findings.messages += 1

    def random_call(self) -> None:
        rng = self.rng
        node = rng.choice(('/c/dpf_controller', '/s/dpf_simulator'))
        names = [rng.choice(('', 'k_p', 'desired_speed', 'mode', 'managed', 'real_time_factor',
                             'initial_pose', 'no.such', 'diagnostics.stuck_time', 'law',
                             'x' * rng.randrange(300), 'use_sim_time'))
                 for _ in range(rng.randrange(4))]
        kind = rng.randrange(11)
        if kind == 0:
            tid = rng.choice((*range(0, 12), rng.randrange(256)))
            if tid in SHUTDOWN_IDS:
                tid = 0
            label = rng.choice(LABELS) if rng.random() < 0.5 else ''
            self.call(node, ChangeState, 'change_state', ChangeState.Request(
                transition=Transition(id=tid, label=label)))
        elif kind == 1:
            self.call(node, GetState, 'get_state', GetState.Request())
        elif kind == 2:
            self.call(node, GetAvailableStates, 'get_available_states',
                      GetAvailableStates.Request())
        elif kind == 3:
            self.call(node, GetAvailableTransitions, rng.choice(
                ('get_available_transitions', 'get_transition_graph')),
                GetAvailableTransitions.Request())
        elif kind in (4, 5):
            params = [ParameterMsg(name=n, value=_random_value(rng)) for n in names]
            self.call(node, SetParameters, 'set_parameters',
                      SetParameters.Request(parameters=params))
        elif kind == 6:
            params = [ParameterMsg(name=n, value=_random_value(rng)) for n in names]
            self.call(node, SetParametersAtomically, 'set_parameters_atomically',
                      SetParametersAtomically.Request(parameters=params))
        elif kind == 7:
            self.call(node, GetParameters, 'get_parameters', GetParameters.Request(names=names))
        elif kind == 8:
            srv = rng.choice(((DescribeParameters, 'describe_parameters'),
                              (GetParameterTypes, 'get_parameter_types')))
            self.call(node, srv[0], srv[1], srv[0].Request(names=names))
        elif kind == 9:
            self.call(node, ListParameters, 'list_parameters', ListParameters.Request(
                prefixes=names, depth=rng.choice((0, 1, 2, 2**64 - 1))))
        else:
            self.call('/s/dpf_simulator', Trigger, 'reset', Trigger.Request())

    # --- restore and probe ----------------------------------------------------------------
    def restore(self, node: Any, name: str) -> bool:
        """``node`` back to active, by its services (parameters reset if configure fails)."""
        for _ in range(4):
            state = self.call(name, GetState, 'get_state', GetState.Request())
            if state is None:
                return False
            label = state.current_state.label
            if label == 'active':
                return True
            step = {'unconfigured': 'configure', 'inactive': 'activate'}.get(label)
            if step is None:
                self.fail(f'{name} in state {label!r}')
                return False
            done = self.call(name, ChangeState, 'change_state',
                             ChangeState.Request(transition=Transition(label=step)))
            if done is not None and not done.success and step == 'configure':
                start = self.start_values[node]
                node.set_parameters([Parameter(k, value=v) for k, v in start.items()
                                     if node.get_parameter(k).value != v])
        self.fail(f'{name} could not be brought back to active')
        return False

    def probe(self) -> None:
        """Valid messages after the garbage: each must be taken or answered."""
        self.findings.probes += 1
        if self.restore(self.ctl, '/c/dpf_controller'):
            # the garbage may have changed the path: a valid one, then a fresh odometry
            self.pubs['path'][0][1].publish(TEMPLATES['path'][0])
            if not self.spin(lambda: self.ctl._answerer is not None
                             and self.ctl._answerer.has_path, WAIT):
                self.fail('the controller took no valid path after the garbage')
            self.stamp += 1
            stamp = self.stamp
            speed = round(self.rng.uniform(0.1, 0.9), 3)
            self.pubs['desired_speed'][0][1].publish(serialize_message(Float64(data=speed)))
            self.pubs['odom'][0][1].publish(_odometry(stamp, 0.2))
            if not self.spin(lambda: any(c.stamp == (stamp, 0) for c in self.torques), WAIT):
                self.fail(f'a valid odometry (stamp {stamp}) was not answered after garbage')
            if not self.spin(lambda: self.ctl.desired_speed == speed, WAIT):
                self.fail(f'a valid desired speed {speed} was not taken after garbage '
                          f'(speed {self.ctl.desired_speed})')
        if self.restore(self.sim, '/s/dpf_simulator'):
            x, y = round(self.rng.uniform(-5, 5), 3), round(self.rng.uniform(-5, 5), 3)
            self.pubs['initialpose'][0][1].publish(_pose(x, y))
            if not self.spin(lambda: bool(self.odoms) and abs(self.odoms[-1].x - x) < 1e-6
                             and abs(self.odoms[-1].y - y) < 1e-6, WAIT):
                self.fail(f'a valid initialpose ({x}, {y}) was not taken after garbage')
            last = self.sim.step_count
            sec, nanosec = divmod(self.sim._sim.stamp_ns, 1_000_000_000)
            self.pubs['wheel_torques'][1][1].publish(
                cdr.encode_wheel_command(0.0, 0.0, sec, nanosec, '/c/probe#1'))
            if not self.spin(lambda: self.sim.step_count > last, WAIT):
                self.fail('a valid torque command was not answered after garbage')

    def round(self, size: int) -> None:
        for _ in range(size):
            if self.rng.random() < 0.8:
                self.random_message()
                if self.rng.random() < 0.3:
                    self.spin(lambda: False, 0.002)
            else:
                self.random_call()
        self.spin(lambda: False, 0.05)
        self.probe()
        self.findings.rounds += 1

    def close(self) -> None:
        for n in (self.node, self.ctl, self.sim):
            self.executor.remove_node(n)
            n.destroy_node()


def run(context: rclpy.Context, executor: Any, seconds: float, seed: int,
        round_size: int = 60) -> Findings:
    """Fuzz for ``seconds`` wall seconds (at least one round) with ``seed``."""
    findings = Findings(seed)
    fuzzer = Fuzzer(context, executor, random.Random(seed), findings)
    try:
        fuzzer.probe()     # the nodes answer before any garbage
        deadline = time.monotonic() + seconds
        while True:
            fuzzer.round(round_size)
            if time.monotonic() >= deadline or len(findings.failures) >= 50:
                break
    finally:
        fuzzer.close()
    return findings
