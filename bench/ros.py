"""ROS benchmarks (``make bench``): the closed loop on real topics, recording, replay, the demo.

:data:`BENCHMARKS` are functions returning :class:`bench.Row` (the format of ``bench``);
:func:`rows` runs them all and returns the rows as JSON-ready dicts. Absolute numbers depend
on the machine and on what else runs on it, so each subject is compared with a baseline
measured in the same run, in the same configuration, alternately with the subject (``REPS``
times each; a value is the median of ``WINDOWS`` windows of ``WINDOW`` s).

- ``ros.closed_loop.*``: the simulator and the controller node in lockstep on ``/odom`` and
  ``/wheel_torques`` (control period 0.01 s, default parameters, a 500 m line at 1 m/s), in one
  process on one EventsExecutor, and in two (the controller as ``python -m
  dpf_control.ros.controller_node``): control cycles per wall second and the real-time factor.
  Baseline: a bare rclpy ping-pong in the same configuration: an Odometry out, a Float64MultiArray
  back, typed messages built per message and no work, as a naive pair of nodes would do. Each run
  is checked to be one lockstep chain (its final state is the pure closed loop's).
  ``ros.ping_pong_raw.*``: the true floor of such a loop, pre-serialised bytes on raw subscriptions
  (only the 4-byte stamp patched in and read back), one process and two; and
  ``ros.closed_loop.*.vs_raw``: the closed loop's cycles/s as a fraction of it.
- ``ros.recorder.*``: :class:`~dpf_control.ros.recorder.RecorderNode` with ``all_topics`` in the
  process of the one-process loop, as ``dpf_run`` and ``make demo`` record (the nodes'
  topics handed over by their taps, the others subscribed): messages recorded of published
  per topic (published: the distinct stamps ``0 .. steps`` of the simulator's topics, the
  controller's step counter for its own), and the slow-down of the loop, against that of the
  recorder subscribed to every topic over DDS. ``ros.recorder.subscribed.*``: the latter's
  losses and slow-down, against the slow-down that no-op raw subscriptions to the same topics
  cause (the floor: rclpy's delivery alone).
- ``ros.mcap_write``: :class:`~dpf_control.bags.writer.BagRecorder` writing pre-serialised Odometry
  bytes (in batches, as the recorder does, and one by one; ``.zstd``, ``.lz4``: in batches
  with compressed chunks), against rosbags' ``Writer`` alone.
- ``ros.bag_info``: ``dpf_bag info``'s reading of a 200k-message bag from its summary,
  against the full scan of the same file without one.
- ``ros.replay.*``: :class:`~dpf_control.ros.player.Player` on a 100 Hz Odometry bag to a raw
  subscriber in the same process: arrival-time error at rate 1 (the median offset removed),
  and the highest rate of 1, 2, 5, 10, ... at which a play ends within 5 % of its scheduled
  duration (the scheduled end plus the lateness of the last message).
- ``ros.path_switch.*``: a controller node fed odometry at 100 Hz (wall) takes a new path:
  wall seconds from the path message to the first torque on it, for 100,000 dense poses and
  100,000 sparse poses (one arc each), against a 400-segment path; the fraction of odometry
  answered meanwhile (and the longest gap without torque); the fraction answered while the
  400-segment path is re-sent at 10 Hz, against none sent.
- ``ros.demo``: wall time of ``python -m dpf_control.tools.demo --out TMP``, the runs of ``make
  demo`` after set-up; ``DPF_BENCH_DEMO=0`` (or ``rows(with_demo=False)``) skips it.

``python -m bench.ros [loop|recorder|mcap|info|replay|path|demo ...]`` prints the table of
these alone.
"""

from __future__ import annotations

import itertools
import math
import os
import signal
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from bench import Benchmark, Row

__all__ = ['BENCHMARKS', 'bag_info', 'closed_loop', 'demo', 'mcap_write', 'path_switch',
           'recorder', 'replay', 'rows']

ROOT = Path(__file__).resolve().parents[1]
PERIOD = 0.01
"""Control period of the closed loop (s)."""
WINDOW = 0.4
"""Wall seconds of one measurement window."""
WINDOWS = 3
"""Windows per graph; their median is one repetition's value."""
REPS = 2
"""Repetitions of each configuration (alternating subject and baseline)."""
WARMUP = 0.2
"""Wall seconds of running before the first window."""
START_TIMEOUT = 15.0
"""Wall seconds for a graph to start running (discovery, child start-up)."""
TARGET_RATIO = 0.5
"""The closed loop must reach this fraction of the bare ping-pong's round trips."""
TARGET_SLOWDOWN = 20.0
"""Most slow-down (%) of the loop that recording may cause."""
DEMO_LIMIT = 60.0
"""Wall seconds ``make demo`` (after set-up) must stay under."""
BAG_RATE = 100
"""Messages per second of the replay bag."""
REPLAY_RATES = (1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000)
REPLAY_SCHEDULE = 0.5
"""Scheduled wall duration (s) of each play of the rate search."""
REPLAY_SLACK = 0.05
"""A play is sustained when it ends within this fraction of its scheduled duration."""
_MEASURED = f'median of {REPS} graphs x {WINDOWS} windows of {WINDOW:g} s'


# --- a ROS graph for one measurement ----------------------------------------------------------

def domain_id() -> int:
    """The ROS domain of this benchmark run (``DPF_BENCH_DOMAIN``, else from the pid)."""
    return int(os.environ.get('DPF_BENCH_DOMAIN', 1 + os.getpid() % 200))


def _child_env() -> dict[str, str]:
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id())
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONPATH'] = os.pathsep.join(filter(None, [str(ROOT), env.get('PYTHONPATH')]))
    return env


