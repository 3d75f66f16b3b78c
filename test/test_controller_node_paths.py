"""The controller node's path intake: bad and huge paths, quaternions, callbacks that fail."""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from std_msgs.msg import Float64MultiArray
from test_controller_node import MIXED, path_msg
from visualization_msgs.msg import MarkerArray

from dpf_control.core.nodes.diagnostics import ERROR, OK
from dpf_control.core.paths.path import MARKER_MAX_POINTS, GeometricPath, to_poses
from dpf_control.core.paths.pathspec import parse_spec_text
from dpf_control.ros.controller_node import ControllerNode
from dpf_control.ros.qos import LATCHED
from dpf_control.ros.rosutil import spin_until

pytestmark = pytest.mark.ros


def same_path(a: GeometricPath | None, b: GeometricPath) -> bool:
    """``a`` is ``b`` as the node read it: as many segments, the same length (to 1e-9)."""
    return a is not None and len(a) == len(b) and math.isclose(a.length, b.length,
                                                               rel_tol=1e-9)


class Feeder:
    """A controller alone, fed path and odometry by a test node that records the torques."""

    def __init__(self, context, executor) -> None:
        import rclpy.node

        self.executor = executor
        self.ctl = ControllerNode(context=context)
        executor.add_node(self.ctl)
        self.node = rclpy.node.Node('feeder', context=context)
        executor.add_node(self.node)
        self.path_pub = self.node.create_publisher(PathMsg, '/path', LATCHED)
        self.odom_pub = self.node.create_publisher(Odometry, '/odom', 10)
        self.torques: list[list[float]] = []
        self.markers: list[MarkerArray] = []
        self.node.create_subscription(Float64MultiArray, '/wheel_torques',
                                      lambda m: self.torques.append(list(m.data)), 100)
        self.node.create_subscription(MarkerArray, '/dpf_controller/markers',
                                      self.markers.append, LATCHED)
        self.stamp = 0
        assert spin_until(executor, lambda: self.odom_pub.get_subscription_count() > 0, 5.0)

    def send_path(self, msg: PathMsg) -> None:
        self.path_pub.publish(msg)

    def wait_path(self, path: GeometricPath | None = None) -> None:
        if path is None:
            ok = spin_until(self.executor, lambda: self.ctl.pending_path is not None, 30.0)
        else:
            ok = spin_until(self.executor, lambda: self._has(path), 30.0)
        assert ok

    def _has(self, path: GeometricPath) -> bool:
        """``path`` prepared (waiting for the next odometry) or in use."""
        return (same_path(self.ctl.pending_path, path)
                or same_path(self.ctl.controller.path, path))

    def odom(self, x=0.0, y=0.0, q=(0.0, 0.0, 0.0, 1.0), v=0.5) -> bool:
        """Send the next state; True when it was answered by one torque."""
        self.stamp += 1
        msg = Odometry()
        msg.header.stamp.sec = self.stamp
        msg.pose.pose.position.x, msg.pose.pose.position.y = float(x), float(y)
        o = msg.pose.pose.orientation
        o.x, o.y, o.z, o.w = (float(c) for c in q)
        msg.twist.twist.linear.x = float(v)
        n = len(self.torques)
        self.odom_pub.publish(msg)
        return spin_until(self.executor, lambda: len(self.torques) > n, 5.0)


def sparse_msg(poses) -> PathMsg:
    return path_msg(np.asarray(poses, dtype=float))


@pytest.mark.parametrize('poses', [
    [(0.0, 0.0, 0.0), (1e307, 0.0, 0.0)],                  # dpf_path "line 1e307"
    [(1e308, 0.0, 0.0), (1e308, 1.0, 0.0)],
    [(-1e308, -1e308, 0.0), (0.0, 0.0, 0.0)],
])
def test_a_path_that_used_to_kill_the_node_is_refused(ros_context, executor, poses) -> None:
    f = Feeder(ros_context, executor)
    f.send_path(path_msg(to_poses(MIXED)))
    f.wait_path()
    assert f.odom()
    kept = f.ctl.controller.path
    f.send_path(sparse_msg(poses))
    assert spin_until(executor, lambda: f.ctl.refused_paths == 1, 30.0)
    for _ in range(5):
        assert f.odom()                      # still answering, on the kept path
    assert f.ctl.controller.path is kept
    assert all(np.isfinite(t).all() for t in f.torques)


