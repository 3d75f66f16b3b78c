"""Faults injected into a running closed loop of the real nodes (one process, real executor).

The controller killed (its node destroyed) and restarted, under both simulator modes; the
simulator restarted under a running controller, again and again; the robot moved by
``~/reset`` and ``/initialpose``; a second controller joining. Each run must go on (the path
is still followed, the simulator still steps) and nothing may diverge: the robot's speed
stays within the desired speed and ``P_l`` within a bound of the path.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
import rclpy
import rclpy.node
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rclpy.parameter import Parameter
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from dpf_control.bags import cdr
from dpf_control.core.law.regime import Regime
from dpf_control.core.nodes.diagnostics import ERROR
from dpf_control.core.paths.geometry import Arc, Line
from dpf_control.core.paths.path import GeometricPath
from dpf_control.ros.controller_node import ControllerNode
from dpf_control.ros.path_message import to_message
from dpf_control.ros.qos import LATCHED
from dpf_control.ros.rosutil import call_service, spin_until
from dpf_control.ros.simulator_node import SimulatorNode
from dpf_sim.params import RobotParams

pytestmark = pytest.mark.ros

P = RobotParams()
SPEED = 2.0
WAIT = 60.0          # generous wall-time limit of one condition (s)
REAL_TIME_FACTOR = 3.0  # realtime runs: 3 simulated seconds per wall second
# 40 m east, a left U-turn of radius 10, 40 m back west at y = 20
U_TURN = GeometricPath([Line((0.0, 0.0), (40.0, 0.0)),
                        Arc((40.0, 10.0), 10.0, -math.pi / 2, math.pi),
                        Line((40.0, 20.0), (0.0, 20.0))])
# Lockstep is deterministic: the speed loop is first order (no overshoot of the desired speed)
# and every start is on the path, at rest, facing along it. In realtime a loaded machine can
# starve the loop, the simulator then holding a torque for longer (up to command_timeout):
# looser bounds there, still far below a divergence. Realtime runs follow lines only (a
# starved loop coasts straight on).
BOUNDS = {'lockstep': (SPEED + 0.1, 0.25), 'realtime': (1.5 * SPEED, 0.5)}


class Monitor:
    """Watches ``/odom``: the speed, the distance of ``P_l`` to the path and its progress."""

    def __init__(self, context: rclpy.Context, executor: Any, path: GeometricPath,
                 mode: str) -> None:
        self.node = rclpy.node.Node('fault_monitor', context=context)
        self.path = path
        self.speed_bound, self.cross_track_bound = BOUNDS[mode]
        self.count = 0
        self.max_speed = 0.0
        self.min_speed = math.inf          # since the last watch_min_speed()
        self.max_cross_track = 0.0
        self.progress = 0.0
        self.stamp = (0, 0)
        self.copies = 0                    # consecutive messages with the same stamp
        self.node.create_subscription(Odometry, '/odom', self._on_odom, 100, raw=True)
        self.path_pub = self.node.create_publisher(PathMsg, '/path', LATCHED)
        self.pose_pub = self.node.create_publisher(PoseWithCovarianceStamped, '/initialpose',
                                                   10)
        self.reset = self.node.create_client(Trigger, '/dpf_simulator/reset')
        executor.add_node(self.node)

    def _on_odom(self, data: bytes) -> None:
        m = cdr.decode_odometry(data)
        yaw = 2.0 * math.atan2(m.qz, m.qw)
        x_l, y_l = m.x + P.d * math.cos(yaw), m.y + P.d * math.sin(yaw)
        index, proj = self.path.closest(x_l, y_l)
        self.count += 1
        self.copies = self.copies + 1 if (m.sec, m.nanosec) == self.stamp else 0
        self.stamp = (m.sec, m.nanosec)
        self.max_speed = max(self.max_speed, abs(m.vx))
        self.min_speed = min(self.min_speed, m.vx)
        self.max_cross_track = max(self.max_cross_track, abs(proj.distance))
        self.progress = self.path.global_s(index, proj)

    def watch_min_speed(self) -> None:
        self.min_speed = math.inf

    def check(self) -> None:
        assert self.max_speed < self.speed_bound, f'speed {self.max_speed} m/s'
        assert self.max_cross_track < self.cross_track_bound, f'{self.max_cross_track} m off'

    def advance(self, executor: Any, distance: float) -> None:
        """Spin until ``P_l`` has progressed ``distance`` further along the path."""
        target = self.progress + distance
        assert spin_until(executor, lambda: self.progress >= target, WAIT), (
            f'stalled at {self.progress:.2f} m of the path (wanted {target:.2f} m)')
        self.check()


def on_path_pose(s: float) -> list[float]:
    """base_link pose ``[x, y, yaw]`` that puts ``P_l`` at arc length ``s``, facing along."""
    x, y = U_TURN.point_at(s)
    yaw = U_TURN.heading_at(s)
    return [x - P.d * math.cos(yaw), y - P.d * math.sin(yaw), yaw]


def make_sim(context: rclpy.Context, executor: Any, mode: str, pose: list[float]
             ) -> SimulatorNode:
    sim = SimulatorNode(context=context, parameter_overrides=[
        Parameter('mode', value=mode), Parameter('initial_pose', value=pose),
        Parameter('real_time_factor', value=REAL_TIME_FACTOR)])
    executor.add_node(sim)
    return sim


def make_controller(context: rclpy.Context, executor: Any) -> ControllerNode:
    ctl = ControllerNode(context=context, parameter_overrides=[
        Parameter('desired_speed', value=SPEED), Parameter('stop_at_end', value=False)])
    executor.add_node(ctl)
    return ctl


def kill(executor: Any, node: rclpy.node.Node) -> None:
    """The node stops, then is destroyed: its timers cancelled, removed from the executor, the
    events the executor had queued for it drained, its handles destroyed."""
    for timer in list(node.timers):
        timer.cancel()
    executor.remove_node(node)
    drain(executor, node.context)
    node.destroy_node()


def drain(executor: Any, context: rclpy.Context) -> None:
    """Spin until a marker sent after everything queued so far comes back: the executor runs
    its events in order, so what it had queued before the marker has run."""
    marker = rclpy.node.Node('fault_drain', context=context)
    got: list[object] = []
    sub = marker.create_subscription(Float64, '~/marker', got.append, 10)
    pub = marker.create_publisher(Float64, '~/marker', 10)
    executor.add_node(marker)
    try:
        assert spin_until(executor, lambda: pub.get_subscription_count() > 0, WAIT)
        pub.publish(Float64(data=1.0))
        assert spin_until(executor, lambda: bool(got), WAIT)
    finally:
        executor.remove_node(marker)
        marker.destroy_subscription(sub)
        marker.destroy_node()


def start(context: rclpy.Context, executor: Any, mode: str, s: float = 0.5
          ) -> tuple[SimulatorNode, ControllerNode, Monitor]:
    sim = make_sim(context, executor, mode, on_path_pose(s))
    ctl = make_controller(context, executor)
    monitor = Monitor(context, executor, U_TURN, mode)
    monitor.path_pub.publish(to_message(U_TURN, 'odom', None))
    # the path is prepared off the control callback and taken at a later odometry
    assert spin_until(executor, lambda: ctl.controller.path is not None, WAIT)
    monitor.advance(executor, 2.0)
    return sim, ctl, monitor


@pytest.mark.parametrize('mode', ['lockstep', 'realtime'])
def test_controller_killed_and_restarted(ros_context, executor, mode) -> None:
    sim, ctl, monitor = start(ros_context, executor, mode)
    for _ in range(2):
        kill(executor, ctl)
        if mode == 'lockstep':   # the simulator waits, re-sending its state
            assert spin_until(executor, lambda: monitor.copies >= 1, WAIT)
            steps = sim.step_count
            assert spin_until(executor, lambda: monitor.copies >= 3, WAIT)
            assert sim.step_count == steps
        else:                    # the simulator runs on: held torque, then none (coasting)
            end = sim.sim_time + 2 * sim.config.command_timeout
            assert spin_until(executor, lambda e=end: sim.sim_time > e, WAIT)
        ctl = make_controller(ros_context, executor)
        monitor.advance(executor, 4.0)
    assert sim.conflicting_commands == 0


@pytest.mark.parametrize('mode', ['lockstep', 'realtime'])
def test_simulator_restarted_under_a_running_controller(ros_context, executor, mode) -> None:
    """Six restarts, at the start of the path and on its way back (the controller must
    re-acquire the path there, not drive to its old segment)."""
    sim, ctl, monitor = start(ros_context, executor, mode, s=73.0)
    for k in range(6):
        kill(executor, sim)
        # every restart puts the robot far from where it was (the path's start, then the way
        # back): a jump the controller must see, however far it got before the kill
        sim = make_sim(ros_context, executor, mode, on_path_pose(75.0 if k % 2 else 0.5))
        assert spin_until(executor, lambda s=sim: s.step_count > 5, WAIT), 'no chain'
        monitor.advance(executor, 2.0)
        assert sim.conflicting_commands == 0
    assert ctl.controller.relocations >= 6


def test_reset_and_initialpose_re_acquire_the_path(ros_context, executor) -> None:
    _, ctl, monitor = start(ros_context, executor, 'lockstep', s=72.0)
    monitor.advance(executor, 3.0)
    assert ctl.controller.segment == 2
    # ~/reset: back to the initial pose on the way back; then /initialpose: on the way out
    assert spin_until(executor, monitor.reset.service_is_ready, WAIT)
    assert call_service(executor, monitor.reset, Trigger.Request(), WAIT).success
    monitor.advance(executor, 2.0)
    msg = PoseWithCovarianceStamped()
    x, y, yaw = on_path_pose(10.0)
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = math.sin(yaw / 2), math.cos(
        yaw / 2)
    monitor.pose_pub.publish(msg)
    assert spin_until(executor, lambda: ctl.controller.segment == 0, WAIT)
    monitor.advance(executor, 3.0)
    assert ctl.controller.relocations == 2


def test_mode_switched_while_moving(ros_context, executor) -> None:
    """To trajectory tracking and back at 2 m/s: the reference starts where the robot is."""
    _, ctl, monitor = start(ros_context, executor, 'lockstep')
    monitor.advance(executor, 6.0)
    for mode, regime in (('trajectory_tracking', Regime.TRACKING),
                         ('path_following', Regime.FOLLOW)):
        monitor.watch_min_speed()
        assert ctl.set_parameters([Parameter('mode', value=mode)])[0].successful
        monitor.advance(executor, 4.0)
        assert ctl.last_output is not None and ctl.last_output.regime == regime
        assert monitor.min_speed > 0.95 * SPEED     # no braking for a reference behind
    assert ctl.controller.relocations == 2


@pytest.mark.parametrize('mode', ['lockstep', 'realtime'])
def test_a_second_controller_joining_is_reported_and_the_run_goes_on(ros_context, executor,
                                                                     mode) -> None:
    sim, first, monitor = start(ros_context, executor, mode)
    second = make_controller(ros_context, executor)
    assert spin_until(executor, lambda: sim.conflicting_commands > 10, WAIT)
    # both report it on /diagnostics: two publishers on wheel_torques, two senders per state
    assert spin_until(executor, lambda: first.diagnostic_status().level == ERROR, WAIT)
    assert 'another controller' in first.diagnostic_status().message
    assert sim.diagnostic_status().level == ERROR
    monitor.advance(executor, 4.0)
    assert second.steps > 0
    kill(executor, first)
    monitor.advance(executor, 2.0)
    conflicts = sim.conflicting_commands
    monitor.advance(executor, 2.0)
    assert sim.conflicting_commands == conflicts    # one controller again