class Graph:
    """A fresh context, one executor, nodes in this process and child processes."""

    def __init__(self) -> None:
        import rclpy

        from dpf_control.ros.rosutil import make_executor

        os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        self.context = rclpy.Context()
        rclpy.init(args=['--ros-args', '--log-level', 'warn'], context=self.context,
                   domain_id=domain_id())
        self.executor = make_executor(self.context)
        self.nodes: list[Any] = []
        self.children: list[subprocess.Popen[bytes]] = []

    def add(self, node: Any) -> Any:
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def spawn(self, module: str, *ros_args: str, args: tuple[str, ...] = ()) -> None:
        """Start ``python -m module *args --ros-args --log-level warn *ros_args``."""
        self.children.append(subprocess.Popen(
            [sys.executable, '-m', module, *args, '--ros-args', '--log-level', 'warn',
             *ros_args],
            cwd=ROOT,
            env=_child_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE))

    def check_children(self) -> None:
        for child in self.children:
            if child.poll() is not None:
                err = child.stderr.read().decode(errors='replace') if child.stderr else ''
                raise RuntimeError(f'{child.args} exited with {child.returncode}: {err}')

    def wait(self, predicate: Callable[[], bool], timeout: float = START_TIMEOUT) -> None:
        """Spin until ``predicate()``; ``RuntimeError`` after ``timeout`` or a dead child."""
        deadline = time.monotonic() + timeout
        while not predicate():
            self.check_children()
            if time.monotonic() > deadline:
                raise RuntimeError(f'benchmark graph did not start within {timeout:g} s')
            self.executor.spin_once(timeout_sec=0.05)

    def spin_for(self, duration: float) -> None:
        end = time.perf_counter() + duration
        while time.perf_counter() < end:
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        for child in self.children:
            if child.poll() is None:
                child.send_signal(signal.SIGINT)
        for child in self.children:
            try:
                child.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait()
        for node in self.nodes:
            self.executor.remove_node(node)
            node.destroy_node()
        self.executor.shutdown(timeout_sec=1.0)
        self.context.try_shutdown()


@contextmanager
def graph() -> Iterator[Graph]:
    g = Graph()
    try:
        yield g
    finally:
        g.close()


def measure_rate(g: Graph, counter: Callable[[], int], windows: int = WINDOWS,
                 window: float = WINDOW) -> float:
    """Median over ``windows`` of counted events per wall second, after a warm-up."""
    g.wait(lambda: counter() >= 50)
    g.spin_for(WARMUP)
    rates = []
    for _ in range(windows):
        c0, t0 = counter(), time.perf_counter()
        g.spin_for(window)
        rates.append((counter() - c0) / (time.perf_counter() - t0))
        g.check_children()
    return statistics.median(rates)


# --- the bare ping-pong -------------------------------------------------------------------------

def _odom_side(**kwargs: Any) -> Any:
    """Simulator side of the ping-pong: a new Odometry for every Float64MultiArray.

    Like the lockstep simulator it re-sends the waiting message every 0.1 s while idle; unlike
    it, it steps only for the answer to its latest message (the answer echoes the stamp), so
    that answers delayed while the graph matches cannot start a second chain.
    """
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    from dpf_control.bags.topics import STREAM_DEPTH

    class OdomSide(Node):
        def __init__(self) -> None:
            super().__init__('bench_odom_side', **kwargs)
            self.count = 0
            self._last = -math.inf
            self._pub = self.create_publisher(Odometry, '/odom', STREAM_DEPTH)
            self.create_subscription(Float64MultiArray, '/wheel_torques', self._on_torque,
                                     STREAM_DEPTH)
            self.create_timer(0.1, self._kick)

        def _on_torque(self, msg: Float64MultiArray) -> None:
            if msg.data[0] != self.count:
                return
            self.count += 1
            self._send()

        def _send(self) -> None:
            odom = Odometry()
            odom.header.stamp.sec = self.count
            odom.header.frame_id = 'odom'
            odom.child_frame_id = 'base_link'
            odom.pose.pose.orientation.w = 1.0
            self._pub.publish(odom)
            self._last = time.monotonic()

        def _kick(self) -> None:
            if time.monotonic() - self._last > 0.09:
                self._send()

    return OdomSide()


def _torque_side(**kwargs: Any) -> Any:
    """Controller side of the ping-pong: a new Float64MultiArray for every Odometry."""
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    from dpf_control.bags.topics import STREAM_DEPTH

    class TorqueSide(Node):
        def __init__(self) -> None:
            super().__init__('bench_torque_side', **kwargs)
            self.count = 0
            self._pub = self.create_publisher(Float64MultiArray, '/wheel_torques', STREAM_DEPTH)
            self.create_subscription(Odometry, '/odom', self._on_odom, STREAM_DEPTH)

        def _on_odom(self, msg: Odometry) -> None:
            self.count += 1
            self._pub.publish(Float64MultiArray(data=[float(msg.header.stamp.sec), 0.0]))

    return TorqueSide()


def _raw_templates() -> tuple[bytes, bytes, int]:
    """Serialised Odometry (stamp.sec at byte 4) and Float64MultiArray ``[0, 0]`` messages,
    and the offset of the array's first double."""
    from dpf_control.bags import cdr
    odom = cdr.OdometryEncoder('odom', 'base_link').encode(
        0, 0, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0), (0.0,) * 6)
    marker = 12345.678
    torque = cdr.encode_float64_array((marker, 0.0))
    return bytes(odom), torque, torque.find(struct.pack('<d', marker))


