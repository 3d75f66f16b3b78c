"""Run one scenario run on the ROS graph: simulator + controller in lockstep, recorded to a bag.

In one process (default) the simulator, the controller, the recorder and a small driver node
share one executor, and the simulator and the controller hand what they publish straight to the
recorder (their ``tap``; :data:`IN_PROCESS`), which subscribes only to the driver's topics;
with ``processes=True`` the simulator and the controller run as separate processes
(``dpf_simulator`` and ``dpf_controller`` with generated parameter files) and this process
keeps the recorder and the driver. The driver publishes the path (transient-local) once the
graph is matched and the desired speed at the times of the scenario's schedule (simulated time,
from ``/clock``), and ends the run when simulated time reaches the scenario's duration.

The node processes never outlive the run: they are ended when the run ends, fails or is
interrupted (``KeyboardInterrupt``; the bag is closed first), and, on Linux, the kernel sends
them SIGTERM when the process that started them dies, even by SIGKILL
(``prctl(PR_SET_PDEATHSIG)``, set by :data:`CHILD_BOOT` before the node starts; strictly, when
the thread that started them ends, so call :func:`run_scenario` from a thread that outlives the
run). Each runs in a process group of its own, so a Ctrl-C at the terminal reaches only
``dpf_run``, which then stops them in order.
"""

from __future__ import annotations

import math
import os
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path as FsPath
from typing import Any

import rclpy
import yaml
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64

from dpf_control.analysis.scenario import Run
from dpf_control.bags import topics as tp
from dpf_control.bags.record_options import RecordOptions
from dpf_control.ros.path_message import to_message
from dpf_control.ros.qos import qos_profile
from dpf_control.ros.recorder import RecorderNode, RecordSummary
from dpf_control.ros.rosutil import make_executor, spin_until

IN_PROCESS = tuple(spec.name for spec in (tp.CLOCK, tp.ODOM, tp.JOINT_STATES, tp.WHEEL_TORQUES,
                                           tp.CONTROLLER_STATE, tp.CONTROLLER_MARKERS))
"""Topics of the simulator and the controller, recorded in one process from their taps
(relative names: the recorder resolves them in the run's namespace)."""


GRAPH_TIMEOUT = 10.0
"""Wall seconds to wait for the graph to match before giving up."""


CHILD_BOOT = """\
import ctypes, os, runpy, signal, sys
parent = int(sys.argv[1])
if sys.platform.startswith('linux'):
    PR_SET_PDEATHSIG = 1
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
if os.getppid() != parent:
    sys.exit(0)
sys.argv = sys.argv[2:]
runpy.run_module(sys.argv[0], run_name='__main__', alter_sys=True)
"""
"""``python -c`` program that starts a node module in a child process that dies with its parent.

Arguments: the parent's pid, the module, the module's arguments. Ends at once if the parent is
already gone (it died before ``prctl`` took effect).
"""


def child_command(module: str, args: list[str]) -> list[str]:
    """The command line that runs ``python -m module args`` as a child bound to this process."""
    return [sys.executable, '-c', CHILD_BOOT, str(os.getpid()), module, *args]


class RunError(RuntimeError):
    """A run could not be completed (graph not matched, stalled, a node process died)."""


@dataclass(frozen=True)
class RunResult:
    """What a run produced."""

    run: Run
    bag: FsPath
    sim_time: float
    wall_time: float
    steps: int
    record: RecordSummary
    lost_odometry: int
    """Steps whose state the bag lacks (``steps + 1`` states were published, re-sends aside)."""

    @property
    def steps_per_second(self) -> float:
        return self.steps / self.wall_time if self.wall_time > 0 else math.nan


