"""The controller and the simulator as managed (lifecycle) nodes, driven through their
``~/change_state`` and ``~/get_state`` services by a client, as a lifecycle manager does."""

from __future__ import annotations

import math

import pytest
import rclpy
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rclpy.parameter import Parameter
from std_msgs.msg import Float64, Float64MultiArray
from test_controller_node import path_msg

from dpf_control.bags import cdr
from dpf_control.core.paths.geometry import Line
from dpf_control.core.paths.path import GeometricPath, to_poses
from dpf_control.ros.controller_node import ControllerNode
from dpf_control.ros.qos import LATCHED
from dpf_control.ros.rosutil import call_service, spin_until
from dpf_control.ros.simulator_node import SimulatorNode

pytestmark = pytest.mark.ros

WAIT = 10.0   # generous wall-time limit of one wait (s)
LINE = GeometricPath([Line((0.0, 0.0), (50.0, 0.0))])


class Manager:
    """A lifecycle manager's client of one node: ``state()`` and ``transition(label)``."""

    def __init__(self, context: rclpy.Context, executor, node: str) -> None:
        self.executor = executor
        self.node = rclpy.create_node(f'manager_of_{node}', context=context)
        executor.add_node(self.node)
        self.change = self.node.create_client(ChangeState, f'/{node}/change_state')
        self.get = self.node.create_client(GetState, f'/{node}/get_state')
        assert spin_until(executor, lambda: self.change.service_is_ready()
                          and self.get.service_is_ready(), WAIT)
        self.state()   # a first round trip (re-sent if unanswered): the routes are matched

    def state(self) -> str:
        response = call_service(self.executor, self.get, GetState.Request(), WAIT)
        assert response is not None, 'get_state unanswered'
        return response.current_state.label

    def transition(self, label: str) -> bool:
        """One request (a transition is not idempotent, so it is never re-sent)."""
        future = self.change.call_async(
            ChangeState.Request(transition=Transition(label=label)))
        assert spin_until(self.executor, future.done, WAIT), f'{label} unanswered'
        return future.result().success


class Bench:
    """A lockstep simulator, a managed controller (its published torques tapped, in order)
    and a probe that publishes the path and counts the odometry and torques it receives."""

    def __init__(self, context: rclpy.Context, executor, **params: object) -> None:
        self.executor = executor
        self.sim = SimulatorNode(context=context, parameter_overrides=[
            Parameter('initial_pose', value=[0.0, 0.3, 0.0])])
        self.sent: list[tuple[tuple[float, ...], object]] = []   # (torques, stamp) published
        self.ctl = ControllerNode(context=context, tap=self._tap, parameter_overrides=[
            Parameter('managed', value=True),
            *(Parameter(k, value=v) for k, v in params.items())])
        executor.add_node(self.sim)
        executor.add_node(self.ctl)
        self.probe = rclpy.create_node('lifecycle_probe', context=context)
        executor.add_node(self.probe)
        self.odom = 0
        self.received: list[list[float]] = []
        self.probe.create_subscription(Odometry, '/odom', self._count, 100)
        self.probe.create_subscription(Float64MultiArray, '/wheel_torques',
                                       lambda m: self.received.append(list(m.data)), 100)
        self.path_pub = self.probe.create_publisher(PathMsg, '/path', LATCHED)
        self.speed_pub = self.probe.create_publisher(Float64, '/desired_speed', 10)
        self.path_pub.publish(path_msg(to_poses(LINE)))
        self.manager = Manager(context, executor, 'dpf_controller')

    def _tap(self, topic: str, data: bytes) -> None:
        if topic.endswith('wheel_torques'):
            values, stamp, _ = cdr.decode_wheel_command(data)
            self.sent.append((tuple(values), stamp))

    def _count(self, _msg: Odometry) -> None:
        self.odom += 1

    def wait_odometry(self, count: int) -> None:
        """Spin until the probe has received ``count`` more odometry messages (a lockstep
        simulator that gets no answer re-sends its state every ``resend_period``)."""
        target = self.odom + count
        assert spin_until(self.executor, lambda: self.odom >= target, WAIT)

    def wait_answers(self, count: int) -> None:
        target = len(self.sent) + count
        assert spin_until(self.executor, lambda: len(self.sent) >= target, WAIT), \
            f'{len(self.sent)} torques sent, waited for {target}'


