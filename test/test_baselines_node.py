"""``dpf_controller`` with the velocity-level modes, driving the simulator node in lockstep."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.parameter import Parameter
from std_msgs.msg import Float64, Float64MultiArray
from test_controller_node import MIXED, P, Probe, path_msg, start_pair

from dpf_control.bags import controller_state
from dpf_control.core.law.controller import ControllerConfig
from dpf_control.core.law.regime import Regime
from dpf_control.core.loop import closed_loop
from dpf_control.core.paths.path import to_poses
from dpf_control.ros.rosutil import spin_until

pytestmark = pytest.mark.ros


def test_pure_pursuit_mode_drives_the_simulator_to_the_end(ros_context, executor) -> None:
    start = (-1.0, 0.4, 0.0)
    _, ctl = start_pair(ros_context, executor, start, mode='regulated_pure_pursuit')
    probe = Probe(ros_context, executor)
    states: list[dict[str, float]] = []
    probe.node.create_subscription(
        Float64MultiArray, '/dpf_controller/state',
        lambda m: states.append(controller_state.decode(m.layout.dim[0].label, m.data)), 10)
    probe.speed_pub.publish(Float64(data=1.0))
    probe.path_pub.publish(path_msg(to_poses(MIXED)))
    assert spin_until(executor, lambda: ctl.controller.path is not None, 5.0)
    done = spin_until(executor, lambda: bool(ctl.last_output and ctl.last_output.finished), 90.0)
    assert done, f'did not finish: {ctl.last_output}'
    assert type(ctl.controller).__name__ == 'RegulatedPurePursuit'
    track = probe.pl_track()                     # P_l; pure pursuit steers base_link P_o
    base = track[:, 1:3] - P.d * np.column_stack([np.cos(yaws(probe)), np.sin(yaws(probe))])
    end = MIXED.end
    assert math.hypot(base[-1, 0] - end[0], base[-1, 1] - end[1]) < 0.05
    assert abs(track[-1, 3]) < 0.02
    assert all(np.isfinite(tau).all() and np.max(np.abs(tau)) <= 200.0
               for tau in probe.torques)
    assert spin_until(executor, lambda: bool(states), 5.0)
    cs = controller_state
    assert cs.name_of(states[-1]['mode'], cs.MODES) == 'regulated_pure_pursuit'
    assert {cs.name_of(s['regime'], cs.REGIMES) for s in states} >= {'pursuit'}
    # the pure core on the same case ends at the same place
    core = closed_loop.run(MIXED, ControllerConfig(mode='regulated_pure_pursuit'),
                           initial_pose=start, desired_speed=1.0, duration=track[-1, 0] + 5.0)
    assert math.hypot(core.x[-1] - base[-1, 0], core.y[-1] - base[-1, 1]) < 0.05


def yaws(probe: Probe) -> np.ndarray:
    return np.array([2.0 * math.atan2(m.pose.pose.orientation.z, m.pose.pose.orientation.w)
                     for m in probe.odom])


def test_mode_changes_at_run_time_keep_the_path(ros_context, executor) -> None:
    _, ctl = start_pair(ros_context, executor, (0.0, 0.3, 0.0), stop_at_end=False)
    probe = Probe(ros_context, executor)
    probe.speed_pub.publish(Float64(data=1.0))
    probe.path_pub.publish(path_msg(to_poses(MIXED)))
    assert spin_until(executor, lambda: len(probe.torques) > 200, 30.0)
    result = ctl.set_parameters([Parameter('mode', value='stanley')])[0]
    assert result.successful
    n = len(probe.torques)
    assert spin_until(executor, lambda: len(probe.torques) > n + 300, 30.0)
    assert type(ctl.controller).__name__ == 'Stanley'
    assert ctl.controller.path is not None and ctl.last_output.regime == Regime.STANLEY
    result = ctl.set_parameters([Parameter('stanley.k', value=-1.0)])[0]
    assert not result.successful and 'stanley.k out of range' in result.reason   # rclpy's
    result = ctl.set_parameters([Parameter('stanley.k', value=0.0)])[0]   # in range: the node's
    assert not result.successful and 'k must be in (0, 1000]' in result.reason
    assert all(np.isfinite(tau).all() for tau in probe.torques)
