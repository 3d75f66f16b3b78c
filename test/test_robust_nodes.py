"""The robust law through the two nodes in lockstep (one process): real plants set on the
simulator node, the targets measured on the robot's pose; a payload put on while moving; the
law switched at run time; estimates on ~/state."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rclpy.parameter import Parameter
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from dpf_control.analysis import plant_study
from dpf_control.bags import controller_state
from dpf_control.core.paths import pathspec
from dpf_control.core.paths.path import to_poses
from dpf_control.ros.controller_node import ControllerNode
from dpf_control.ros.qos import LATCHED
from dpf_control.ros.rosutil import spin_until
from dpf_control.ros.simulator_node import SimulatorNode
from dpf_sim.params import RobotParams

pytestmark = pytest.mark.ros

P = RobotParams()
PATH = pathspec.parse_spec_text(plant_study.MIXED_PATH)
START = (-1.0, 0.5, math.radians(10.0))


def path_msg(poses: np.ndarray) -> PathMsg:
    from geometry_msgs.msg import PoseStamped

    msg = PathMsg()
    msg.header.frame_id = 'odom'
    for x, y, yaw in poses:
        ps = PoseStamped()
        ps.header.frame_id = 'odom'
        ps.pose.position.x, ps.pose.position.y = float(x), float(y)
        ps.pose.orientation.z, ps.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        msg.poses.append(ps)
    return msg


class Probe:
    """Publishes path and speed; records odometry (noise-free here: the true pose), torques
    and the controller's state."""

    def __init__(self, context, executor) -> None:
        import rclpy.node

        self.node = rclpy.node.Node('probe', context=context)
        executor.add_node(self.node)
        self.path_pub = self.node.create_publisher(PathMsg, '/path', LATCHED)
        self.speed_pub = self.node.create_publisher(Float64, '/desired_speed', 10)
        self.rows: list[tuple[float, ...]] = []
        self.torques: list[tuple[float, float]] = []
        self.states: list[dict[str, float]] = []
        self.node.create_subscription(Odometry, '/odom', self._odom, 1000)
        self.node.create_subscription(Float64MultiArray, '/wheel_torques',
                                      lambda m: self.torques.append(tuple(m.data)), 1000)
        self.node.create_subscription(
            Float64MultiArray, '/dpf_controller/state',
            lambda m: self.states.append(controller_state.decode(m.layout.dim[0].label, m.data)),
            100)

    def _odom(self, m: Odometry) -> None:
        q = m.pose.pose.orientation
        self.rows.append((m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec,
                          m.pose.pose.position.x, m.pose.pose.position.y,
                          2 * math.atan2(q.z, q.w), m.twist.twist.linear.x))

    def trace(self) -> SimpleNamespace:
        rows = sorted(set(self.rows))
        arr = np.array(rows)
        return SimpleNamespace(t=arr[:, 0], x=arr[:, 1], y=arr[:, 2], yaw=arr[:, 3],
                               v=arr[:, 4], tau=np.array(self.torques))


def run_nodes(context, executor, duration: float, sim_params: dict, ctl_params: dict,
              events: tuple = ()) -> tuple[Probe, SimulatorNode, ControllerNode]:
    sim = SimulatorNode(context=context, parameter_overrides=[
        Parameter('mode', value='lockstep'), Parameter('initial_pose', value=list(START)),
        *(Parameter(k, value=v) for k, v in sim_params.items())])
    ctl = ControllerNode(context=context, parameter_overrides=[
        Parameter('stop_at_end', value=False),
        *(Parameter(k, value=v) for k, v in ctl_params.items())])
    executor.add_node(sim)
    executor.add_node(ctl)
    probe = Probe(context, executor)
    probe.speed_pub.publish(Float64(data=1.0))
    probe.path_pub.publish(path_msg(to_poses(PATH)))
    assert spin_until(executor, lambda: ctl.controller.path is not None, 10.0)
    for t_event, action in events:
        assert spin_until(executor, lambda t=t_event: sim.sim_time >= t, 120.0)
        action(sim, ctl)
    assert spin_until(executor, lambda: sim.sim_time >= duration, 120.0)
    return probe, sim, ctl