def test_controller_lifecycle_through_the_services(ros_context, executor, capfd) -> None:
    bench = Bench(ros_context, executor)
    ctl, manager = bench.ctl, bench.manager
    assert manager.state() == 'unconfigured'
    bench.wait_odometry(3)
    assert bench.sent == [] and ctl.controller is None     # unconfigured: no torques

    # a parameter combination that cannot work is accepted while unconfigured (in range),
    # and fails configure with a clear log line; the node stays unconfigured
    assert ctl.set_parameters([Parameter('L', value=-0.3)])[0].successful   # L = -d
    assert manager.transition('configure') is False
    assert manager.state() == 'unconfigured'
    assert 'singular' in ctl.configure_error
    assert 'configure failed, still unconfigured: invalid parameters' in capfd.readouterr().err
    bench.wait_odometry(2)
    assert bench.sent == []

    assert ctl.set_parameters([Parameter('L', value=0.0)])[0].successful
    assert manager.transition('configure') is True
    assert manager.state() == 'inactive'
    assert spin_until(executor, lambda: ctl.controller.path is not None
                      or ctl.pending_path is not None, WAIT)   # the latched path arrived
    bench.wait_odometry(3)
    assert bench.sent == []                                 # inactive: no torques

    assert manager.transition('activate') is True
    assert manager.state() == 'active'
    bench.wait_answers(20)                                  # answers odometry
    assert spin_until(executor, lambda: bench.sim.step_count >= 20, WAIT)   # and drives
    assert all(stamp is not None for _, stamp in bench.sent)

    assert manager.transition('deactivate') is True
    sent = len(bench.sent)
    assert bench.sent[-1] == ((0.0, 0.0), None)             # one zero torque, unstamped
    bench.wait_odometry(3)
    assert len(bench.sent) == sent                          # ... then silence
    assert manager.state() == 'inactive'
    assert spin_until(executor, lambda: [0.0, 0.0] in bench.received, WAIT)   # it went out

    step, relocations = bench.sim.step_count, ctl.controller.relocations
    assert manager.transition('activate') is True           # answers again
    bench.wait_answers(10)
    assert ctl.controller.relocations == relocations + 1    # taking the path up afresh
    assert spin_until(executor, lambda: bench.sim.step_count >= step + 10, WAIT)
    assert ctl.last_output is not None and math.isfinite(ctl.last_output.h1)


def test_cleanup_releases_the_topics_and_configure_takes_the_latched_path(
        ros_context, executor) -> None:
    bench = Bench(ros_context, executor)
    ctl, manager = bench.ctl, bench.manager
    assert manager.transition('configure') and manager.transition('activate')
    bench.wait_answers(5)
    assert manager.transition('deactivate') and manager.transition('cleanup')
    assert manager.state() == 'unconfigured' and ctl.controller is None
    graph = bench.probe
    assert spin_until(executor, lambda: 'dpf_controller' not in (
        {i.node_name for i in graph.get_subscriptions_info_by_topic('/odom')}
        | {i.node_name for i in graph.get_publishers_info_by_topic('/wheel_torques')}), WAIT)
    sent = len(bench.sent)
    bench.wait_odometry(3)
    assert len(bench.sent) == sent

    assert manager.transition('configure') and manager.transition('activate')
    bench.wait_answers(10)                  # the path came again (latched) and is followed
    assert ctl.controller.path is not None

    assert manager.transition('shutdown') is True
    assert manager.state() == 'finalized'
    assert bench.sent[-1] == ((0.0, 0.0), None)         # shut down while active: zero torque
    assert ctl.controller is None


def test_unmanaged_controller_is_active_at_once(ros_context, executor) -> None:
    ctl = ControllerNode(context=ros_context)
    executor.add_node(ctl)
    manager = Manager(ros_context, executor, 'dpf_controller')
    assert manager.state() == 'active' and ctl.active and ctl.controller is not None


def test_unmanaged_controller_with_bad_parameters_raises(ros_context) -> None:
    with pytest.raises(ValueError, match='singular'):
        ControllerNode(context=ros_context, parameter_overrides=[Parameter('L', value=-0.3)])
    with pytest.raises(ValueError, match='k_p out of range'):   # rclpy's range, at declare
        ControllerNode(context=ros_context, parameter_overrides=[Parameter('k_p', value=-1.0)])