def simulator_parameters(run: Run) -> dict[str, Any]:
    """``dpf_simulator`` parameters for ``run`` (lockstep)."""
    params: dict[str, Any] = {f'robot.{k}': float(v) for k, v in run.robot.to_dict().items()}
    limit = run.plant.torque_limit
    params.update({
        'plant.torque_limit': 0.0 if math.isinf(limit) else float(limit),
        'plant.wheel_friction': float(run.plant.wheel_friction),
        **{f'plant.{k}': float(getattr(run.plant, k)) for k in (
            'coulomb_friction', 'coulomb_speed', 'payload_mass', 'payload_x', 'payload_y',
            'payload_inertia')},
        'plant.command_delay': int(run.plant.command_delay),
        'plant.slip': bool(run.plant.slip),
        'plant.mu': float(run.plant.mu),
        'engine': run.engine,
        'initial_pose': [float(v) for v in run.initial_pose],
        'initial_speed': float(run.initial_speed),
        'control_period': float(run.control_period),
        'substeps': int(run.substeps),
        'mode': 'lockstep',
        'stop_time': float(run.duration),
    })
    n = run.noise
    for key in ('position', 'yaw', 'linear', 'angular', 'wheel_position', 'wheel_velocity'):
        params[f'noise.{key}'] = float(getattr(n, key))
    params['noise.seed'] = int(n.seed)
    return params


def controller_parameters(run: Run) -> dict[str, Any]:
    """``dpf_controller`` parameters for ``run``: its overrides and the first desired speed."""
    params = {k: (float(v) if isinstance(v, int) and not isinstance(v, bool)
                  and k != 'state_decimation' else v) for k, v in run.controller.items()}
    params['desired_speed'] = float(run.speed_schedule[0][1])
    return params


class Driver(Node):
    """Publishes the path and the speed schedule; follows simulated time from /clock."""

    def __init__(self, run: Run, **kwargs: Any) -> None:
        super().__init__('dpf_run_driver', **kwargs)
        self.run = run
        self.sim_time = 0.0
        self.clock_count = 0
        self._next_speed = 1
        self._path_pub = self.create_publisher(type(to_message(run.path, 'odom', None)),
                                               tp.PATH.name, qos_profile(tp.PATH))
        self._speed_pub = self.create_publisher(Float64, tp.DESIRED_SPEED.name,
                                                qos_profile(tp.DESIRED_SPEED))
        self.create_subscription(Clock, tp.CLOCK.name, self._on_clock, 10)

    def graph_ready(self, recorded_in_process: bool) -> bool:
        """All subscriptions matched: the nodes', the recorder's unless it records in process."""
        by_dds = 0 if recorded_in_process else 1
        name = self.resolve_topic_name
        return (self.count_subscribers(name(tp.ODOM.name)) >= 1 + by_dds
                and self.count_publishers(name(tp.ODOM.name)) >= 1
                and self.count_subscribers(name(tp.WHEEL_TORQUES.name)) >= 1 + by_dds
                and self.count_subscribers(name(tp.PATH.name)) >= 2
                and self.count_subscribers(name(tp.DESIRED_SPEED.name)) >= 2
                and self.count_subscribers(name(tp.CLOCK.name)) >= 1 + by_dds)

    def start(self) -> None:
        self._speed_pub.publish(Float64(data=float(self.run.speed_schedule[0][1])))
        self._path_pub.publish(to_message(self.run.path, 'odom', None))

    def _on_clock(self, msg: Clock) -> None:
        self.sim_time = msg.clock.sec + 1e-9 * msg.clock.nanosec
        self.clock_count += 1
        schedule = self.run.speed_schedule
        while self._next_speed < len(schedule) and self.sim_time >= schedule[self._next_speed][0]:
            self._speed_pub.publish(Float64(data=float(schedule[self._next_speed][1])))
            self._next_speed += 1


def recording(recorder: RecorderNode) -> bool:
    """Whether the recorder gets the simulator's topics, and sees the torques' publisher.

    In lockstep the simulator re-sends its first state until it is answered: a copy of each
    of its topics in the bag proves they reach the recorder (a publisher in another process
    can match the recorder's subscription later than the subscription sees it).
    """
    received = recorder.received
    name = recorder.resolve_topic_name
    return (all(received.get(name(spec.name), 0) > 0
                for spec in (tp.ODOM, tp.JOINT_STATES, tp.CLOCK))
            and all(sub.get_publisher_count() > 0 for sub in recorder.recording_subscriptions
                    if sub.topic_name == name(tp.WHEEL_TORQUES.name)))


