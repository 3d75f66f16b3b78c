"""End to end: the real simulator node and a probe node in one process on a real executor.

The probe publishes torques and reads back odometry, joint states and clock; the odometry in
lockstep mode is compared with the pure core (``Plant.step``) run on the same torques.
"""

from __future__ import annotations

import itertools
import math
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rclpy
import yaml
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from dpf_control.analysis.resources import config_file
from dpf_control.bags import cdr
from dpf_control.core.paths.geometry import wrap_angle
from dpf_control.ros.rosutil import call_service, spin_until
from dpf_control.ros.simulator_node import (
    MAX_CATCH_UP,
    SIM_DEFAULTS,
    SimulatorNode,
    build_config,
    main,
)
from dpf_sim import model
from dpf_sim.integrate import Plant
from dpf_sim.params import PlantOptions, RobotParams

pytestmark = pytest.mark.ros

PERIOD = 0.01
PERIOD_NS = 10_000_000
PROBE_DEPTH = 1000
WAIT = 5.0  # generous wall-time limit of one spin_until (s); normally ~0.1 s


def _ns(stamp: Any) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _yaw(msg: Odometry) -> float:
    q = msg.pose.pose.orientation
    assert q.x == 0.0 and q.y == 0.0
    return 2.0 * math.atan2(q.z, q.w)