def test_an_exception_in_the_control_step_answers_zero_torque(ros_context, executor) -> None:
    f = Feeder(ros_context, executor)
    f.send_path(path_msg(to_poses(MIXED)))
    f.wait_path()
    assert f.odom()
    assert f.torques[-1] != [0.0, 0.0]

    def broken(*args):
        raise OverflowError('math range error')

    f.ctl.controller.step = broken
    for _ in range(3):
        assert f.odom()
        assert f.torques[-1] == [0.0, 0.0]
    del f.ctl.controller.step                  # repaired: answers go on
    assert f.odom()
    assert f.torques[-1] != [0.0, 0.0]


def test_odometry_is_answered_while_a_path_is_prepared(ros_context, executor) -> None:
    f = Feeder(ros_context, executor)
    f.send_path(path_msg(to_poses(MIXED)))
    f.wait_path()
    assert f.odom()
    release = threading.Event()
    prepare = f.ctl.path_worker.work

    def slow(msg):
        release.wait(30.0)
        return prepare(msg)

    f.ctl.path_worker.work = slow
    big = parse_spec_text('start 0 0 0; line 2000; arc 50 180; line 2000')
    f.send_path(path_msg(to_poses(big, 0.05)))          # ~82,000 poses
    assert spin_until(executor, lambda: f.ctl.path_worker.busy, 10.0)
    answered = [f.odom() for _ in range(50)]
    assert f.ctl.path_worker.busy                   # all of them while it was being prepared
    assert all(answered)
    assert f.ctl.pending_path is None and same_path(f.ctl.controller.path, MIXED)  # still used
    release.set()
    f.wait_path(big)
    assert f.odom()
    assert len(f.ctl.controller.path) == 3


def test_large_path_markers_are_decimated(ros_context, executor) -> None:
    f = Feeder(ros_context, executor)
    n = MARKER_MAX_POINTS * 3 // 2             # more segments than marker points
    poses = to_poses(parse_spec_text(f'line {0.3 * n}'), 0.3)
    poses[:, 2] += 1e-3        # read sparse: n - 1 tiny arcs, each drawn with 2 points or more
    f.send_path(sparse_msg(poses[:n]))
    assert spin_until(executor, lambda: f.markers, 60.0)
    points = sum(len(m.points) for m in f.markers[-1].markers)
    assert 2 <= points <= MARKER_MAX_POINTS
    assert len(f.ctl.pending_path or f.ctl.controller.path) == n - 1


def test_scaled_quaternions_in_a_path_are_normalised(ros_context, executor) -> None:
    f = Feeder(ros_context, executor)
    msg = sparse_msg([(0.0, 0.0, 0.0), (4.0, 0.0, 0.0)])
    for ps in msg.poses:
        q = ps.pose.orientation
        q.x, q.z, q.w = 0.3, 0.2, 0.5          # not unit; yaw of the unit one is ~0.79 rad
    msg.poses[0].pose.orientation.x = 0.0
    msg.poses[0].pose.orientation.z = 0.0      # (0, 0, 0, 0.5): yaw 0: the line 4
    f.send_path(msg)
    f.wait_path()
    assert f.ctl.pending_path == parse_spec_text('line 4')


def test_zero_quaternions_are_refused(ros_context, executor) -> None:
    f = Feeder(ros_context, executor)
    msg = sparse_msg([(0.0, 0.0, 0.0), (4.0, 0.0, 0.0)])
    msg.poses[0].pose.orientation.w = 0.0      # (0, 0, 0, 0)
    f.send_path(msg)
    f.send_path(path_msg(to_poses(MIXED)))
    f.wait_path(MIXED)
    assert f.odom()
    assert f.torques[-1] != [0.0, 0.0]
    assert f.ctl.diagnostic_status().level == OK
    assert f.odom(q=(0.0, 0.0, 0.0, 0.0))        # no orientation: zero torque
    assert f.torques[-1] == [0.0, 0.0] and f.ctl.invalid_odometry == 1
    report = f.ctl.diagnostic_status()           # and an unusable state on /diagnostics
    assert report.level == ERROR and report.values['refused_odometry'] == '1'
    assert f.odom(q=(0.0, 0.0, 0.0, 3.0))        # scaled: as (0, 0, 0, 1)
    assert f.torques[-1] != [0.0, 0.0]


def test_odometry_with_nan_or_inf_is_answered_with_zero_torque(ros_context, executor) -> None:
    f = Feeder(ros_context, executor)
    f.send_path(path_msg(to_poses(MIXED)))
    f.wait_path()
    assert f.odom()
    assert f.torques[-1] != [0.0, 0.0]
    steps = f.ctl.steps
    for count, bad in enumerate(({'x': math.nan}, {'y': math.inf}, {'v': -math.inf},
                                 {'q': (0.0, 0.0, math.nan, 1.0)}), start=1):
        assert f.odom(**bad), bad
        assert f.torques[-1] == [0.0, 0.0], bad
        assert f.ctl.invalid_odometry == count, bad
    assert f.ctl.steps == steps                  # no control step on those
    assert f.odom()                              # a good state: a control step again
    assert f.torques[-1] != [0.0, 0.0] and f.ctl.steps == steps + 1