def _raw_odom_side(**kwargs: Any) -> Any:
    """:func:`_odom_side` on bytes: the answer's first double is read, the count patched into
    the pre-serialised Odometry's stamp."""
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    from dpf_control.bags.topics import STREAM_DEPTH

    odom, _, offset = _raw_templates()

    class RawOdomSide(Node):
        def __init__(self) -> None:
            super().__init__('bench_raw_odom_side', **kwargs)
            self.count = 0
            self._last = -math.inf
            self._buf = bytearray(odom)
            self._pub = self.create_publisher(Odometry, '/odom', STREAM_DEPTH)
            self.create_subscription(Float64MultiArray, '/wheel_torques', self._on_torque,
                                     STREAM_DEPTH, raw=True)
            self.create_timer(0.1, self._kick)

        def _on_torque(self, msg: bytes) -> None:
            if struct.unpack_from('<d', msg, offset)[0] != self.count:
                return
            self.count += 1
            self._send()

        def _send(self) -> None:
            struct.pack_into('<i', self._buf, 4, self.count)
            self._pub.publish(bytes(self._buf))
            self._last = time.monotonic()

        def _kick(self) -> None:
            if time.monotonic() - self._last > 0.09:
                self._send()

    return RawOdomSide()


def _raw_torque_side(**kwargs: Any) -> Any:
    """:func:`_torque_side` on bytes: the stamp read, patched into a pre-serialised answer."""
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    from dpf_control.bags.topics import STREAM_DEPTH

    _, torque, offset = _raw_templates()

    class RawTorqueSide(Node):
        def __init__(self) -> None:
            super().__init__('bench_raw_torque_side', **kwargs)
            self.count = 0
            self._buf = bytearray(torque)
            self._pub = self.create_publisher(Float64MultiArray, '/wheel_torques', STREAM_DEPTH)
            self.create_subscription(Odometry, '/odom', self._on_odom, STREAM_DEPTH, raw=True)

        def _on_odom(self, msg: bytes) -> None:
            self.count += 1
            struct.pack_into('<d', self._buf, offset, float(struct.unpack_from('<i', msg, 4)[0]))
            self._pub.publish(bytes(self._buf))

    return RawTorqueSide()


def raw_ping_pong_rate(processes: bool) -> float:
    """Round trips per wall second of the raw-bytes ping-pong (the floor of the loop)."""
    with graph() as g:
        side = g.add(_raw_odom_side(context=g.context))
        if processes:
            g.spawn('bench.ros', args=('--raw',))
        else:
            g.add(_raw_torque_side(context=g.context))
        return measure_rate(g, lambda: side.count)


def ping_pong_rate(processes: bool) -> float:
    """Round trips per wall second of the bare ping-pong (the torque side as a process)."""
    with graph() as g:
        side = g.add(_odom_side(context=g.context))
        if processes:
            g.spawn('bench.ros')
        else:
            g.add(_torque_side(context=g.context))
        return measure_rate(g, lambda: side.count)


# --- the closed loop ------------------------------------------------------------------------

PATH_SPEC = 'start 0 0 0; line 500'
"""The path of the closed loop: long enough for every measurement at 1 m/s."""
ATTEMPTS = 3
"""Runs of a closed-loop measurement before a broken lockstep is an error."""


def _simulator(g: Graph, tap: Any = None, **params: Any) -> Any:
    from rclpy.parameter import Parameter

    from dpf_control.ros.simulator_node import SimulatorNode

    overrides = [Parameter('control_period', value=PERIOD)]
    overrides += [Parameter(k, value=v) for k, v in params.items()]
    return g.add(SimulatorNode(context=g.context, tap=tap, parameter_overrides=overrides))


def _matched(node: Any, publishes: str, subscribes: str) -> bool:
    """``node``'s publisher of ``publishes`` and subscription of ``subscribes`` are matched."""
    pubs = [p for p in node.publishers if p.topic_name == publishes]
    subs = [s for s in node.subscriptions if s.topic_name == subscribes]
    return bool(pubs and subs and all(p.get_subscription_count() for p in pubs)
                and all(s.get_publisher_count() for s in subs))


def start_loop(g: Graph, processes: bool,
               ready: Callable[[Any], bool] = lambda _sim: True, tap: Any = None) -> Any:
    """Simulator here, controller here or as a process (``python -m
    dpf_control.ros.controller_node``), the
    path sent; returns the simulator once the loop runs, as one chain.

    The controller answers every odometry it gets, re-sent copies too, and the simulator steps
    for every torque: copies that queue up while the controller is busy (taking a path: ~50 ms
    for this one, mostly its markers) or answers that arrive late (discovery is one-sided for a
    while across processes) start further chains, which run in parallel and make the loop
    faster than lockstep and no longer deterministic. So: the path first (done when its markers
    arrive), then the simulator without re-sends until both of its ends are matched, then one
    re-send starts the loop. :func:`check_lockstep` verifies the result. ``ready(sim)``: more
    to wait for before the start (other subscribers matched). ``tap``: given to the nodes in
    this process.
    """
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from visualization_msgs.msg import MarkerArray

    from dpf_control.core.paths.pathspec import parse_spec_text
    from dpf_control.ros.controller_node import ControllerNode
    from dpf_control.ros.path_message import to_message
    from dpf_control.ros.qos import LATCHED

    if processes:
        g.spawn('dpf_control.ros.controller_node')
    else:
        g.add(ControllerNode(context=g.context, tap=tap))
    markers: list[bytes] = []
    probe = g.add(Node('bench_path', context=g.context))
    probe.create_subscription(MarkerArray, '/dpf_controller/markers', markers.append, LATCHED,
                              raw=True)
    msg = to_message(parse_spec_text(PATH_SPEC), 'odom', None)
    probe.create_publisher(type(msg), '/path', LATCHED).publish(msg)
    g.wait(lambda: bool(markers))
    sim = _simulator(g, tap, resend_period=1000.0)
    g.wait(lambda: _matched(sim, '/odom', '/wheel_torques') and ready(sim))
    sim.set_parameters([Parameter('resend_period', value=0.1)])
    g.wait(lambda: sim.step_count > 0)
    return sim


