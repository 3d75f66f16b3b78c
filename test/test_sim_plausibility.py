"""The simulator refuses absurd combinations and poses, and nothing else changes
(:mod:`dpf_control.core.nodes.plausibility`)."""

from __future__ import annotations

import math

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from rclpy.parameter import Parameter

from dpf_control.ros.rosutil import spin_until
from dpf_control.ros.simulator_node import SimulatorNode

pytestmark = pytest.mark.ros

WAIT = 10.0


def test_a_payload_that_tips_the_robot_is_refused_at_start_and_at_run_time(
        ros_context, executor) -> None:
    with pytest.raises(ValueError, match='tips over'):
        SimulatorNode(context=ros_context, parameter_overrides=[
            Parameter('plant.payload_mass', value=1e4), Parameter('plant.payload_x', value=100.0)])
    sim = SimulatorNode(context=ros_context, parameter_overrides=[
        Parameter('plant.payload_mass', value=1e4), Parameter('plant.payload_x', value=0.5)])
    executor.add_node(sim)
    result = sim.set_parameters([Parameter('plant.payload_x', value=100.0)])[0]
    assert not result.successful and 'tips over' in result.reason
    assert sim.get_parameter('plant.payload_x').value == 0.5
    assert sim.config.plant.payload_x == 0.5


@pytest.mark.parametrize('where', [(2e6, 0.0), (0.0, -5e6), (math.nan, 0.0)])
def test_an_initialpose_beyond_the_path_limits_is_refused_with_a_warning(
        ros_context, executor, where) -> None:
    sim = SimulatorNode(context=ros_context, parameter_overrides=[
        Parameter('mode', value='lockstep'), Parameter('diagnostics_period', value=0.2)])
    executor.add_node(sim)
    node = rclpy.create_node('poser', context=ros_context)
    executor.add_node(node)
    warnings: list[str] = []
    node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: warnings.extend(
        s.message for s in m.status if s.level[0] == 1), 10)
    pub = node.create_publisher(PoseWithCovarianceStamped, '/initialpose', 10)
    assert spin_until(executor, lambda: pub.get_subscription_count() > 0, WAIT)
    before, steps = sim.engine.observe(), sim.step_count
    msg = PoseWithCovarianceStamped()
    msg.pose.pose.position.x, msg.pose.pose.position.y = where
    msg.pose.pose.orientation.w = 1.0
    pub.publish(msg)
    assert spin_until(executor, lambda: sim.rejected_poses == 1, WAIT)
    assert spin_until(executor, lambda: any('initialpose refused' in w for w in warnings),
                      WAIT), warnings
    assert sim.engine.observe() == before and sim.step_count == steps
