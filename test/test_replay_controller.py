"""A replayed /odom stream drives the controller node to the torques that were recorded."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray

from dpf_control.analysis.scenario import load_runs
from dpf_control.bags import cdr
from dpf_control.bags.reader import read_deserialized
from dpf_control.ros.controller_node import ControllerNode
from dpf_control.ros.player import Player
from dpf_control.ros.rosutil import spin_until
from dpf_control.ros.runner import controller_parameters, run_scenario

pytestmark = pytest.mark.ros

SCENARIO = {
    'name': 'replayed', 'path': 'start 0 0 0; line 3; arc -2 90', 'desired_speed': 1.2,
    'duration': 3.0, 'initial': {'x': -0.3, 'y': 0.4, 'yaw_deg': -20.0},
}


def test_replayed_odometry_gives_the_recorded_torques(ros_context, executor, tmp_path) -> None:
    from conftest import DOMAIN_ID

    (run,) = load_runs(SCENARIO)
    run_scenario(run, tmp_path / 'bag', domain_id=DOMAIN_ID)
    recorded: dict[tuple[int, int] | None, tuple[float, ...]] = {}
    for m in read_deserialized(tmp_path / 'bag', ['/wheel_torques']):
        stamp, _ = cdr.parse_stamp_label(m.msg.layout.dim[0].label)
        recorded[stamp] = tuple(m.msg.data)
    assert len(recorded) >= 300 and None not in recorded   # every answer is stamped

    ctl = ControllerNode(context=ros_context, parameter_overrides=[
        Parameter(k, value=v) for k, v in controller_parameters(run).items()])
    got: list[cdr.WheelCommand] = []
    ctl.create_subscription(Float64MultiArray, '/wheel_torques',
                            lambda m: got.append(cdr.decode_wheel_command(m)), 1000, raw=True)
    executor.add_node(ctl)
    # topics are not ordered with respect to each other: the path first, then the odometry
    setup = Player(tmp_path / 'bag', rate=5.0, topics=['/path', '/desired_speed'],
                   context=ros_context, node_name='setup_player')
    executor.add_node(setup)
    assert setup.wait_for_subscribers(executor, timeout=5.0)
    setup.play(executor)
    assert spin_until(executor, lambda: ctl.pending_path is not None, 5.0)
    player = Player(tmp_path / 'bag', rate=5.0, topics=['/odom'], context=ros_context)
    executor.add_node(player)
    assert player.wait_for_subscribers(executor, timeout=5.0)
    stats = player.play(executor)
    n_odom = stats.published['/odom']
    assert spin_until(executor, lambda: len(got) >= n_odom, 10.0)
    # the recorded run re-sent its first state while it waited for the path: those copies
    # are answered here too, with the same torques; state by state the answers are the same
    replayed = {c.stamp: c.data for c in got}
    assert all(replayed[c.stamp] == c.data for c in got)
    assert sorted(replayed) == sorted(recorded)
    np.testing.assert_allclose(np.array([replayed[k] for k in sorted(recorded)]),
                               np.array([recorded[k] for k in sorted(recorded)]),
                               rtol=0, atol=1e-12)
