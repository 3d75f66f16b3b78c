"""The simulator node steps the engine its ``engine`` parameter names, and publishes what the
engine observes: odometry from the chassis, joint states from the wheels."""

from __future__ import annotations

import math

import pytest
from test_sim_node import PERIOD_NS, WAIT, Probe, _ns, make_sim

from dpf_control.ros.rosutil import spin_until
from dpf_sim.engine import NativeEngine

pytestmark = pytest.mark.ros

STEPS = 100


def _drive(ros_context, executor, **params):
    sim = make_sim(ros_context, executor, mode='lockstep', **params)
    probe = Probe(ros_context, executor, answer=lambda k: [4.0, 2.0] if k < STEPS else None)
    assert spin_until(executor, lambda: sim.step_count >= STEPS, 10 * WAIT)
    last = STEPS * PERIOD_NS
    assert spin_until(executor, lambda: any(_ns(m.header.stamp) == last for m in probe.odom)
                      and any(_ns(m.header.stamp) == last for m in probe.joints), WAIT)
    odom = next(m for m in probe.odom if _ns(m.header.stamp) == last)
    joints = next(m for m in probe.joints if _ns(m.header.stamp) == last)
    return sim, odom, joints


def test_the_mujoco_engine_is_stepped_and_published(ros_context, executor) -> None:
    pytest.importorskip('mujoco')
    sim, odom, joints = _drive(ros_context, executor, engine='mujoco')
    assert sim.engine.name == 'mujoco' and sim.config.engine == 'mujoco'
    obs = sim.engine.observe()
    twist = odom.twist.twist
    assert (odom.pose.pose.position.x, twist.linear.x, twist.linear.y, twist.angular.z) == (
        obs.x, obs.v, obs.v_lat, obs.w)
    assert twist.linear.x > 0.05 and twist.angular.z > 0.0    # more torque right: a left turn
    assert tuple(joints.velocity) == obs.wheel_velocity and tuple(joints.effort) == obs.effort
    with pytest.raises(AssertionError, match='native engine only'):
        _ = sim.state


def test_with_slip_the_odometry_is_the_chassis_and_the_joints_the_wheels(ros_context,
                                                                         executor) -> None:
    sim, odom, joints = _drive(ros_context, executor, **{
        'plant.slip': True, 'plant.mu': 0.05, 'plant.torque_limit': 20.0})
    engine = sim.engine
    assert isinstance(engine, NativeEngine) and len(sim.state) == 10
    obs = engine.observe()
    assert (odom.twist.twist.linear.x, odom.twist.twist.linear.y) == (obs.v, obs.v_lat)
    assert tuple(joints.velocity) == obs.wheel_velocity
    rim = 0.5 * sim.config.robot.r * (joints.velocity[0] + joints.velocity[1])
    assert rim > odom.twist.twist.linear.x + 0.1       # the wheels spin on a slippery floor
    assert all(math.isfinite(v) for v in joints.position)
