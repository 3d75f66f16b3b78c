"""The protections through the two nodes in lockstep (one process): the controller reads the
simulator's joint_states (published before the odom of each state), holds its observers while
the applied torque differs from its command, and says so on /diagnostics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.parameter import Parameter
from std_msgs.msg import Float64
from test_robust_nodes import Probe, path_msg

from dpf_control.analysis import plant_study
from dpf_control.core.nodes.diagnostics import WARN
from dpf_control.core.paths.geometry import Arc, Line
from dpf_control.core.paths.path import GeometricPath, to_poses
from dpf_control.ros.controller_node import ControllerNode
from dpf_control.ros.rosutil import spin_until
from dpf_control.ros.simulator_node import SimulatorNode
from dpf_sim.params import RobotParams

pytestmark = pytest.mark.ros

P = RobotParams()
MIXED = GeometricPath([Line((0.0, 0.0), (5.0, 0.0)),
                       Arc((5.0, 3.0), 3.0, -math.pi / 2, math.pi / 2),
                       Line((8.0, 3.0), (8.0, 7.0))])
WEAK = {'plant.torque_limit': 5.0, 'plant.wheel_friction': 2.0}
"""5 N m motors and viscous friction 2 N m s/rad; the controller keeps its 200 N m."""


def _run(context, executor, protect: bool):  # type: ignore[no-untyped-def]
    sim = SimulatorNode(context=context, parameter_overrides=[
        Parameter('mode', value='lockstep'), Parameter('initial_pose', value=[0.0, 0.2, 0.0]),
        *(Parameter(k, value=v) for k, v in WEAK.items())])
    ctl = ControllerNode(context=context, parameter_overrides=[
        Parameter('stop_at_end', value=False), Parameter('protect', value=protect)])
    executor.add_node(sim)
    executor.add_node(ctl)
    probe = Probe(context, executor)
    probe.speed_pub.publish(Float64(data=2.0))
    probe.path_pub.publish(path_msg(to_poses(MIXED)))
    assert spin_until(executor, lambda: ctl.controller.path is not None, 10.0)
    assert spin_until(executor, lambda: sim.sim_time >= 5.0, 120.0)
    status = ctl.diagnostic_status()
    assert spin_until(executor, lambda: sim.sim_time >= 10.0, 120.0)
    probe.speed_pub.publish(Float64(data=0.3))        # within what the motors give
    assert spin_until(executor, lambda: sim.sim_time >= 30.0, 120.0)
    trace = probe.trace()
    h, _ = plant_study.true_cross_track(MIXED, trace, P.d)
    return trace, h, status


@pytest.mark.parametrize('protect', [False, True])
def test_weak_motors_wind_up_only_without_the_protections(ros_context, executor,
                                                           protect: bool) -> None:
    """The issue's case: without the protections (``protect: false``, the law on odometry
    alone) the torques sit at 200 N m, the observers and estimates wind up and the robot
    leaves the arc for good, even once 0.3 m/s is asked; with them it is within 5 cm from
    20 s on, and /diagnostics warns "observer held" while the motors are short."""
    trace, h, status = _run(ros_context, executor, protect)
    late = trace.t >= 20.0
    if not protect:
        assert np.abs(h[late]).max() > 1.0
        assert np.abs(trace.tau).max() == pytest.approx(200.0)
        return
    assert np.abs(h[late]).max() < 0.05
    assert status.level >= WARN and 'observer held' in status.message, status