def test_guarded_callbacks_log_and_fall_back(ros_context) -> None:
    import rclpy.node

    from dpf_control.ros.rosutil import guarded

    node = rclpy.node.Node('guard', context=ros_context)
    calls: list[str] = []

    def boom(x):
        calls.append('boom')
        raise ZeroDivisionError(x)

    try:
        quiet = guarded(node, boom)
        assert quiet(1) is None
        loud = guarded(node, boom, lambda x: f'fallback {x}', log_period=60.0)
        assert [loud(i) for i in range(3)] == ['fallback 0', 'fallback 1', 'fallback 2']
        assert calls == ['boom'] * 4
        assert loud.__name__ == 'boom'
    finally:
        node.destroy_node()


def test_simulator_callbacks_survive_exceptions(ros_context, executor) -> None:
    from std_srvs.srv import Trigger

    from dpf_control.ros.rosutil import call_service
    from dpf_control.ros.simulator_node import SimulatorNode

    sim = SimulatorNode(context=ros_context)
    executor.add_node(sim)

    def broken(*args):
        raise RuntimeError('broken')

    sim._set_state = broken                   # used by ~/reset
    import rclpy.node

    node = rclpy.node.Node('caller', context=ros_context)
    executor.add_node(node)
    client = node.create_client(Trigger, '/dpf_simulator/reset')
    assert spin_until(executor, client.service_is_ready, 5.0)
    response = call_service(executor, client, Trigger.Request(), timeout=10.0)
    assert response is not None and not response.success
    del sim._set_state
    response = call_service(executor, client, Trigger.Request(), timeout=10.0)
    assert response is not None and response.success


def test_the_same_path_again_keeps_the_progress(ros_context, executor) -> None:
    """Re-sending the path in use (two laps of a circle) does not send the robot back a lap."""
    f = Feeder(ros_context, executor)
    laps = parse_spec_text('start 0 -5 0; arc 5 720')
    f.send_path(path_msg(to_poses(laps)))
    f.wait_path(laps)
    for deg in range(0, 560, 10):                 # round the circle, into the second lap
        a = math.radians(deg) - math.pi / 2
        yaw = a + math.pi / 2
        assert f.odom(5 * math.cos(a), 5 * math.sin(a), (0, 0, math.sin(yaw / 2),
                                                         math.cos(yaw / 2)))
    assert f.ctl.controller.segment == 3
    worker = f.ctl.path_worker
    prepared = []                                  # the paths the worker has prepared since
    work = worker.work
    worker.work = lambda msg: (prepared.append(msg), work(msg))[1]
    f.send_path(path_msg(to_poses(laps)))          # the same again
    # prepared (at once: the poses in use again) and its outcome taken by the node
    assert spin_until(executor, lambda: prepared and not worker.busy and not worker.unclaimed,
                      30.0)
    assert f.ctl.pending_path is None
    a = math.radians(560) - math.pi / 2       # one more 10 deg step (0.87 m: no re-acquisition)
    assert f.odom(5 * math.cos(a), 5 * math.sin(a), (0, 0, math.sin(a / 2 + math.pi / 4),
                                                     math.cos(a / 2 + math.pi / 4)))
    assert f.ctl.controller.segment == 3           # not taken up again on the first lap


def test_a_robot_that_does_not_move_is_reported_stuck(ros_context, executor) -> None:
    """A speed commanded, the odometry's stamps advance, the pose does not: ERROR after
    ``diagnostics.stuck_time`` (5 s of odometry time), not before."""
    f = Feeder(ros_context, executor)
    f.send_path(path_msg(to_poses(MIXED)))
    f.wait_path(MIXED)
    assert f.ctl.desired_speed > 0.0
    for _ in range(5):                           # stamps 1 s .. 5 s: stalled for 4 s
        assert f.odom()
    assert f.ctl.diagnostic_status().level < ERROR      # (saturated: a WARN)
    assert f.odom()                              # 5 s without progress
    report = f.ctl.diagnostic_status()
    assert report.level == ERROR and report.message.startswith('stuck: 0.0 cm travelled where')
    assert 'short for 5.0 s' in report.message
    assert f.odom(x=1.5)                 # it moved (twice the 0.5 m asked): no longer stuck
    assert f.ctl.diagnostic_status().level < ERROR