def check_lockstep(g: Graph, sim: Any) -> bool:
    """Stop the simulator; whether its state is that of the pure closed loop (one chain)."""
    from rclpy.parameter import Parameter

    from dpf_control.core.loop import closed_loop
    from dpf_control.core.nodes.controller_params import DEFAULTS, config_from_values
    from dpf_control.core.paths.pathspec import parse_spec_text
    from dpf_sim import model
    sim.set_parameters([Parameter('stop_time', value=sim.sim_time + 2 * PERIOD)])
    g.wait(lambda: sim.stopped)
    config = config_from_values(dict(DEFAULTS))
    trace = closed_loop.run(parse_spec_text(PATH_SPEC), config, duration=sim.sim_time,
                            period=PERIOD, substeps=sim.config.substeps)
    x, y, _ = model.base_pose(sim.state, sim.config.robot)
    return math.hypot(x - trace.x[-1], y - trace.y[-1]) < 1e-6


def closed_loop_rate(processes: bool) -> float:
    """Control cycles per wall second of simulator + controller in lockstep."""
    for _ in range(ATTEMPTS):
        with graph() as g:
            sim = start_loop(g, processes)
            rate = measure_rate(g, lambda sim=sim: sim.step_count)
            if check_lockstep(g, sim):
                return rate
    raise RuntimeError(f'the lockstep loop ran several chains in {ATTEMPTS} attempts')


def _alternate(subject: Callable[[], float], baseline: Callable[[], float],
               reps: int = REPS) -> tuple[float, float]:
    """Medians of ``subject()`` and ``baseline()`` called alternately ``reps`` times each."""
    a, b = [], []
    for _ in range(reps):
        b.append(baseline())
        a.append(subject())
    return statistics.median(a), statistics.median(b)


def closed_loop() -> list[Row]:
    """Cycles/s and real-time factor in one and two processes, against the bare ping-pong."""
    out = []
    for processes, key, label in ((False, 'one_process', 'one process, one EventsExecutor'),
                                  (True, 'two_processes', 'simulator and controller in two '
                                   'processes')):
        loops, bares, raws = [], [], []
        for _ in range(REPS):
            raws.append(raw_ping_pong_rate(processes))
            bares.append(ping_pong_rate(processes))
            loops.append(closed_loop_rate(processes))
        loop, bare, raw = (statistics.median(x) for x in (loops, bares, raws))
        out += [
            Row(f'ros.ping_pong_raw.{key}', raw, 'round trips/s', None, '', None,
                f'{label}; pre-serialised bytes on raw subscriptions: the floor; {_MEASURED}'),
            Row(f'ros.ping_pong.{key}', bare, 'round trips/s', raw, '', None,
                f'{label}; typed Odometry -> typed Float64MultiArray, no work; {_MEASURED}'),
            Row(f'ros.closed_loop.{key}', loop, 'cycles/s', bare, f'ratio >= {TARGET_RATIO}',
                loop / bare >= TARGET_RATIO, f'{label}; baseline: ros.ping_pong.{key}'),
            Row(f'ros.closed_loop.{key}.vs_raw', loop / raw, 'ratio', None, '', None,
                f'{label}; closed loop cycles/s over ros.ping_pong_raw.{key}'),
            Row(f'ros.closed_loop.{key}.rtf', loop * PERIOD, 'sim s/wall s', None, '', None,
                f'real-time factor at control period {PERIOD:g} s'),
        ]
    return out


# --- the recorder ---------------------------------------------------------------------------

RECORDED = ('/odom', '/joint_states', '/clock', '/wheel_torques', '/dpf_controller/state')


def _no_op_subscriber(g: Graph) -> Any:
    """Raw subscriptions to the package's topics that do nothing: rclpy's delivery alone."""
    from rclpy.node import Node

    from dpf_control.bags import topics as tp
    from dpf_control.bags.record_options import DEFAULT_DEPTH
    from dpf_control.ros.qos import qos_profile
    from dpf_control.ros.rosutil import message_class

    node = g.add(Node('bench_no_op', context=g.context))
    for spec in tp.DEFAULT_TOPICS:
        node.create_subscription(message_class(spec.msgtype), spec.name, lambda _data: None,
                                 qos_profile(spec, depth=DEFAULT_DEPTH), raw=True)
    return node


