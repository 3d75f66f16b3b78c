"""The speed plan end to end: controller and simulator nodes in lockstep, weak motors."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.parameter import Parameter
from std_msgs.msg import Float64
from test_controller_node import Probe, distances, path_msg

from dpf_control.core.paths.path import to_poses
from dpf_control.core.paths.pathspec import parse_spec_text
from dpf_control.ros.controller_node import ControllerNode
from dpf_control.ros.rosutil import spin_until
from dpf_control.ros.simulator_node import SimulatorNode

pytestmark = pytest.mark.ros

TIGHT = parse_spec_text('start 0 0 0; line 6; arc 0.5 90; line 6; arc -0.6 180; line 6')
LIMIT = 15.0


@pytest.mark.parametrize('speed_plan', [True, False])
def test_weak_motors_on_tight_arcs_through_the_nodes(ros_context, executor, speed_plan) -> None:
    """3 m/s on R = 0.5 and 0.6 m arcs with 15 N m motors (plant saturation = controller
    limit): with the plan the robot stays within 5 cm, saturates in under 1 % of the steps and
    is back at v_d on the middle line; without it, it leaves the path."""
    sim = SimulatorNode(context=ros_context, parameter_overrides=[
        Parameter('mode', value='lockstep'),
        Parameter('initial_pose', value=[0.0, 0.0, 0.0]),
        Parameter('plant.torque_limit', value=LIMIT)])
    ctl = ControllerNode(context=ros_context, parameter_overrides=[
        Parameter('torque_limit', value=LIMIT), Parameter('speed_plan', value=speed_plan)])
    executor.add_node(sim)
    executor.add_node(ctl)
    probe = Probe(ros_context, executor)
    probe.speed_pub.publish(Float64(data=3.0))
    probe.path_pub.publish(path_msg(to_poses(TIGHT)))
    assert spin_until(executor, lambda: ctl.controller.path is not None, 5.0)
    done = spin_until(executor, lambda: bool(ctl.last_output and ctl.last_output.finished)
                      or len(probe.odom) > 3000, 120.0)
    assert done
    track = probe.pl_track()
    dist = distances(TIGHT, track)
    converged = int(np.argmax(dist < 0.01))
    tau = np.array(probe.torques)
    saturated = float(np.mean(np.max(np.abs(tau), axis=1) >= LIMIT * (1.0 - 1e-9)))
    # top speed of P_o on the middle line (segment 2), by the progress of P_l
    s_mid = (TIGHT.offsets[2], TIGHT.offsets[3])
    index, top = 0, 0.0
    for _, x, y, v in track:
        index, proj = TIGHT.locate(x, y, index)
        if s_mid[0] < TIGHT.global_s(index, proj) < s_mid[1]:
            top = max(top, v)
    print(f'speed_plan={speed_plan}: max {np.max(dist[converged:]) * 100:.2f} cm after '
          f'convergence, {saturated * 100:.2f} % saturated, {top:.3f} m/s on the middle line')
    if speed_plan:
        assert ctl.last_output.finished
        assert np.max(dist[converged:]) < 0.05
        assert saturated < 0.01
        assert top >= 0.95 * 3.0
    else:
        assert np.max(dist[converged:]) > 0.3