def recorded_stamps(bag: FsPath, topic: str) -> set[int]:
    """Distinct header stamps (ns) of a stamped topic in ``bag`` (read from the CDR bytes)."""
    from dpf_control.bags.reader import read_messages

    stamps = set()
    for m in read_messages(bag, [topic]):
        sec, nanosec = struct.unpack_from('<iI', m.data, 4)
        stamps.add(sec * 1_000_000_000 + nanosec)
    return stamps


def _params_file(node: str, params: dict[str, Any], folder: str) -> str:
    """A parameter file for the node ``node`` in any namespace (``/**/node``: the run's, or
    one set by ``-r __ns:=...`` in the ROS arguments)."""
    path = os.path.join(folder, f'{node}.yaml')
    with open(path, 'w', encoding='utf-8') as f:
        yaml.safe_dump({f'/**/{node}': {'ros__parameters': params}}, f)
    return path


class _Interruption:
    """SIGINT and SIGTERM during a run: noted by the handler, acted on between two spins.

    A ``KeyboardInterrupt`` raised by the signal handler itself could surface inside a
    subscription callback run by the executor's C++ code, which turns it into another error;
    so the handler only notes the signal, and :meth:`check` raises ``KeyboardInterrupt`` from
    the run's own loop. Installed only in the main thread (where Python runs handlers), and
    not for a signal the process ignores (as the demo's workers ignore Ctrl-C).
    """

    def __init__(self) -> None:
        self.signum: int | None = None
        self._previous: dict[int, Any] = {}

    def __enter__(self) -> _Interruption:
        if threading.current_thread() is threading.main_thread():
            for signum in (signal.SIGINT, signal.SIGTERM):
                if signal.getsignal(signum) is not signal.SIG_IGN:   # ignored stays ignored
                    self._previous[signum] = signal.signal(signum, self._note)
        return self

    def __exit__(self, *exc: object) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)

    def _note(self, signum: int, frame: object) -> None:
        self.signum = signum

    @property
    def pending(self) -> bool:
        return self.signum is not None

    def check(self) -> None:
        """``KeyboardInterrupt`` if a signal came."""
        if self.signum is not None:
            raise KeyboardInterrupt


def _tail(log: str, lines: int = 5) -> str:
    try:
        with open(log, encoding='utf-8', errors='replace') as f:
            return ' | '.join(f.read().strip().splitlines()[-lines:])
    except OSError:
        return ''


