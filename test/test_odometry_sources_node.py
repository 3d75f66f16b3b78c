"""Two sources of odometry on the controller's ``odom``: ERROR, zero torque until one remains
(:mod:`dpf_control.core.nodes.odometry_sources`), with real nodes in one process."""

from __future__ import annotations

import time

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.parameter import Parameter
from std_msgs.msg import Float64, Float64MultiArray
from test_controller_node import path_msg, start_pair

from dpf_control.bags import cdr
from dpf_control.core.paths.geometry import Line
from dpf_control.core.paths.path import GeometricPath, to_poses
from dpf_control.ros.qos import LATCHED
from dpf_control.ros.rosutil import spin_until
from dpf_control.ros.simulator_node import SimulatorNode

pytestmark = pytest.mark.ros

WAIT = 20.0
LONG = GeometricPath([Line((0.0, 0.0), (500.0, 0.0))])


class Watcher:
    def __init__(self, context, executor) -> None:
        self.node = rclpy.create_node('watcher', context=context)
        executor.add_node(self.node)
        self.commands: list[tuple[float, cdr.WheelCommand]] = []
        self.errors: list[tuple[float, str]] = []
        self.node.create_subscription(
            Float64MultiArray, '/wheel_torques',
            lambda b: self.commands.append((time.monotonic(), cdr.decode_wheel_command(b))),
            1000, raw=True)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 100)
        self.path_pub = self.node.create_publisher(type(path_msg([])), '/path', LATCHED)
        self.speed_pub = self.node.create_publisher(Float64, '/desired_speed', 10)

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for s in msg.status:
            if 'dpf_controller' in s.name and s.level[0] == 2:
                self.errors.append((time.monotonic(), s.message))


def test_a_second_simulator_on_odom_stops_the_robot_until_it_is_gone(ros_context,
                                                                      executor) -> None:
    sim, ctl = start_pair(ros_context, executor, (0.0, 0.0, 0.0))
    watcher = Watcher(ros_context, executor)
    watcher.speed_pub.publish(Float64(data=1.0))
    watcher.path_pub.publish(path_msg(to_poses(LONG)))
    assert spin_until(executor, lambda: ctl.steps > 200, WAIT)
    assert any(c.data != (0.0, 0.0) for _, c in watcher.commands)   # driving
    # a second simulator, elsewhere on its own timeline, publishing on the same odom
    second = SimulatorNode('dpf_simulator_2', context=ros_context, parameter_overrides=[
        Parameter('mode', value='lockstep'), Parameter('initial_pose', value=[3.0, 1.0, 0.5])])
    executor.add_node(second)
    started = time.monotonic()
    assert spin_until(executor, lambda: any('two sources of odometry' in m
                                            for _, m in watcher.errors), WAIT), watcher.errors
    detected = ctl._sources.since
    error_at = next(t for t, m in watcher.errors if 'two sources of odometry' in m)
    print(f'two sources: declared {detected - started:.3f} s and reported '
          f'{error_at - started:.3f} s after the second simulator started')
    assert spin_until(executor, lambda: ctl.two_source_answers > 50, WAIT)
    # no torque beyond the stop: every command sent after the declaration is zero
    after = [c for t, c in watcher.commands if t > detected and c.sender == ctl._sender]
    assert after and all(c.data == (0.0, 0.0) for c in after), after[:5]
    # one source again: the second goes, the ERROR clears, the robot is driven again
    executor.remove_node(second)
    second.destroy_node()
    gone = time.monotonic()
    assert spin_until(executor, lambda: not ctl._sources.conflict, WAIT)
    assert spin_until(executor, lambda: any(
        t > gone and c.data != (0.0, 0.0) for t, c in watcher.commands), WAIT)
    assert ctl.diagnostic_status().level < 2
    assert sim.stopped is False