class Probe:
    """A test node: torque publisher, state subscribers, initialpose and reset clients.

    With ``answer`` set, it replies to each new odometry stamp with ``answer(k)`` (k the step
    index of the stamp), once per stamp, as a lockstep controller does.
    """

    def __init__(self, context: rclpy.Context, executor: Any, answer: Any = None,
                 name: str = 'probe') -> None:
        self.node = rclpy.create_node(name, context=context)
        self.odom: list[Odometry] = []
        self.joints: list[JointState] = []
        self.clock: list[int] = []
        self.answer = answer
        self._answered: set[int] = set()
        self.torque_pub = self.node.create_publisher(Float64MultiArray, 'wheel_torques', 10)
        self.pose_pub = self.node.create_publisher(PoseWithCovarianceStamped, 'initialpose', 10)
        # deep queues: a realtime simulator behind the wall clock publishes up to
        # MAX_CATCH_UP steps at once, which a slow probe must not drop
        self.node.create_subscription(Odometry, 'odom', self._on_odom, PROBE_DEPTH)
        self.node.create_subscription(JointState, 'joint_states', self.joints.append,
                                      PROBE_DEPTH)
        self.node.create_subscription(Clock, 'clock', lambda m: self.clock.append(_ns(m.clock)),
                                      PROBE_DEPTH)
        self.reset_client = self.node.create_client(Trigger, '/dpf_simulator/reset')
        executor.add_node(self.node)

    def _on_odom(self, msg: Odometry) -> None:
        self.odom.append(msg)
        stamp = _ns(msg.header.stamp)
        if self.answer is not None and stamp not in self._answered:
            self._answered.add(stamp)
            tau = self.answer(stamp // PERIOD_NS)
            if tau is not None:
                self.send(tau)

    def send(self, tau: list[float]) -> None:
        self.torque_pub.publish(Float64MultiArray(data=tau))

    def stamps(self) -> list[int]:
        return [_ns(m.header.stamp) for m in self.odom]


def make_sim(context: rclpy.Context, executor: Any, **params: Any) -> SimulatorNode:
    overrides = [Parameter(name, value=value) for name, value in params.items()]
    sim = SimulatorNode(context=context, parameter_overrides=overrides)
    executor.add_node(sim)
    return sim


def _flatten(tree: dict[str, Any], prefix: str = '') -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(_flatten(value, f'{prefix}{key}.'))
        else:
            out[f'{prefix}{key}'] = value
    return out


def _yaml_parameters(path: Path) -> dict[str, Any]:
    data = yaml.safe_load(path.read_text())
    assert list(data) == ['/**/dpf_simulator']
    return _flatten(data['/**/dpf_simulator']['ros__parameters'])


# --- lockstep against the pure core -----------------------------------------------------------

def test_lockstep_odometry_matches_plant(ros_context, executor) -> None:
    steps = 150
    rng = np.random.default_rng(4)
    torques = [[float(a), float(b)] for a, b in rng.uniform(-5.0, 5.0, (steps, 2))]
    params = RobotParams().with_mass_factors(m_c=2.0)
    sim = make_sim(ros_context, executor, **{
        'robot.m_c': params.m_c, 'plant.torque_limit': 3.0, 'plant.wheel_friction': 0.1,
        'initial_pose': [1.0, -2.0, 0.4], 'initial_speed': 0.5, 'substeps': 3,
    })
    probe = Probe(ros_context, executor, answer=lambda k: torques[k] if k < steps else None)
    assert spin_until(executor, lambda: sim.step_count >= steps and
                      len(set(probe.stamps())) > steps and
                      len({_ns(m.header.stamp) for m in probe.joints}) > steps, WAIT)
    # the simulator waits on its last state: it re-sends it (unanswered) instead of stepping
    last = steps * PERIOD_NS
    assert spin_until(executor, lambda: sum(
        _ns(m.header.stamp) == last for m in probe.odom) >= 2, WAIT)
    assert sim.step_count == steps  # no extra steps from re-sends or duplicate answers

    plant = Plant(params, PlantOptions(torque_limit=3.0, wheel_friction=0.1))
    ref = [model.state_from_pose(1.0, -2.0, 0.4, params, speed=0.5)]
    for tau in torques:
        ref.append(plant.step(ref[-1], tau, PERIOD, 3))
    assert sim.state == ref[-1]  # bit for bit
    assert sim.sim_time == pytest.approx(steps * PERIOD, abs=1e-12)

    by_stamp = {_ns(m.header.stamp): m for m in probe.odom}
    assert sorted(by_stamp) == [k * PERIOD_NS for k in range(steps + 1)]
    for k, x in enumerate(ref):
        msg = by_stamp[k * PERIOD_NS]
        xo, yo, yaw = model.base_pose(x, params)
        assert msg.header.frame_id == 'odom' and msg.child_frame_id == 'base_link'
        assert abs(msg.pose.pose.position.x - xo) < 1e-12
        assert abs(msg.pose.pose.position.y - yo) < 1e-12
        assert abs(wrap_angle(_yaw(msg) - yaw)) < 1e-12
        assert abs(msg.twist.twist.linear.x - model.forward_speed(x[5], x[6], params)) < 1e-12
        assert abs(msg.twist.twist.angular.z - model.yaw_rate(x[5], x[6], params)) < 1e-12
        assert not any(msg.pose.covariance) and not any(msg.twist.covariance)

    joints = {_ns(m.header.stamp): m for m in probe.joints}
    assert sorted(joints) == sorted(by_stamp)
    for k, x in enumerate(ref):
        msg = joints[k * PERIOD_NS]
        assert list(msg.name) == ['right_wheel_joint', 'left_wheel_joint']
        assert list(msg.position) == [x[3], x[4]]
        assert list(msg.velocity) == [x[5], x[6]]
        expected = [0.0, 0.0] if k == 0 else list(plant.saturate(*torques[k - 1]))
        assert list(msg.effort) == expected
    assert any(abs(e) == 3.0 for m in probe.joints for e in m.effort)  # saturation was hit

    # The clock carries every step stamp, in order, never going backwards.
    assert spin_until(executor, lambda: set(probe.clock) >= set(by_stamp), WAIT)
    assert all(b >= a for a, b in itertools.pairwise(probe.clock))


def test_noise_goes_to_messages_not_to_the_true_state(ros_context, executor) -> None:
    steps = 20
    sim = make_sim(ros_context, executor, **{
        'noise.position': 0.01, 'noise.yaw': 0.002, 'noise.linear': 0.03,
        'noise.angular': 0.04, 'noise.wheel_velocity': 0.05, 'noise.seed': 9,
    })
    probe = Probe(ros_context, executor, answer=lambda k: [1.0, 0.8] if k < steps else None)
    assert spin_until(executor, lambda: sim.step_count >= steps
                      and len(set(probe.stamps())) > steps, WAIT)
    plant, params = Plant(RobotParams()), RobotParams()
    ref = [model.state_from_pose(0.0, 0.0, 0.0, params)]
    for _ in range(steps):
        ref.append(plant.step(ref[-1], (1.0, 0.8), PERIOD, 2))
    assert sim.state == ref[-1]
    last = next(m for m in probe.odom if _ns(m.header.stamp) == steps * PERIOD_NS)
    xo, _, _ = model.base_pose(ref[-1], params)
    assert last.pose.pose.position.x != xo
    assert abs(last.pose.pose.position.x - xo) < 0.1
    cov = last.pose.covariance
    assert (cov[0], cov[7], cov[35]) == pytest.approx((1e-4, 1e-4, 4e-6))
    assert (last.twist.covariance[0], last.twist.covariance[35]) == pytest.approx((9e-4, 16e-4))
    assert sum(abs(c) for c in cov) == pytest.approx(2e-4 + 4e-6)


# --- bad input ---------------------------------------------------------------------------------

def test_bad_torques_are_rejected_and_not_applied(ros_context, executor) -> None:
    sim = make_sim(ros_context, executor)
    probe = Probe(ros_context, executor)
    assert spin_until(executor, lambda: len(probe.odom) > 0, WAIT)  # re-sent step 0
    x0 = sim.state
    bad = [[1.0], [], [1.0, 2.0, 3.0], [math.nan, 0.0], [0.0, math.inf], [-math.inf, 1.0]]
    for tau in bad:
        probe.send(tau)
    assert spin_until(executor, lambda: sim.rejected_commands == len(bad), WAIT)
    assert sim.step_count == 0 and sim.state == x0
    assert all(_ns(m.header.stamp) == 0 for m in probe.odom)

    probe.send([1.0, 1.0])
    assert spin_until(executor, lambda: sim.step_count == 1, WAIT)
    assert sim.state == Plant(RobotParams()).step(x0, (1.0, 1.0), PERIOD, 2)

    # A finite but absurd torque overflows the integration: the node puts the robot at rest
    # and never publishes a non-finite value.
    before = sim.state
    probe.send([1e200, -1e200])
    assert spin_until(executor, lambda: any(_ns(m.header.stamp) == 2 * PERIOD_NS
                                            for m in probe.odom), WAIT)
    assert sim.step_count == 2
    assert all(math.isfinite(v) for v in sim.state)
    assert sim.state[5:] == (0.0, 0.0)
    assert sim.state[:5] == before[:5]
    for msg in probe.odom:
        p, t = msg.pose.pose, msg.twist.twist
        assert all(math.isfinite(v) for v in (p.position.x, p.position.y, p.orientation.z,
                                              p.orientation.w, t.linear.x, t.angular.z))
    # Even larger: the integration raises (math.cos(inf)); a finite but diverged state
    # (wheel rates ~1e198 rad/s) would overflow the published speed. Handled the same way.
    for k, tau in enumerate([[1.7e308, 0.0], [1e200, 1e200]]):
        probe.send(tau)
        assert spin_until(executor, lambda k=k: sim.step_count == 3 + k, WAIT)
        assert sim.state[5:] == (0.0, 0.0) and sim.state[:5] == before[:5]
    # ... and keeps working.
    probe.send([0.5, 0.5])
    assert spin_until(executor, lambda: sim.step_count == 5, WAIT)
    rest = (*before[:5], 0.0, 0.0)
    assert sim.state == Plant(RobotParams()).step(rest, (0.5, 0.5), PERIOD, 2)
    assert sim.rejected_commands == len(bad)


# --- the lockstep protocol: one command per state ------------------------------------------

def _command(tau: list[float], stamp_ns: int, sender: str | None) -> bytes:
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    return cdr.encode_wheel_command(tau[0], tau[1], sec, nanosec, sender)


def test_lockstep_applies_exactly_one_command_per_state(ros_context, executor, capfd) -> None:
    """A stamped command advances only the state it answers, once; others are ignored."""
    from rclpy.logging import LoggingSeverity

    sim = make_sim(ros_context, executor)
    sim.get_logger().set_level(LoggingSeverity.INFO)  # whatever an earlier run in this process set
    probe = Probe(ros_context, executor)
    assert spin_until(executor, lambda: len(probe.odom) > 0, WAIT)   # (re-sent) state 0
    x0 = sim.state
    probe.torque_pub.publish(_command([1.0, 1.0], 0, 'ctl_a'))
    probe.torque_pub.publish(_command([1.0, 1.0], 0, 'ctl_a'))     # a duplicate answer
    assert spin_until(executor, lambda: sim.ignored_commands == 1, WAIT)
    assert sim.step_count == 1 and sim.conflicting_commands == 0
    assert sim.state == Plant(RobotParams()).step(x0, (1.0, 1.0), PERIOD, 2)
    probe.torque_pub.publish(_command([9.0, -9.0], 0, 'ctl_b'))    # a second controller
    probe.torque_pub.publish(_command([9.0, -9.0], 3 * PERIOD_NS, 'ctl_a'))  # not sent yet
    assert spin_until(executor, lambda: sim.ignored_commands == 3, WAIT)
    assert sim.conflicting_commands == 1 and sim.step_count == 1
    # an unstamped [tau_r, tau_l] is applied to the current state, as before
    probe.send([1.0, 1.0])
    assert spin_until(executor, lambda: sim.step_count == 2, WAIT)
    probe.torque_pub.publish(_command([0.5, 0.5], 2 * PERIOD_NS, 'ctl_b'))
    assert spin_until(executor, lambda: sim.step_count == 3, WAIT)
    # the answer that came too early did not take the place of the real one
    probe.torque_pub.publish(_command([0.5, 0.5], 3 * PERIOD_NS, 'ctl_b'))
    assert spin_until(executor, lambda: sim.step_count == 4, WAIT)
    assert sim.ignored_commands == 3 and sim.conflicting_commands == 1
    assert sim.rejected_commands == 0
    err = capfd.readouterr().err
    assert 'two controllers answer the same states (ctl_a and ctl_b' in err, err
    assert 'ignored a command for the state at t = 0.000000 s (answered already' in err, err


def test_realtime_reports_two_controllers_answering_one_state(ros_context, executor) -> None:
    sim = make_sim(ros_context, executor, mode='realtime')
    probe = Probe(ros_context, executor)
    assert spin_until(executor, lambda: len(probe.odom) > 3, WAIT)
    stamp = _ns(probe.odom[-1].header.stamp)
    probe.torque_pub.publish(_command([1.0, 1.0], stamp, 'ctl_a'))
    probe.torque_pub.publish(_command([1.0, 1.0], stamp, 'ctl_a'))  # a re-answer: no conflict
    probe.torque_pub.publish(_command([2.0, 2.0], stamp, 'ctl_b'))
    assert spin_until(executor, lambda: sim.conflicting_commands == 1, WAIT)
    # realtime holds the latest command whatever it answers
    assert spin_until(executor, lambda: sim.applied_torque == (2.0, 2.0), WAIT)
    assert sim.ignored_commands == 0


# --- reset -----------------------------------------------------------------------------------

def test_initialpose_and_reset_service(ros_context, executor) -> None:
    sim = make_sim(ros_context, executor, initial_pose=[1.0, 2.0, 0.5], initial_speed=0.3)
    params = RobotParams()
    initial = model.state_from_pose(1.0, 2.0, 0.5, params, speed=0.3)
    assert sim.state == initial
    probe = Probe(ros_context, executor)
    for _ in range(3):
        count = sim.step_count
        probe.send([2.0, -1.0])
        assert spin_until(executor, lambda c=count: sim.step_count == c + 1, WAIT)
    assert sim.state != initial

    msg = PoseWithCovarianceStamped()
    msg.pose.pose.position.x, msg.pose.pose.position.y = -3.0, 4.0
    msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = math.sin(1.0), math.cos(1.0)
    probe.pose_pub.publish(msg)

    def placed() -> bool:
        return bool(probe.odom) and probe.odom[-1].pose.pose.position.x == pytest.approx(-3.0)

    assert spin_until(executor, placed, WAIT)
    odom = probe.odom[-1]
    assert odom.pose.pose.position.y == pytest.approx(4.0, abs=1e-12)
    assert _yaw(odom) == pytest.approx(2.0, abs=1e-12)
    assert odom.twist.twist.linear.x == 0.0 and odom.twist.twist.angular.z == 0.0
    assert model.base_pose(sim.state, params) == pytest.approx((-3.0, 4.0, 2.0), abs=1e-12)
    assert sim.state[5:] == (0.0, 0.0)
    # the clock is not reset: the new state is the next one (one period, nothing integrated)
    assert _ns(odom.header.stamp) == 4 * PERIOD_NS and sim.step_count == 4
    placed_state = sim.state
    # so an answer to the state before the move is not applied to the new one
    probe.torque_pub.publish(_command([2.0, -1.0], 3 * PERIOD_NS, 'ctl'))
    assert spin_until(executor, lambda: sim.ignored_commands == 1, WAIT)
    assert sim.state == placed_state

    # A non-finite pose (or a zero quaternion) is rejected.
    for bad in (math.nan, math.inf):
        msg.pose.pose.position.x = bad
        probe.pose_pub.publish(msg)
    msg.pose.pose.position.x = 0.0
    msg.pose.pose.orientation.z = msg.pose.pose.orientation.w = 0.0
    probe.pose_pub.publish(msg)
    msg.pose.pose.orientation.w = math.nan
    probe.pose_pub.publish(msg)
    assert spin_until(executor, lambda: sim.rejected_poses == 4, WAIT)
    assert sim.state == placed_state

    assert spin_until(executor, probe.reset_client.service_is_ready, WAIT)
    response = call_service(executor, probe.reset_client, Trigger.Request(), WAIT)
    assert response is not None and response.success
    assert sim.state == initial
    assert sim.step_count == 5
    # The robot then continues from the reset state.
    probe.send([2.0, -1.0])
    assert spin_until(executor, lambda: sim.step_count == 6, WAIT)
    assert sim.state == Plant(params).step(initial, (2.0, -1.0), PERIOD, 2)


# --- realtime ----------------------------------------------------------------------------------

def test_realtime_advances_and_command_timeout_zeroes_torque(ros_context, executor) -> None:
    rtf, timeout = 4.0, 0.2
    sim = make_sim(ros_context, executor, mode='realtime', real_time_factor=rtf,
                   command_timeout=timeout)
    probe = Probe(ros_context, executor)
    assert spin_until(executor, lambda: len(probe.joints) > 5, WAIT)
    assert all(list(m.effort) == [0.0, 0.0] for m in probe.joints)  # no command yet: zero
    assert sim.state[5:] == (0.0, 0.0)

    probe.send([2.0, 2.0])
    start = sim.step_count
    steps_after = int(2 * timeout / PERIOD)
    assert spin_until(executor, lambda: sim.step_count > start + steps_after + 5, WAIT)
    efforts = [tuple(m.effort) for m in probe.joints]
    driven = efforts.count((2.0, 2.0))
    # Held for command_timeout of simulated time (one step of slack either way), then zero.
    assert timeout / PERIOD - 1 <= driven <= timeout / PERIOD + 2, driven
    last_driven = max(i for i, e in enumerate(efforts) if e == (2.0, 2.0))
    assert all(e == (0.0, 0.0) for e in efforts[last_driven + 1:])
    assert len(efforts) - last_driven > 5
    assert sim.state[5] > 0.0 and sim.state[5] == sim.state[6]  # moved straight ahead

    # The simulation never runs ahead of real time times the factor.
    clock_start, wall_start = sim.sim_time, time.monotonic()
    assert spin_until(executor, lambda: sim.sim_time - clock_start >= 0.3 * rtf, WAIT)
    wall = time.monotonic() - wall_start
    advanced = sim.sim_time - clock_start
    # (a backlog of at most MAX_CATCH_UP steps may be caught up within the window; how far
    # below the bound it stays depends on the machine's load: see the timing test below)
    assert 0.0 < advanced <= rtf * wall + (MAX_CATCH_UP + 2) * PERIOD

    # Fresh commands are applied again.
    count = len(probe.joints)
    probe.send([-1.0, 1.0])
    assert spin_until(executor, lambda: any(tuple(m.effort) == (-1.0, 1.0)
                                            for m in probe.joints[count:]), WAIT)
    # Stamps of odom, joint states and clock agree and increase by one period per step.
    stamps = [_ns(m.header.stamp) for m in probe.joints]
    assert all(b - a == PERIOD_NS for a, b in itertools.pairwise(stamps))
    odom_stamps = set(probe.stamps())  # the clock of the last ones may still be in flight
    assert spin_until(executor, lambda: odom_stamps <= set(probe.clock), WAIT)


def _advance_at_factor_5(ros_context, executor) -> tuple[float, float]:
    sim = make_sim(ros_context, executor, mode='realtime', real_time_factor=1.0)
    assert spin_until(executor, lambda: sim.step_count > 3, WAIT)
    result = sim.set_parameters([Parameter('real_time_factor', value=5.0)])[0]
    assert result.successful
    assert sim.config.real_time_factor == 5.0
    start, wall_start = sim.sim_time, time.monotonic()
    assert spin_until(executor, lambda: sim.sim_time - start >= 2.0, WAIT)
    return sim.sim_time - start, time.monotonic() - wall_start


def test_real_time_factor_change_is_applied(ros_context, executor) -> None:
    advanced, wall = _advance_at_factor_5(ros_context, executor)
    assert 0.0 < advanced <= 5.0 * wall + (MAX_CATCH_UP + 2) * PERIOD  # never ahead of 5x


@pytest.mark.timing
def test_real_time_factor_paces_the_simulation(ros_context, executor) -> None:
    advanced, wall = _advance_at_factor_5(ros_context, executor)
    assert 1.5 * wall < advanced  # faster than 1x on an idle machine


@pytest.mark.timing
def test_realtime_keeps_up_with_the_factor(ros_context, executor) -> None:
    rtf = 4.0
    sim = make_sim(ros_context, executor, mode='realtime', real_time_factor=rtf)
    assert spin_until(executor, lambda: sim.step_count > 3, WAIT)
    clock_start, wall_start = sim.sim_time, time.monotonic()
    assert spin_until(executor, lambda: sim.sim_time - clock_start >= 1.2, WAIT)
    wall = time.monotonic() - wall_start
    assert 0.2 * rtf * wall < sim.sim_time - clock_start


# --- late subscribers --------------------------------------------------------------------------

def test_late_subscriber_gets_the_resent_state(ros_context, executor) -> None:
    sim = make_sim(ros_context, executor, initial_pose=[0.5, 0.0, 0.0])
    # the initial state was published (at activation, in make_sim) to nobody
    probe = Probe(ros_context, executor, name='late_probe')
    assert spin_until(executor, lambda: len(probe.odom) >= 2 and len(probe.clock) >= 2, WAIT)
    assert all(_ns(m.header.stamp) == 0 for m in probe.odom)
    assert probe.odom[0].pose.pose.position.x == pytest.approx(0.5)
    assert sim.step_count == 0  # waiting in lockstep: re-sending does not advance time
    # The late controller joins: its answer to the re-sent state advances one step.
    probe.send([1.0, 1.0])
    assert spin_until(executor, lambda: sim.step_count == 1 and
                      _ns(probe.odom[-1].header.stamp) == PERIOD_NS, WAIT)


def test_a_new_resend_period_counts_from_now(ros_context, executor) -> None:
    """Shortening ``resend_period`` applies at once, not after the old period has run out."""
    sim = make_sim(ros_context, executor, resend_period=1000.0)
    probe = Probe(ros_context, executor, name='late_probe')
    assert spin_until(executor, lambda: sim.count_subscribers(sim.resolve_topic_name('odom'))
                      > 0, WAIT)                          # the probe is connected, and
    assert probe.odom == []  # the initial state went to nobody; no re-send for 1000 s
    assert sim.set_parameters([Parameter('resend_period', value=0.1)])[0].successful
    assert spin_until(executor, lambda: len(probe.odom) >= 2, WAIT)
    assert all(_ns(m.header.stamp) == 0 for m in probe.odom)


# --- parameters --------------------------------------------------------------------------------

def test_config_file_keys_are_declared_with_the_same_defaults(ros_context) -> None:
    values = _yaml_parameters(config_file('sim.yaml'))
    # every YAML key declared, every parameter in YAML (diagnostics_period: not a SimConfig's)
    assert set(values) == set(SIM_DEFAULTS) | {'diagnostics_period'}
    sim = SimulatorNode(context=ros_context)
    try:
        for name, value in values.items():
            assert sim.has_parameter(name), name
            assert sim.get_parameter(name).value == value, name
            assert type(sim.get_parameter(name).value) is type(value), name
    finally:
        sim.destroy_node()
    build_config(values)  # the shipped file is valid


def test_params_file_overrides(ros_context, executor, tmp_path: Path) -> None:
    shipped = config_file('sim.yaml')
    sim = SimulatorNode(context=ros_context,
                        cli_args=['--ros-args', '--params-file', str(shipped)])
    sim.destroy_node()

    data = yaml.safe_load(shipped.read_text())
    ros = data['/**/dpf_simulator']['ros__parameters']
    ros['robot']['m_c'] = 60.0
    ros['control_period'] = 0.02
    ros['wheel_joints'] = ['r_joint', 'l_joint']
    ros['noise']['seed'] = 7
    ros['initial_pose'] = [1.0, 2.0, 3.0]
    path = tmp_path / 'sim.yaml'
    path.write_text(yaml.safe_dump(data))
    sim = SimulatorNode(context=ros_context, cli_args=['--ros-args', '--params-file', str(path)])
    executor.add_node(sim)
    assert sim.config.robot.m_c == 60.0
    assert sim.config.control_period == 0.02
    assert sim.config.wheel_joints == ('r_joint', 'l_joint')
    assert sim.config.noise.seed == 7
    assert model.base_pose(sim.state, sim.config.robot) == pytest.approx((1.0, 2.0, 3.0))
    probe = Probe(ros_context, executor)
    probe.send([1.0, 1.0])
    assert spin_until(executor, lambda: bool(probe.joints) and
                      _ns(probe.joints[-1].header.stamp) == 20_000_000, WAIT)
    assert list(probe.joints[-1].name) == ['r_joint', 'l_joint']


@pytest.mark.parametrize(('name', 'value', 'match'), [
    ('control_period', -0.01, 'control_period'),
    ('control_period', 0.0, 'control_period'),
    ('substeps', 0, 'substeps'),
    ('mode', 'fast', 'mode'),
    ('robot.m_c', -1.0, 'm_c'),
    ('robot.r', math.nan, r'robot\.r out of range'),  # refused by rclpy (its range)
    ('plant.torque_limit', -1.0, 'torque_limit'),
    ('plant.wheel_friction', -0.1, 'wheel_friction'),
    ('initial_pose', [0.0, math.nan, 0.0], 'initial_pose'),
    ('initial_pose', [0.0, 0.0], 'initial_pose'),
    ('real_time_factor', 0.0, 'real_time_factor'),
    ('command_timeout', -1.0, 'command_timeout'),
    ('wheel_joints', ['a', 'a'], 'wheel_joints'),
    ('noise.yaw', -0.1, 'yaw'),
    ('noise.seed', -3, 'seed'),
    ('odom_frame', '', 'odom_frame'),
    ('control_period', 'fast', 'control_period'),  # wrong type
    ('initial_pose', ['0', '0', '0'], 'initial_pose'),  # strings for a double array
    ('substeps', 2.0, 'substeps'),  # a double for an integer (integers for doubles are taken)
])
def test_invalid_parameters_refuse_to_start(ros_context, name: str, value: Any, match: str
                                            ) -> None:
    with pytest.raises(ValueError, match=match):
        SimulatorNode(context=ros_context, parameter_overrides=[Parameter(name, value=value)])


def test_run_time_parameter_changes(ros_context, executor) -> None:
    sim = make_sim(ros_context, executor)
    probe = Probe(ros_context, executor)
    for name, value in [('control_period', 0.02), ('robot.m_c', 10.0), ('mode', 'realtime'),
                        ('substeps', 4), ('wheel_joints', ['a', 'b'])]:
        result = sim.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful and 'read-only' in result.reason, name
    for name, value in [('real_time_factor', -1.0), ('command_timeout', 0.0),
                        ('noise.position', -1.0), ('initial_pose', [math.inf, 0.0, 0.0]),
                        ('resend_period', 0.0), ('initial_speed', math.nan)]:
        result = sim.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful and name.split('.')[-1] in result.reason, name
        assert sim.get_parameter(name).value != value
    assert sim.config == build_config(dict(SIM_DEFAULTS))

    # Accepted changes are applied: noise shows in the next published covariance,
    # initial_pose is used by the next reset.
    results = sim.set_parameters([Parameter('noise.position', value=0.1),
                                  Parameter('initial_pose', value=[5.0, 0.0, 0.0]),
                                  Parameter('command_timeout', value=1.0)])
    assert all(r.successful for r in results)
    assert sim.config.noise.position == 0.1 and sim.config.command_timeout == 1.0
    probe.send([1.0, 1.0])
    assert spin_until(executor, lambda: sim.step_count == 1 and bool(probe.odom) and
                      _ns(probe.odom[-1].header.stamp) == PERIOD_NS, WAIT)
    assert probe.odom[-1].pose.covariance[0] == pytest.approx(0.01)
    assert spin_until(executor, probe.reset_client.service_is_ready, WAIT)
    assert call_service(executor, probe.reset_client, Trigger.Request(), WAIT).success
    assert model.base_pose(sim.state, sim.config.robot)[0] == pytest.approx(5.0)


# --- command line ------------------------------------------------------------------------------

def test_executable_serves_a_lockstep_controller_and_stops_on_sigint(ros_context, executor
                                                                     ) -> None:
    """``python -m dpf_control.ros.simulator_node --ros-args --params-file ...`` in its own
    process."""
    cmd = [sys.executable, '-m', 'dpf_control.ros.simulator_node', '--ros-args', '--params-file',
           str(config_file('sim.yaml')), '-p', 'initial_pose:=[1.0, 2.0, 0.0]']
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        probe = Probe(ros_context, executor, answer=lambda k: [1.0, 1.0] if k < 10 else None)
        assert spin_until(executor, lambda: PERIOD_NS * 10 in probe.stamps(), 15.0)
        first = next(m for m in probe.odom if _ns(m.header.stamp) == 0)
        assert first.pose.pose.position.x == pytest.approx(1.0)
        assert first.pose.pose.position.y == pytest.approx(2.0)
        last = next(m for m in probe.odom if _ns(m.header.stamp) == PERIOD_NS * 10)
        assert last.pose.pose.position.x > 1.0
    finally:
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=10)
    assert proc.returncode == 0, out
    assert 'Traceback' not in out