def recorded_loop(kind: str, bag: Path) -> tuple[float, dict[str, tuple[int, int]]]:
    """Cycles/s of the one-process loop with ``kind`` = ``none``, ``no-op`` (subscriptions),
    ``subscribed`` (a recorder subscribed to all topics) or ``tap`` (the recorder as
    ``dpf_run`` uses it: the nodes' topics from their taps, the rest subscribed); for the
    recorders ``{topic: (published, recorded)}``."""
    from rclpy.parameter import Parameter

    from dpf_control.bags.record_options import RecordOptions
    from dpf_control.ros.recorder import RecorderNode
    from dpf_control.ros.runner import IN_PROCESS, recorded_stamps

    with graph() as g:
        listener, tap = None, None
        if kind == 'subscribed':
            listener = g.add(RecorderNode(RecordOptions(bag, all_topics=True),
                                          context=g.context))
        elif kind == 'tap':
            listener = g.add(RecorderNode(
                RecordOptions(bag, all_topics=True, in_process=IN_PROCESS), context=g.context))
            tap = listener.record
        elif kind == 'no-op':
            listener = _no_op_subscriber(g)

        def ready(sim: Any) -> bool:  # the listener is matched on every recorded topic
            if listener is None or tap is not None:
                return True
            return (all(p.get_subscription_count() >= (2 if p.topic_name == '/odom' else 1)
                        for p in sim.publishers if p.topic_name in RECORDED)
                    and all(s.get_publisher_count() for s in getattr(
                        listener, 'recording_subscriptions', listener.subscriptions)
                            if s.topic_name in RECORDED))

        sim = start_loop(g, processes=False, ready=ready, tap=tap)
        ctl = next(n for n in g.nodes if n.get_name() == 'dpf_controller')
        # From here on the loop never waits: no re-sends, so every stamp is published once.
        sim.set_parameters([Parameter('resend_period', value=1000.0)])
        rate = measure_rate(g, lambda: sim.step_count)
        if kind not in ('subscribed', 'tap'):
            return rate, {}
        sim.set_parameters([Parameter('stop_time', value=sim.sim_time + 2 * PERIOD)])
        g.wait(lambda: sim.stopped)
        g.spin_for(0.3)  # the last messages reach the recorder
        summary = listener.close()
        if summary.dropped:
            raise RuntimeError(f'the recorder dropped {summary.dropped} messages')
        steps = sim.step_count
        decimation = int(ctl.get_parameter('state_decimation').value)
        counts = {topic: (steps + 1, len(recorded_stamps(bag, topic)))
                  for topic in ('/odom', '/joint_states', '/clock')}
        counts['/wheel_torques'] = (ctl.steps, summary.received['/wheel_torques'])
        counts['/dpf_controller/state'] = (ctl.steps // decimation,
                                           summary.received['/dpf_controller/state'])
        return rate, counts


def recorder() -> list[Row]:
    """Messages lost per topic and the loop's slow-down with the recorder attached."""
    rates: dict[str, list[float]] = {'none': [], 'tap': [], 'no-op': [], 'subscribed': []}
    counts: dict[str, dict[str, tuple[int, int]]] = {}
    with tempfile.TemporaryDirectory(prefix='dpf_bench_') as tmp:
        for i in range(REPS):
            for kind, values in rates.items():
                rate, got = recorded_loop(kind, Path(tmp) / f'{kind}{i}')
                values.append(rate)
                if got:
                    counts[kind] = got
    bare, tap, floor, dds = (statistics.median(rates[k])
                             for k in ('none', 'tap', 'no-op', 'subscribed'))
    slowdown = 100.0 * (1.0 - tap / bare)
    dds_slowdown = 100.0 * (1.0 - dds / bare)
    out = [Row(f'ros.recorder.recorded.{topic.strip("/").replace("/", ".")}', recorded,
               'msgs', published, 'ratio == 1 (none lost)', recorded == published,
               f'{topic}: recorded of published in the last recorded run')
           for topic, (published, recorded) in counts['tap'].items()]
    lost = sum(p - r for p, r in counts['subscribed'].values())
    out += [
        Row('ros.recorder.loop', tap, 'cycles/s', bare, '', None,
            f'one-process loop recorded as dpf_run does (RecorderNode(all_topics), the nodes\' '
            f'topics from their taps); baseline: without; {_MEASURED}'),
        Row('ros.recorder.slowdown', slowdown, '%', dds_slowdown,
            f'< {TARGET_SLOWDOWN:g}', slowdown < TARGET_SLOWDOWN,
            '1 - recorded/unrecorded cycles/s; baseline: the same for the recorder subscribed '
            'to all topics over DDS'),
        Row('ros.recorder.subscribed.lost', lost, 'msgs', None, '', None,
            'the recorder subscribed to all topics over DDS: messages not recorded, 5 topics'),
        Row('ros.recorder.subscribed.slowdown', dds_slowdown, '%',
            100.0 * (1.0 - floor / bare), '', None,
            f'the same; baseline: the slow-down of no-op raw subscriptions to the same topics '
            f'({floor:.0f} cycles/s), the cost of delivery alone'),
    ]
    return out


def _odom_bytes() -> bytes:
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message

    odom = Odometry()
    odom.header.frame_id, odom.child_frame_id = 'odom', 'base_link'
    odom.pose.pose.orientation.w = 1.0
    return bytes(serialize_message(odom))


def _odom_variants(count: int = 1000) -> list[bytes]:
    """Distinct Odometry messages (random pose and twist, the simulator's fixed covariances):
    data that compresses as a recorded run does, not as a run of zeros."""
    import random

    from dpf_control.bags.cdr import OdometryEncoder

    encoder = OdometryEncoder('odom', 'base_link')
    encoder.set_covariance([1e-4] * 36, [1e-4] * 36)
    rng = random.Random(7)
    return [encoder.encode(i // 100, (i % 100) * 10_000_000,
                           [rng.uniform(-50.0, 50.0) for _ in range(7)],
                           [rng.uniform(-2.0, 2.0) for _ in range(6)]) for i in range(count)]