# masses x2.5, viscous 0.5 N m s/rad and Coulomb 1 N m per wheel, one period of delay
REAL_PLANT = {'robot.m_c': 2.5 * P.m_c, 'robot.m_w': 2.5 * P.m_w,
              'plant.wheel_friction': 0.5, 'plant.coulomb_friction': 1.0,
              'plant.command_delay': 1}


@pytest.mark.parametrize('plant', [
    REAL_PLANT,
    {'robot.m_c': 0.5 * P.m_c, 'robot.m_w': 0.5 * P.m_w, 'plant.coulomb_friction': 1.0,
     'plant.command_delay': 1},
])
def test_default_law_holds_path_and_speed_on_a_real_plant(ros_context, executor,
                                                          plant: dict) -> None:
    probe, _, ctl = run_nodes(ros_context, executor, 22.0, plant, {})
    assert ctl.controller.config.law.law == 'adaptive_dob'
    m = plant_study.path_metrics(PATH, probe.trace(), 1.0, speed_change=0.0)
    print(m)
    assert m['transition_peak'] < 0.05
    assert m['steady_peak'] < 0.005
    assert m['speed_error'] < 0.01
    # estimates and their bounds on ~/state
    state = probe.states[-1]
    assert controller_state.name_of(state['law'], controller_state.LAWS) == 'adaptive_dob'
    assert state['theta.m_c.min'] <= state['theta.m_c'] <= state['theta.m_c.max']
    assert state['theta.f_c'] > 0.0          # it has learnt some dry friction


def test_paper_law_on_the_same_plant_misses_the_targets(ros_context, executor) -> None:
    probe, _, _ = run_nodes(ros_context, executor, 22.0, REAL_PLANT, {'law': 'paper'})
    tr = probe.trace()
    assert np.mean(tr.v[tr.t > 10.0]) < 0.9           # far below v_d = 1 m/s


def test_payload_put_on_while_moving(ros_context, executor) -> None:
    """+50 % of the platform mass at t = 14 s (on the second arc's approach): |h| back within
    5 mm in under 5 s, and the simulator's plant did change."""
    def load(sim: SimulatorNode, _ctl: ControllerNode) -> None:
        result = sim.set_parameters([Parameter('plant.payload_mass', value=0.5 * P.m_c),
                                     Parameter('plant.payload_x', value=0.5)])
        assert all(r.successful for r in result)

    probe, sim, _ = run_nodes(ros_context, executor, 22.0, {}, {}, events=((14.0, load),))
    assert sim.config.plant.payload_mass == 0.5 * P.m_c
    tr = probe.trace()
    h, _ = plant_study.true_cross_track(PATH, tr, P.d)
    after = (tr.t >= 14.0) & (tr.t < 20.0)
    late = np.flatnonzero(after & (np.abs(h) >= 0.005))
    recovery = 0.0 if late.size == 0 else tr.t[late[-1]] - 14.0
    assert recovery < 5.0


def test_law_switch_at_run_time_gives_no_torque_jump(ros_context, executor) -> None:
    def switch(_sim: SimulatorNode, ctl: ControllerNode) -> None:
        result = ctl.set_parameters([Parameter('law', value='adaptive_dob')])
        assert all(r.successful for r in result)
        switch.at = len(probe_ref[0].torques)  # type: ignore[attr-defined]

    probe_ref: list[Probe] = []
    orig_probe = Probe.__init__

    def keep(self, *args) -> None:
        orig_probe(self, *args)
        probe_ref.append(self)

    Probe.__init__ = keep  # type: ignore[method-assign]
    try:
        # the paper's gains: with gains: auto (a speed loop of 10 1/s near the observers'
        # 12 1/s) the compensation comes in within a few steps
        probe, _, ctl = run_nodes(ros_context, executor, 14.0, REAL_PLANT,
                                  {'law': 'paper', 'gains': 'paper'}, events=((10.0, switch),))
    finally:
        Probe.__init__ = orig_probe  # type: ignore[method-assign]
    assert ctl.controller.config.law.law == 'adaptive_dob'
    tau = np.array(probe.torques)
    k = switch.at  # type: ignore[attr-defined]
    jumps = np.abs(np.diff(tau, axis=0)).max(axis=1)
    print(f'switch at command {k}: largest change per step before {jumps[k - 30:k - 5].max()}, '
          f'at the switch {jumps[k - 2:k + 1].max()}, then {jumps[k + 1:k + 200].max()}')
    # the first command of the new law continues the old one; then the observers and the
    # estimates ramp the compensation in over a few tenths of a second: each step changes the
    # torque by a small part of the total change the new law makes (a jump would be all of it)
    assert jumps[k - 2:k + 1].max() <= max(3.0 * jumps[k - 30:k - 5].max(), 0.01)
    total = np.abs(tau[k:k + 300] - tau[k - 1]).max()
    assert total > 1.0
    assert jumps[k + 1:k + 300].max() < 0.15 * total
    bad = ctl.set_parameters([Parameter('law', value='pid')])
    assert not bad[0].successful and 'law' in bad[0].reason