def test_main_help_exits_zero_without_ros(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(['dpf_simulator', '--help'])
    assert exc.value.code == 0
    assert 'usage: dpf_simulator' in capsys.readouterr().out
    assert not rclpy.ok()  # the default context was never initialised
    with pytest.raises(SystemExit) as exc:
        main(['dpf_simulator', '--no-such-option'])
    assert exc.value.code == 2


def test_stop_time_holds_the_state(ros_context, executor) -> None:
    """Lockstep stepping stops at ``stop_time``; later torques are ignored."""
    import rclpy.node
    from nav_msgs.msg import Odometry
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64MultiArray

    from dpf_control.ros.rosutil import spin_until
    from dpf_control.ros.simulator_node import SimulatorNode

    sim = SimulatorNode(context=ros_context, parameter_overrides=[
        Parameter('stop_time', value=0.05)])
    node = rclpy.node.Node('driver', context=ros_context)
    executor.add_node(sim)
    executor.add_node(node)
    pub = node.create_publisher(Float64MultiArray, '/wheel_torques', 10)
    stamps: list[float] = []

    def on_odom(msg: Odometry) -> None:
        stamps.append(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)
        pub.publish(Float64MultiArray(data=[1.0, 1.0]))

    node.create_subscription(Odometry, '/odom', on_odom, 10)
    assert spin_until(executor, lambda: len(stamps) >= 8, 5.0)
    assert sim.step_count == 5
    assert max(stamps) == pytest.approx(0.05)