class SimBench:
    """A managed simulator (its publications tapped) and a probe that sends torques."""

    def __init__(self, context: rclpy.Context, executor) -> None:
        self.executor = executor
        self.published: list[str] = []
        self.sim = SimulatorNode(context=context, tap=lambda topic, _: self.published.append(
            topic), parameter_overrides=[Parameter('managed', value=True)])
        executor.add_node(self.sim)
        self.probe = rclpy.create_node('sim_probe', context=context)
        executor.add_node(self.probe)
        self.torque_pub = self.probe.create_publisher(Float64MultiArray, 'wheel_torques', 10)
        self.manager = Manager(context, executor, 'dpf_simulator')

    def send_and_wait_handled(self, tau: list[float]) -> None:
        """Send ``tau``, then a malformed command, and spin until the simulator has rejected
        that one: the commands of one publisher arrive in order, so ``tau`` was handled."""
        rejected = self.sim.rejected_commands
        assert spin_until(self.executor, lambda: self.probe.count_subscribers('wheel_torques')
                          >= 1, WAIT)
        self.torque_pub.publish(Float64MultiArray(data=tau))
        self.torque_pub.publish(Float64MultiArray(data=[1.0]))
        assert spin_until(self.executor, lambda: self.sim.rejected_commands > rejected, WAIT)


def test_simulator_lifecycle_holds_while_inactive(ros_context, executor) -> None:
    bench = SimBench(ros_context, executor)
    sim, manager = bench.sim, bench.manager
    assert manager.state() == 'unconfigured' and sim.count_publishers('odom') == 0

    assert manager.transition('configure') is True
    assert manager.state() == 'inactive'
    bench.send_and_wait_handled([1.0, 1.0])          # inactive: not applied, nothing sent
    assert sim.step_count == 0 and bench.published == []

    assert manager.transition('activate') is True    # publishes the state, then steps
    assert bench.published[:3] == ['/clock', '/joint_states', '/odom']
    bench.send_and_wait_handled([1.0, 1.0])
    assert sim.step_count == 1

    assert manager.transition('deactivate') is True  # hold
    sent = len(bench.published)
    bench.send_and_wait_handled([1.0, 1.0])
    held = sim.state
    assert sim.step_count == 1 and len(bench.published) == sent

    assert manager.transition('activate') is True    # the held state again, then on
    assert bench.published[sent:sent + 3] == ['/clock', '/joint_states', '/odom']
    assert sim.state == held
    bench.send_and_wait_handled([1.0, 1.0])
    assert sim.step_count == 2

    assert manager.transition('deactivate') and manager.transition('cleanup')
    assert manager.state() == 'unconfigured'
    assert spin_until(executor, lambda: bench.probe.count_publishers('odom') == 0, WAIT)


def test_simulator_configure_with_bad_parameters_fails(ros_context, executor) -> None:
    sim = SimulatorNode('bad_sim', context=ros_context, parameter_overrides=[
        Parameter('managed', value=True), Parameter('mode', value='fast')])
    executor.add_node(sim)
    manager = Manager(ros_context, executor, 'bad_sim')
    assert manager.transition('configure') is False
    assert manager.state() == 'unconfigured' and 'mode' in sim.configure_error


def test_managed_executable_is_driven_from_another_process(ros_context, executor) -> None:
    """``dpf_controller --ros-args -p managed:=true`` in its own process (EventsExecutor,
    spun with a timeout) answers the lifecycle services of a manager here."""
    import signal
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, '-m', 'dpf_control.ros.controller_node', '--ros-args',
                             '-p', 'managed:=true'], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        manager = Manager(ros_context, executor, 'dpf_controller')
        assert manager.state() == 'unconfigured'
        assert manager.transition('configure') is True
        assert manager.transition('activate') is True
        assert manager.state() == 'active'
    finally:
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=10)
    assert proc.returncode == 0, out
    assert 'Traceback' not in out and 'dpf_controller active' in out


def test_a_transition_that_raises_is_logged_and_leaves_the_node_unconfigured(
        ros_context, executor, monkeypatch, capfd) -> None:
    import dpf_control.ros.controller_node

    def broken(config):
        raise RuntimeError('broken law')

    monkeypatch.setattr(dpf_control.ros.controller_node, 'make_controller', broken)
    ctl = ControllerNode(context=ros_context,
                         parameter_overrides=[Parameter('managed', value=True)])
    executor.add_node(ctl)
    manager = Manager(ros_context, executor, 'dpf_controller')
    assert manager.transition('configure') is False
    assert manager.state() == 'unconfigured' and ctl.controller is None
    assert 'a transition from unconfigured raised' in capfd.readouterr().err
    monkeypatch.undo()
    assert manager.transition('configure') is True
