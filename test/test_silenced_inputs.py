"""A 0-byte message does not silence a publisher (README, "Known middleware limits").

Fast DDS drops a DATA submessage whose payload is empty at reception (``MessageReceiver``: a
payload of size 0 is "invalid"), so a reliable reader never acknowledges that sequence number
and delivers nothing later from that writer, in order: the writer is silenced for good, with no
log. Only across processes (in one process the message does not travel on the wire), so the
bad publisher here is a process of its own (``raw_publisher.py``). A best-effort reader is not
stalled: the nodes watch each reliable input with one, warn on ``/diagnostics`` naming the
topic, recreate the reliable reader and take the latest message the watcher saw.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64, Float64MultiArray

from dpf_control.bags import cdr
from dpf_control.ros.controller_node import ControllerNode
from dpf_control.ros.qos import LATCHED
from dpf_control.ros.rosutil import spin_until
from dpf_control.ros.simulator_node import SimulatorNode

pytestmark = pytest.mark.ros

WAIT = 20.0
PUBLISHER = Path(__file__).with_name('raw_publisher.py')


def start_publisher(topic: str, msgtype: str, first: bytes, then: bytes) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(PUBLISHER), topic, msgtype, first.hex(),
                             then.hex()], stdout=subprocess.PIPE, text=True)


class Listener:
    """``/diagnostics`` statuses and ``wheel_torques`` commands, as they arrive."""

    def __init__(self, context, executor) -> None:
        self.node = rclpy.create_node('listener', context=context)
        executor.add_node(self.node)
        self.statuses: list = []
        self.commands: list[cdr.WheelCommand] = []
        self.node.create_subscription(DiagnosticArray, '/diagnostics',
                                      lambda m: self.statuses.extend(m.status), 100)
        self.node.create_subscription(
            Float64MultiArray, '/wheel_torques',
            lambda b: self.commands.append(cdr.decode_wheel_command(b)), 100, raw=True)

    def warned(self, topic: str) -> bool:
        return any(s.level[0] >= 1 and topic in s.message for s in self.statuses)


def stop(proc: subprocess.Popen) -> None:
    proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


@pytest.mark.parametrize('first', [b'', b'\x00\x01\x00\x00\x00\x00'], ids=['empty', 'truncated'])
def test_a_bad_desired_speed_does_not_silence_its_publisher(ros_context, executor,
                                                            first) -> None:
    ctl = ControllerNode(context=ros_context)
    executor.add_node(ctl)
    listener = Listener(ros_context, executor)
    proc = start_publisher('/desired_speed', 'std_msgs/msg/Float64', first,
                           serialize_message(Float64(data=0.7)))
    try:
        assert spin_until(executor, lambda: ctl.desired_speed == 0.7, WAIT), \
            'the valid messages after the bad one never arrived'
        assert spin_until(executor, lambda: listener.warned('/desired_speed'), WAIT), \
            [s.message for s in listener.statuses]
    finally:
        stop(proc)


def test_an_empty_odometry_does_not_silence_its_publisher(ros_context, executor) -> None:
    from test_controller_node import path_msg

    ctl = ControllerNode(context=ros_context)
    executor.add_node(ctl)
    listener = Listener(ros_context, executor)
    path_pub = listener.node.create_publisher(type(path_msg([])), '/path', LATCHED)
    import numpy as np
    path_pub.publish(path_msg(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])))
    assert spin_until(executor, lambda: ctl._answerer is not None and ctl._answerer.has_path,
                      WAIT)
    odom = Odometry()
    odom.header.stamp.sec = 7
    odom.header.frame_id, odom.child_frame_id = 'odom', 'base_link'
    odom.pose.pose.orientation.w = 1.0
    proc = start_publisher('/odom', 'nav_msgs/msg/Odometry', b'', serialize_message(odom))
    try:
        assert spin_until(executor, lambda: any(c.stamp == (7, 0) for c in listener.commands),
                          WAIT), 'the valid odometry after the empty one was never answered'
        assert spin_until(executor, lambda: listener.warned('/odom'), WAIT), \
            [s.message for s in listener.statuses]
    finally:
        stop(proc)


def test_an_empty_initialpose_does_not_silence_its_publisher(ros_context, executor) -> None:
    sim = SimulatorNode(context=ros_context, parameter_overrides=[
        Parameter('mode', value='lockstep')])
    executor.add_node(sim)
    listener = Listener(ros_context, executor)
    pose = PoseWithCovarianceStamped()
    pose.header.frame_id = 'odom'
    pose.pose.pose.position.x = 1.5
    pose.pose.pose.orientation.w = 1.0
    proc = start_publisher('/initialpose', 'geometry_msgs/msg/PoseWithCovarianceStamped', b'',
                           serialize_message(pose))
    try:
        assert spin_until(executor, lambda: abs(sim.engine.observe().x - 1.5) < 1e-9, WAIT), \
            'the valid initialpose after the empty one never arrived'
        assert spin_until(executor, lambda: listener.warned('/initialpose'), WAIT), \
            [s.message for s in listener.statuses]
    finally:
        stop(proc)


def test_the_middleware_limit_itself(ros_context, executor) -> None:
    """The reproduction without the package: a reliable reader gets nothing after a 0-byte
    message from a writer in another process, a best-effort one gets what follows. (Should a
    newer Fast DDS deliver both, this test says the watch is no longer needed.)"""
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    node = rclpy.create_node('limit_probe', context=ros_context)
    executor.add_node(node)
    reliable: list[float] = []
    best_effort: list[float] = []
    node.create_subscription(Float64, '/limit_probe', lambda m: reliable.append(m.data), 10)
    node.create_subscription(Float64, '/limit_probe', lambda m: best_effort.append(m.data),
                             QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    proc = start_publisher('/limit_probe', 'std_msgs/msg/Float64', b'',
                           serialize_message(Float64(data=2.0)))
    try:
        assert spin_until(executor, lambda: len(best_effort) >= 2, WAIT), best_effort
        assert reliable == []    # delivered with the same messages, had it not been held
    finally:
        stop(proc)