def run_scenario(run: Run, bag: str | os.PathLike[str], *, processes: bool = False,
                 domain_id: int | None = None, stall_timeout: float = 10.0,
                 log_level: str = 'warn', ros_args: list[str] | None = None,
                 catch_signals: bool = False, namespace: str = '/') -> RunResult:
    """Run ``run`` to its duration in simulated time, recording everything to ``bag``.

    ``namespace``: the robot's (``/r1``): every node of the run, the recorder and the driver
    included, runs in it, so the bag's topics are ``/r1/odom``, ``/r1/wheel_torques``, ...
    (``/clock`` stays absolute; run simultaneous runs on distinct domains).

    ``log_level`` applies to the nodes of this run (``info`` shows their start-up messages);
    ``ros_args`` (``--ros-args ...`` groups) are passed to every node of the run. With
    ``catch_signals`` (``dpf_run``) SIGINT and SIGTERM end the run cleanly (bag closed, node
    processes ended) and then raise ``KeyboardInterrupt``.
    """
    from dpf_control.ros.controller_node import ControllerNode
    from dpf_control.ros.simulator_node import SimulatorNode

    bag = FsPath(bag)
    namespace = tp.check_namespace(namespace)
    context = rclpy.Context()
    ros_args = ['--ros-args', '--log-level', log_level, *(ros_args or [])]
    rclpy.init(args=ros_args, context=context, domain_id=domain_id)
    executor = make_executor(context)
    nodes: list[Node] = []
    children: list[subprocess.Popen] = []
    names: dict[int, str] = {}
    tmp = tempfile.TemporaryDirectory(prefix='dpf_run_')
    recorder: RecorderNode | None = None
    interruption = _Interruption()
    if catch_signals:
        interruption.__enter__()
    try:
        sim_params = simulator_parameters(run)
        ctl_params = controller_parameters(run)
        if processes:
            env = dict(os.environ)
            if domain_id is not None:
                env['ROS_DOMAIN_ID'] = str(domain_id)
            programs = (('dpf_control.ros.simulator_node', 'dpf_simulator', sim_params),
                        ('dpf_control.ros.controller_node', 'dpf_controller', ctl_params))
            for module, name, params in programs:
                pfile = _params_file(name, params, tmp.name)
                where = [] if namespace == '/' else ['-r', f'__ns:={namespace}']
                # stderr to a file: a pipe nobody reads would block a chatty node
                with open(os.path.join(tmp.name, f'{name}.log'), 'wb') as log:
                    children.append(subprocess.Popen(
                        child_command(module, [*ros_args, *where, '--params-file', pfile]),
                        env=env, stdout=subprocess.DEVNULL, stderr=log,
                        process_group=0))
                names[children[-1].pid] = name
            recorder = RecorderNode(RecordOptions(bag), context=context, namespace=namespace)
        else:
            recorder = RecorderNode(RecordOptions(bag, in_process=IN_PROCESS),
                                    context=context, namespace=namespace)
            nodes.append(SimulatorNode(
                context=context, namespace=namespace, tap=recorder.record,
                parameter_overrides=[Parameter(k, value=v) for k, v in sim_params.items()]))
            nodes.append(ControllerNode(
                context=context, namespace=namespace, tap=recorder.record,
                parameter_overrides=[Parameter(k, value=v) for k, v in ctl_params.items()]))
        driver = Driver(run, context=context, namespace=namespace)
        nodes += [recorder, driver]
        for node in nodes:
            executor.add_node(node)
        if not spin_until(executor, lambda: interruption.pending or (
                driver.graph_ready(not processes) and recording(recorder)), GRAPH_TIMEOUT):
            raise RunError(f'the ROS graph did not match within {GRAPH_TIMEOUT:g} s '
                           f'(domain {context.get_domain_id()})')
        interruption.check()
        driver.start()
        wall0 = time.monotonic()
        last_progress, last_time = time.monotonic(), -1.0
        while driver.sim_time < run.duration - 0.5 * run.control_period:
            executor.spin_once(timeout_sec=0.05)
            interruption.check()
            now = time.monotonic()
            if driver.sim_time > last_time:
                last_time, last_progress = driver.sim_time, now
            elif now - last_progress > stall_timeout:
                raise RunError(f'simulated time stalled at {driver.sim_time:.3f} s')
            for child in children:
                if child.poll() is not None:
                    err = _tail(os.path.join(tmp.name, f'{names[child.pid]}.log'))
                    raise RunError(f'{names[child.pid]} exited with {child.returncode}: '
                                   f'{err.strip()}')
        wall = time.monotonic() - wall0
        # let the last messages reach the recorder
        spin_until(executor, lambda: interruption.pending, 0.1)
        interruption.check()
        summary = recorder.close()
        steps = round(driver.sim_time / run.control_period)
        return RunResult(run, bag, driver.sim_time, wall, steps, summary,
                         steps + 1 - len(recorded_stamps(
                             bag, recorder.resolve_topic_name(tp.ODOM.name))))
    finally:
        try:
            for child in children:
                if child.poll() is None:
                    child.send_signal(signal.SIGINT)
            for child in children:
                try:
                    child.wait(timeout=5.0)
                except subprocess.TimeoutExpired:
                    child.kill()
            if recorder is not None:
                recorder.close()
            for node in nodes:
                executor.remove_node(node)
                node.destroy_node()
            executor.shutdown(timeout_sec=1.0)
            context.try_shutdown()
            tmp.cleanup()
        finally:
            interruption.__exit__()