def test_simulator_delays_commands_and_refuses_bad_plant_values(ros_context, executor) -> None:
    """``plant.command_delay = 2``: step ``k`` applies the command of step ``k - 2`` (zero
    before); a negative payload is refused with a reason naming it; a reset clears the
    commands in flight."""
    import rclpy.node

    sim = SimulatorNode(context=ros_context, parameter_overrides=[
        Parameter('mode', value='lockstep'), Parameter('plant.command_delay', value=2)])
    executor.add_node(sim)
    node = rclpy.node.Node('commander', context=ros_context)
    executor.add_node(node)
    pub = node.create_publisher(Float64MultiArray, '/wheel_torques', 10)
    assert spin_until(executor, lambda: pub.get_subscription_count() > 0, 5.0)
    applied = []
    for k in range(4):
        pub.publish(Float64MultiArray(data=[float(k + 1), -float(k + 1)]))
        assert spin_until(executor, lambda k=k: sim.step_count == k + 1, 5.0)
        applied.append(sim.applied_torque)
    assert applied == [(0.0, 0.0), (0.0, 0.0), (1.0, -1.0), (2.0, -2.0)]
    bad = sim.set_parameters([Parameter('plant.payload_mass', value=-1.0)])
    assert not bad[0].successful and 'payload_mass' in bad[0].reason
    ro = sim.set_parameters([Parameter('plant.command_delay', value=1)])
    assert not ro[0].successful                       # read-only
    sim._on_reset(Trigger.Request(), Trigger.Response())
    pub.publish(Float64MultiArray(data=[9.0, 9.0]))
    assert spin_until(executor, lambda: sim.step_count == 5, 5.0)
    assert sim.applied_torque == (0.0, 0.0)


def test_default_law_with_odometry_noise_through_the_nodes(ros_context, executor) -> None:
    """The real plant with the odometry noise of sensor_noise/low: the targets measured on the
    simulator's true state (sampled while spinning), not on the noisy odometry."""
    from dpf_sim import model
    noise = {'noise.position': 0.005, 'noise.yaw': 0.002, 'noise.linear': 0.01,
             'noise.angular': 0.005, 'noise.seed': 1}
    sim = SimulatorNode(context=ros_context, parameter_overrides=[
        Parameter('mode', value='lockstep'), Parameter('initial_pose', value=list(START)),
        *(Parameter(k, value=v) for k, v in {**REAL_PLANT, **noise}.items())])
    ctl = ControllerNode(context=ros_context,
                         parameter_overrides=[Parameter('stop_at_end', value=False)])
    executor.add_node(sim)
    executor.add_node(ctl)
    probe = Probe(ros_context, executor)
    probe.speed_pub.publish(Float64(data=1.0))
    probe.path_pub.publish(path_msg(to_poses(PATH)))
    rows: dict[int, tuple[float, ...]] = {}

    def sample() -> bool:
        x = sim.state
        xo, yo, yaw = model.base_pose(x, sim.config.robot)
        rows[sim.step_count] = (sim.sim_time, xo, yo, yaw,
                                model.forward_speed(x[5], x[6], sim.config.robot))
        return sim.sim_time >= 22.0

    assert spin_until(executor, sample, 120.0)
    arr = np.array([rows[k] for k in sorted(rows)])
    assert len(arr) > 500                                    # sampled densely enough
    trace = SimpleNamespace(t=arr[:, 0], x=arr[:, 1], y=arr[:, 2], yaw=arr[:, 3], v=arr[:, 4],
                            tau=np.array(probe.torques))
    m = plant_study.path_metrics(PATH, trace, 1.0, speed_change=0.0)
    print(m, len(arr))
    assert m['transition_peak'] < 0.05
    assert m['steady_peak'] < 0.005
    assert m['speed_error'] < 0.01
