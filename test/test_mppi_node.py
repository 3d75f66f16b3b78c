"""``dpf_controller`` in mode ``mppi`` driving the simulator node in lockstep to the path's end."""

from __future__ import annotations

import math

import numpy as np
import pytest
from std_msgs.msg import Float64, Float64MultiArray
from test_baselines_node import yaws
from test_controller_node import P, Probe, path_msg, start_pair

from dpf_control.bags import controller_state
from dpf_control.core.law.controller import ControllerConfig
from dpf_control.core.loop import closed_loop
from dpf_control.core.paths.path import to_poses
from dpf_control.core.paths.pathspec import parse_spec_text
from dpf_control.ros.rosutil import spin_until

pytestmark = pytest.mark.ros

PATH = parse_spec_text('start 0 0 0; line 3; arc 2 90')


def test_mppi_mode_drives_the_simulator_to_the_end(ros_context, executor) -> None:
    start = (-0.5, 0.3, 0.0)
    _, ctl = start_pair(ros_context, executor, start, mode='mppi')
    probe = Probe(ros_context, executor)
    states: list[dict[str, float]] = []
    probe.node.create_subscription(
        Float64MultiArray, '/dpf_controller/state',
        lambda m: states.append(controller_state.decode(m.layout.dim[0].label, m.data)), 10)
    probe.speed_pub.publish(Float64(data=1.0))
    probe.path_pub.publish(path_msg(to_poses(PATH)))
    assert spin_until(executor, lambda: ctl.controller.path is not None, 5.0)
    done = spin_until(executor, lambda: bool(ctl.last_output and ctl.last_output.finished),
                      300.0)
    assert done, f'did not finish: {ctl.last_output}'
    assert type(ctl.controller).__name__ == 'Mppi'
    track = probe.pl_track()                     # P_l; MPPI steers base_link P_o
    heading = yaws(probe)
    base = track[:, 1:3] - P.d * np.column_stack([np.cos(heading), np.sin(heading)])
    end = PATH.end
    assert math.hypot(base[-1, 0] - end[0], base[-1, 1] - end[1]) < 0.05
    assert abs(track[-1, 3]) < 0.02
    assert all(np.isfinite(tau).all() and np.max(np.abs(tau)) <= 200.0
               for tau in probe.torques)
    settled = track[:, 0] > 4.0                  # on the path after the approach
    distance = [abs(PATH.closest(x, y)[1].distance) for x, y in base[settled]]
    assert max(distance) < 0.05
    assert ctl.controller.updates > 0
    assert spin_until(executor, lambda: bool(states), 5.0)
    cs = controller_state
    assert cs.name_of(states[-1]['mode'], cs.MODES) == 'mppi'
    assert {cs.name_of(s['regime'], cs.REGIMES) for s in states} >= {'mppi'}
    # the pure core on the same case ends at the same place
    core = closed_loop.run(PATH, ControllerConfig(mode='mppi'), initial_pose=start,
                           desired_speed=1.0, duration=track[-1, 0] + 5.0)
    assert math.hypot(core.x[-1] - base[-1, 0], core.y[-1] - base[-1, 1]) < 0.05