def mcap_write(n: int = 50_000) -> list[Row]:
    """Messages/s written by BagRecorder (pre-serialised Odometry), against rosbags' Writer:
    in batches as :class:`~dpf_control.ros.recorder.RecorderNode` writes, one by one, and in
    batches with zstd and lz4 chunk compression."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from dpf_control.bags.record_options import DEFAULT_BATCH
    from dpf_control.bags.typestore import jazzy_typestore
    from dpf_control.bags.writer import BagRecorder

    variants = _odom_variants()
    data = variants[0]
    m = len(variants)
    typestore = jazzy_typestore()

    def ours(path: Path, batch: int, compression: str = '') -> tuple[float, int]:
        t0 = time.perf_counter()
        with BagRecorder(path, typestore=typestore, compression=compression) as rec:
            rec.add_topic('/odom', 'nav_msgs/msg/Odometry')
            if batch == 1:
                write = rec.write
                for i in range(n):
                    write('/odom', i * 10_000_000, variants[i % m])
            else:
                for k in range(0, n, batch):
                    rec.write_many([('/odom', i * 10_000_000, variants[i % m])
                                    for i in range(k, min(n, k + batch))])
        rate = n / (time.perf_counter() - t0)
        return rate, sum(f.stat().st_size for f in path.glob('*.mcap'))

    def plain(path: Path) -> float:
        t0 = time.perf_counter()
        writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        writer.open()
        conn = writer.add_connection('/odom', 'nav_msgs/msg/Odometry', typestore=typestore)
        write = writer.write
        for i in range(n):
            write(conn, i * 10_000_000, variants[i % m])
        writer.close()
        return n / (time.perf_counter() - t0)

    kinds = ('batched', 'single', 'zstd', 'lz4')
    rates: dict[str, list[float]] = {k: [] for k in kinds}
    sizes: dict[str, int] = {}
    with tempfile.TemporaryDirectory(prefix='dpf_bench_') as tmp:
        base = []
        for i in range(3):
            base.append(plain(Path(tmp) / f'plain{i}'))
            for kind in kinds:
                rate, size = ours(Path(tmp) / f'{kind}{i}', 1 if kind == 'single' else
                                  DEFAULT_BATCH, kind if kind in ('zstd', 'lz4') else '')
                rates[kind].append(rate)
                sizes[kind] = size
    baseline = statistics.median(base)
    note = (f'{n} distinct Odometry of {len(data)} B, open to close, file on disk (the '
            'write to disk is part of it); median of 3; baseline: rosbags Writer alone')

    def size_note(kind: str) -> str:
        return f'{sizes[kind] / 2**20:.2f} MiB on disk'

    return [Row('ros.mcap_write', statistics.median(rates['batched']), 'msgs/s', baseline,
                '', None, f'write_many, batches of {DEFAULT_BATCH} (as the recorder), '
                f'uncompressed, {size_note("batched")}; {note}'),
            Row('ros.mcap_write.single', statistics.median(rates['single']), 'msgs/s',
                baseline, '', None, f'write, one by one; {note}'),
            Row('ros.mcap_write.zstd', statistics.median(rates['zstd']), 'msgs/s', baseline,
                '', None, f'as ros.mcap_write with zstd chunks, {size_note("zstd")}; {note}'),
            Row('ros.mcap_write.lz4', statistics.median(rates['lz4']), 'msgs/s', baseline,
                '', None, f'as ros.mcap_write with lz4 chunks, {size_note("lz4")}; {note}')]


def bag_info(n: int = 200_000) -> list[Row]:
    """``dpf_bag info``'s reading (:func:`~dpf_control.bags.bag_summary.describe_bag`, summary
    section only) of a bag of ``n`` Odometry, against the scan it falls back to without a
    summary (every record read)."""
    from dpf_control.bags.bag_summary import describe_bag
    from dpf_control.bags.metadata import mcap_path
    from dpf_control.bags.writer import BagRecorder

    data = _odom_bytes()
    with tempfile.TemporaryDirectory(prefix='dpf_bench_') as tmp:
        bag = Path(tmp) / 'big'
        with BagRecorder(bag) as rec:
            rec.add_topic('/odom', 'nav_msgs/msg/Odometry')
            for k in range(0, n, 1000):
                rec.write_many([('/odom', i * 10_000_000, data) for i in range(k, k + 1000)])
        unclosed = Path(tmp) / 'unclosed'
        unclosed.mkdir()
        raw = mcap_path(bag).read_bytes()
        (unclosed / 'unclosed.mcap').write_bytes(raw[:-100])  # no footer: no summary
        size = len(raw)
        fast, slow = [], []
        for _ in range(3):
            t0 = time.perf_counter()
            describe_bag(bag)
            fast.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            describe_bag(unclosed)
            slow.append(time.perf_counter() - t0)
    return [Row('ros.bag_info', statistics.median(fast) * 1e3, 'ms',
                statistics.median(slow) * 1e3, '', None,
                f'describe_bag of {n} Odometry ({size / 2**20:.0f} MiB), summary section only; '
                'baseline: the full scan of the same file without a summary; median of 3')]


# --- replay ---------------------------------------------------------------------------------

def _write_odom_bag(path: Path, n: int) -> None:
    from dpf_control.bags.bag_qos import make_qos
    from dpf_control.bags.writer import BagRecorder

    data = _odom_bytes()
    step = 1_000_000_000 // BAG_RATE
    with BagRecorder(path) as rec:
        rec.add_topic('/odom', 'nav_msgs/msg/Odometry', qos=[make_qos()])
        for k in range(n):
            rec.write('/odom', 100_000_000_000 + k * step, data)


def play(bag: Path, rate: float) -> tuple[Any, list[int]]:
    """Play ``bag`` at ``rate`` to a raw subscriber here; the stats and the arrival times."""
    from nav_msgs.msg import Odometry
    from rclpy.node import Node

    from dpf_control.ros.player import Player
    from dpf_control.ros.qos import qos_profile

    arrivals: list[int] = []
    with graph() as g:
        player = g.add(Player(bag, rate=rate, context=g.context))
        sink = g.add(Node('bench_sink', context=g.context))
        sub = sink.create_subscription(Odometry, '/odom',
                                       lambda _data: arrivals.append(time.monotonic_ns()),
                                       qos_profile('/odom', depth=1000), raw=True)
        if not player.wait_for_subscribers(g.executor, START_TIMEOUT):
            raise RuntimeError('replay: no subscriber')
        g.wait(lambda: sub.get_publisher_count() > 0)
        stats = player.play(g.executor)
        g.spin_for(0.1)
        return stats, arrivals


def replay() -> list[Row]:
    """Arrival-time error at rate 1 and the highest sustained rate."""
    out = []
    with tempfile.TemporaryDirectory(prefix='dpf_bench_') as tmp:
        n = 2 * BAG_RATE + 1
        _write_odom_bag(Path(tmp) / 'timing', n)
        _, arrivals = play(Path(tmp) / 'timing', 1.0)
        if len(arrivals) != n:
            raise RuntimeError(f'replay: {len(arrivals)} of {n} messages arrived')
        scheduled = [k * 1e9 / BAG_RATE for k in range(n)]
        offset = statistics.median(a - s for a, s in zip(arrivals, scheduled, strict=True))
        errors = sorted(abs(a - s - offset) / 1e6
                        for a, s in zip(arrivals, scheduled, strict=True))
        note = (f'{n} Odometry at {BAG_RATE} Hz played at rate 1, arrival at a raw subscriber '
                'in the same process against the schedule, median offset removed')
        out += [Row('ros.replay.error_median', statistics.median(errors), 'ms', None, '', None,
                    note),
                Row('ros.replay.error_p99', errors[int(0.99 * (n - 1))], 'ms', None, '', None,
                    note)]
        best, tried = 0, []
        for rate in REPLAY_RATES:
            n = round(REPLAY_SCHEDULE * BAG_RATE * rate) + 1
            bag = Path(tmp) / f'rate{rate}'
            _write_odom_bag(bag, n)
            stats, _ = play(bag, rate)
            scheduled_s = (n - 1) / BAG_RATE / rate
            late = stats.lateness[-1]
            tried.append(f'{rate}x: {100 * late / scheduled_s:+.1f} %')
            if scheduled_s + late > (1.0 + REPLAY_SLACK) * scheduled_s:
                break
            best = rate
            for file in bag.glob('*.mcap'):
                file.unlink()
        out.append(Row('ros.replay.max_rate', best, 'x', None, '', None,
                       f'{BAG_RATE} Hz Odometry, plays of {REPLAY_SCHEDULE:g} s scheduled; '
                       f'sustained: ends within {100 * REPLAY_SLACK:g} % (end lateness '
                       f'{", ".join(tried)})'))
    return out


# --- the demo -------------------------------------------------------------------------------

# --- taking a new path ------------------------------------------------------------------------

SWITCH_SPEC = 'line 1500; arc 50 180; line 1500; arc -30 270; line 1500; arc 20 90'
"""The large dense path: ~4,900 m, sampled to 100,000 poses (5 cm)."""
SPARSE_SPEC = 'line 13000; arc 100 180; line 13000'
"""The large sparse path: ~26,300 m in 100,000 poses (0.26 m), each pair an arc."""
SWITCH_POSES = 100_000
SWITCH_TIMEOUT = 300.0
"""Wall seconds a path may take to be swapped in (a loaded machine is slow)."""
RESEND_SEGMENTS = 400
RESEND_RATE = 10.0
"""The re-sent path: ``RESEND_SEGMENTS`` segments published at this rate (Hz)."""
RESEND_DURATION = 3.0
TARGET_ANSWERED = 0.9
"""Fraction of odometry (sent at 1 / ``PERIOD``) that must be answered meanwhile."""


def _switch_paths() -> dict[str, bytes]:
    import numpy as np

    from dpf_control.bags import cdr
    from dpf_control.core.paths.path import to_poses
    from dpf_control.core.paths.pathspec import parse_spec_text

    big = parse_spec_text(SWITCH_SPEC)
    long = parse_spec_text(SPARSE_SPEC)
    sparse = to_poses(long, long.length / (SWITCH_POSES - 1))[:SWITCH_POSES]
    sparse[:, 2] += 1e-3             # every pair of poses an arc: one segment per pose
    wavy = np.array([(0.5 * i, 0.2 * (i % 2), 0.0) for i in range(RESEND_SEGMENTS + 1)])
    return {'small': cdr.encode_path('odom', to_poses(parse_spec_text(
                'line 5; arc 3 90; line 4; arc -2 90'))),
            'dense_100k': cdr.encode_path('odom', to_poses(big, big.length / SWITCH_POSES)
                                          [:SWITCH_POSES]),
            'sparse_100k': cdr.encode_path('odom', sparse),
            'resent_400': cdr.encode_path('odom', wavy)}


class _Feeder:
    """A controller node fed odometry at ``1 / PERIOD`` Hz (wall), its torques timed."""

    def __init__(self, g: Graph, first: bytes) -> None:
        from nav_msgs.msg import Odometry
        from nav_msgs.msg import Path as PathMsg
        from rclpy.node import Node
        from std_msgs.msg import Float64MultiArray

        from dpf_control.bags import cdr
        from dpf_control.ros.controller_node import ControllerNode
        from dpf_control.ros.qos import LATCHED

        self.g = g
        self.ctl = g.add(ControllerNode(context=g.context))
        node = g.add(Node('bench_feeder', context=g.context))
        self.path_pub = node.create_publisher(PathMsg, '/path', LATCHED)
        odom_pub = node.create_publisher(Odometry, '/odom', 10)
        self.answers: list[tuple[float, Any]] = []
        node.create_subscription(Float64MultiArray, '/wheel_torques', lambda _m: self.answers
                                 .append((time.perf_counter(), self.ctl.controller.path)),
                                 100, raw=True)
        self.sent: list[float] = []
        encoder = cdr.OdometryEncoder('odom', 'base_link')

        def tick() -> None:
            k = len(self.sent) + 1
            self.sent.append(time.perf_counter())
            odom_pub.publish(encoder.encode(k // 100, k % 100 * 10_000_000,
                                            (0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 1.0),
                                            (0.5, 0.0, 0.0, 0.0, 0.0, 0.0)))

        self.path_pub.publish(first)
        g.wait(lambda: odom_pub.get_subscription_count() > 0)
        node.create_timer(PERIOD, tick)
        g.wait(lambda: len(self.answers) >= 20)

    def answered(self, t0: float, t1: float) -> float:
        sent = sum(t0 <= t < t1 for t in self.sent)
        got = sum(t0 <= t < t1 for t, _ in self.answers)
        return got / sent if sent else math.nan

    def switch(self, data: bytes) -> tuple[float, float, float]:
        """Seconds from publishing ``data`` to the first torque on it, the fraction of
        odometry answered meanwhile, the longest wall gap without torque (s)."""
        old = self.ctl.controller.path
        first = len(self.answers)
        t0 = time.perf_counter()
        self.path_pub.publish(data)
        self.g.wait(lambda: any(p is not old for _, p in self.answers[first:]), SWITCH_TIMEOUT)
        t1 = next(t for t, p in self.answers[first:] if p is not old)
        times = [t0] + [t for t, _ in self.answers if t0 <= t <= t1]
        gap = max(b - a for a, b in itertools.pairwise(times))
        return t1 - t0, self.answered(t0, t1), gap


def path_switch() -> list[Row]:
    """Path message to first torque on the new path, and odometry answered meanwhile."""
    paths = _switch_paths()
    rows: list[Row] = []
    with graph() as g:
        feeder = _Feeder(g, paths['small'])
        base, base_answered, base_gap = feeder.switch(paths['resent_400'])
        rows.append(Row('ros.path_switch.small', base, 's', None, '', None,
                        f'{RESEND_SEGMENTS}-segment sparse path; odometry at {1 / PERIOD:g} '
                        f'Hz; longest gap without torque {base_gap * 1e3:.0f} ms'))
        for key in ('dense_100k', 'sparse_100k'):
            took, answered, gap = feeder.switch(paths[key])
            rows += [
                Row(f'ros.path_switch.{key}', took, 's', base, '', None,
                    f'path message to first torque on it; baseline ros.path_switch.small; '
                    f'longest gap without torque {gap * 1e3:.0f} ms (small path: '
                    f'{base_gap * 1e3:.0f} ms)'),
                Row(f'ros.path_switch.{key}.answered', answered, 'fraction', base_answered,
                    f'>= {TARGET_ANSWERED:g}', answered >= TARGET_ANSWERED,
                    'odometry answered while the path was prepared; baseline: while the '
                    'small one was'),
            ]
        t0 = time.perf_counter()
        g.spin_for(RESEND_DURATION)
        quiet = feeder.answered(t0, time.perf_counter())
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < RESEND_DURATION:
            feeder.path_pub.publish(paths['resent_400'])
            g.spin_for(1.0 / RESEND_RATE)
        resent = feeder.answered(t0, time.perf_counter())
        rows.append(Row('ros.path_switch.resent_400.answered', resent, 'fraction', quiet,
                        f'>= {TARGET_ANSWERED:g}', resent >= TARGET_ANSWERED,
                        f'odometry answered while a {RESEND_SEGMENTS}-segment path is re-sent '
                        f'at {RESEND_RATE:g} Hz for {RESEND_DURATION:g} s; baseline: no path '
                        'sent'))
    return rows


def demo(enabled: bool | None = None) -> list[Row]:
    """Wall time of ``python -m dpf_control.tools.demo`` into a temporary folder; ``enabled=None``:
    unless ``DPF_BENCH_DEMO=0``."""
    if enabled is None:
        enabled = os.environ.get('DPF_BENCH_DEMO', '1') != '0'
    if not enabled:
        return []
    with tempfile.TemporaryDirectory(prefix='dpf_bench_demo_') as tmp:
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, '-m', 'dpf_control.tools.demo', '--out', tmp],
                              cwd=ROOT, capture_output=True, text=True, check=False)
        wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f'demo failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}')
    return [Row('ros.demo', wall, 's', None, f'< {DEMO_LIMIT:g}', wall < DEMO_LIMIT,
                'python -m dpf_control.tools.demo --out TMP (make demo after set-up); '
                'DPF_BENCH_DEMO=0 skips it')]


BENCHMARKS: tuple[Benchmark, ...] = (closed_loop, recorder, mcap_write, bag_info, replay,
                                      path_switch, demo)
"""The ROS benchmarks, for :data:`bench.__main__.BENCHMARKS`."""


def rows(with_demo: bool | None = None) -> list[dict[str, Any]]:
    """Every ROS benchmark as JSON rows (``Row.to_json``); the demo unless ``with_demo`` is
    False (None: unless ``DPF_BENCH_DEMO=0``)."""
    out: list[Row] = []
    for bench in BENCHMARKS:
        out += demo(with_demo) if bench is demo else bench()
    return [r.to_json() for r in out]


def _serve_torques() -> None:
    """The ping-pong's controller side as a process (``python -m bench.ros [--raw]
    --ros-args ...``)."""
    from dpf_control.ros.rosutil import run_node

    raw = '--raw' in sys.argv[:sys.argv.index('--ros-args')]
    run_node(_raw_torque_side if raw else _torque_side,
             [a for a in sys.argv if a != '--raw'])


def main(argv: list[str]) -> int:
    from bench.__main__ import format_table

    names = {'loop': closed_loop, 'recorder': recorder, 'mcap': mcap_write, 'info': bag_info,
             'replay': replay, 'path': path_switch, 'demo': demo}
    chosen = [names[a] for a in argv] if argv else list(BENCHMARKS)
    print(format_table([r for bench in chosen for r in bench()]))
    return 0


if __name__ == '__main__':
    if '--ros-args' in sys.argv:
        _serve_torques()
    else:
        sys.exit(main(sys.argv[1:]))
