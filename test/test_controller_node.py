"""The controller node end to end with the real simulator node, in one process."""

from __future__ import annotations

import math

import numpy as np
import pytest
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rclpy.parameter import Parameter
from std_msgs.msg import Float64, Float64MultiArray

from dpf_control.core.paths.geometry import Arc, Line
from dpf_control.core.paths.path import GeometricPath, to_poses
from dpf_control.ros.controller_node import ControllerNode
from dpf_control.ros.qos import LATCHED
from dpf_control.ros.rosutil import spin_until
from dpf_control.ros.simulator_node import SimulatorNode
from dpf_sim.params import RobotParams

pytestmark = pytest.mark.ros

P = RobotParams()
# two lines, a left and a right arc: 5 m east, left quarter turn, 4 m north, right quarter turn
MIXED = GeometricPath([Line((0.0, 0.0), (5.0, 0.0)),
                       Arc((5.0, 3.0), 3.0, -math.pi / 2, math.pi / 2),
                       Line((8.0, 3.0), (8.0, 7.0)),
                       Arc((10.0, 7.0), 2.0, math.pi, -math.pi / 2)])


def path_msg(poses: np.ndarray, frame: str = 'odom') -> PathMsg:
    from geometry_msgs.msg import PoseStamped

    msg = PathMsg()
    msg.header.frame_id = frame
    for x, y, yaw in poses:
        ps = PoseStamped()
        ps.header.frame_id = frame
        ps.pose.position.x, ps.pose.position.y = float(x), float(y)
        ps.pose.orientation.z, ps.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        msg.poses.append(ps)
    return msg


class Probe:
    """A test node: publishes path and speed, records odometry and torques."""

    def __init__(self, context, executor) -> None:
        import rclpy.node

        self.node = rclpy.node.Node('probe', context=context)
        executor.add_node(self.node)
        self.path_pub = self.node.create_publisher(PathMsg, '/path', LATCHED)
        self.speed_pub = self.node.create_publisher(Float64, '/desired_speed', 10)
        self.odom: list[Odometry] = []
        self.torques: list[list[float]] = []
        self.node.create_subscription(Odometry, '/odom', self.odom.append, 100)
        self.node.create_subscription(Float64MultiArray, '/wheel_torques',
                                      lambda m: self.torques.append(list(m.data)), 100)

    def pl_track(self) -> np.ndarray:
        e = P.d
        out = []
        for m in self.odom:
            q = m.pose.pose.orientation
            yaw = 2 * math.atan2(q.z, q.w)
            out.append((m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec,
                        m.pose.pose.position.x + e * math.cos(yaw),
                        m.pose.pose.position.y + e * math.sin(yaw), m.twist.twist.linear.x))
        return np.array(out)


def start_pair(context, executor, initial_pose, **controller_params):
    sim = SimulatorNode(context=context, parameter_overrides=[
        Parameter('mode', value='lockstep'),
        Parameter('initial_pose', value=[float(v) for v in initial_pose]),
    ])
    ctl = ControllerNode(context=context, parameter_overrides=[
        Parameter(k, value=v) for k, v in controller_params.items()])
    executor.add_node(sim)
    executor.add_node(ctl)
    return sim, ctl


def distances(path: GeometricPath, track: np.ndarray) -> np.ndarray:
    return np.array([abs(path.closest(x, y)[1].distance) for _, x, y, _ in track])


def progress(path: GeometricPath, track: np.ndarray) -> np.ndarray:
    index, out = 0, []
    for _, x, y, _ in track:
        index, proj = path.locate(x, y, index)
        out.append(path.global_s(index, proj))
    return np.array(out)


@pytest.mark.parametrize('form', ['sparse', 'dense'])
def test_follows_lines_and_arcs_and_stops_at_the_end(ros_context, executor, form) -> None:
    _, ctl = start_pair(ros_context, executor, (-1.0, 0.4, 0.0))
    probe = Probe(ros_context, executor)
    poses = to_poses(MIXED) if form == 'sparse' else to_poses(MIXED, spacing=0.05)
    probe.speed_pub.publish(Float64(data=1.0))
    probe.path_pub.publish(path_msg(poses))
    assert spin_until(executor, lambda: ctl.controller.path is not None, 5.0)
    done = spin_until(executor, lambda: bool(ctl.last_output and ctl.last_output.finished), 60.0)
    assert done, f'did not finish: {ctl.last_output}'
    track = probe.pl_track()
    t, v = track[:, 0], track[:, 3]
    dist = distances(MIXED, track)
    entered = int(np.argmax(dist < 0.05))
    assert entered > 0 and t[entered] < 8.0        # comes within 5 cm ...
    assert np.max(dist[entered:]) < 0.05           # ... and stays there
    settled = int(np.argmax(dist < 0.01))
    end = MIXED.end
    assert math.hypot(track[-1, 1] - end[0], track[-1, 2] - end[1]) < 0.05
    assert abs(v[-1]) < 0.02
    cruise = (t > 8.0) & (progress(MIXED, track) < MIXED.length - 3.0)   # before the stop
    assert np.count_nonzero(cruise) > 300
    assert np.max(np.abs(v[cruise] - 1.0)) < 0.05
    assert all(np.isfinite(tau).all() for tau in probe.torques)
    after = dist[settled:]
    print(f'{form}: within 5 cm at t = {t[entered]:.2f} s, 1 cm at t = {t[settled]:.2f} s; '
          f'after that max {np.max(after) * 100:.2f} cm, '
          f'RMS {np.sqrt(np.mean(after ** 2)) * 100:.3f} cm; '
          f'{len(ctl.controller.path.segments)} segments')


def test_no_answer_before_a_path(ros_context, executor) -> None:
    start_pair(ros_context, executor, (0.0, 0.0, 0.0))
    probe = Probe(ros_context, executor)
    assert spin_until(executor, lambda: len(probe.odom) >= 3, 5.0)   # re-sent while waiting
    assert probe.torques == []
    assert len({(m.header.stamp.sec, m.header.stamp.nanosec) for m in probe.odom}) == 1


def test_bad_paths_and_speeds_are_refused(ros_context, executor) -> None:
    _, ctl = start_pair(ros_context, executor, (0.0, 0.0, 0.0))
    probe = Probe(ros_context, executor)
    good = path_msg(to_poses(MIXED))
    probe.path_pub.publish(good)
    assert spin_until(executor, lambda: ctl.controller.path is not None, 5.0)
    kept = ctl.controller.path
    bad = {
        'empty': path_msg(np.zeros((0, 3))),
        'one pose': path_msg(np.array([[0.0, 0.0, 0.0]])),
        'nan': path_msg(np.array([[0.0, 0.0, 0.0], [math.nan, 1.0, 0.0]])),
        'inf': path_msg(np.array([[0.0, 0.0, 0.0], [1.0, math.inf, 0.0]])),
        'repeated': path_msg(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])),
        'frame': path_msg(to_poses(MIXED), frame='map'),
    }
    for count, (name, msg) in enumerate(bad.items(), start=1):
        probe.path_pub.publish(msg)
        assert spin_until(executor, lambda n=count: ctl.refused_paths == n, 10.0), name
        assert ctl.controller.path is kept, name
        assert ctl.pending_path is None, name
    probe.speed_pub.publish(Float64(data=math.nan))
    probe.speed_pub.publish(Float64(data=1e6))
    assert spin_until(executor, lambda: ctl.desired_speed != 1.0, 5.0)
    assert ctl.refused_speeds == 1          # the NaN; 1e6 is clamped
    assert ctl.desired_speed == pytest.approx(ctl.controller.config.max_speed)
    assert ctl.refused_paths == len(bad) and ctl.controller.path is kept
    assert all(math.isfinite(v) for tau in probe.torques for v in tau)


def show_warnings(node) -> None:
    """Log levels are per process: an earlier run with ``--log-level error`` must not hide the
    warnings a test counts."""
    from rclpy.logging import LoggingSeverity

    node.get_logger().set_level(LoggingSeverity.INFO)


def test_speed_beyond_the_limit_warns_once_and_the_wrong_sign_is_refused(
        ros_context, executor, capfd) -> None:
    """``/desired_speed`` of 1e9, 50 times: clamped, one warning. A negative speed (``L > -d``
    drives forwards) is refused with an error, the previous speed kept; with ``L < -d`` it is
    the speed backwards and a positive one is refused."""
    _, ctl = start_pair(ros_context, executor, (0.0, 0.0, 0.0))
    show_warnings(ctl)
    probe = Probe(ros_context, executor)
    assert spin_until(executor, lambda: probe.speed_pub.get_subscription_count() > 0, 5.0)
    for _ in range(50):
        probe.speed_pub.publish(Float64(data=1e9))
    probe.speed_pub.publish(Float64(data=2.0))
    assert spin_until(executor, lambda: ctl.desired_speed == 2.0, 5.0)
    for value in (-1.0, -1e9, -0.5):
        probe.speed_pub.publish(Float64(data=value))
    probe.speed_pub.publish(Float64(data=0.0))
    assert spin_until(executor, lambda: ctl.desired_speed == 0.0, 5.0)
    assert ctl.refused_speeds == 3
    err = capfd.readouterr().err
    assert err.count('clamped to') == 1, err
    assert err.count('refused') == 1 and 'L < -d' in err, err
    result = ctl.set_parameters([Parameter('desired_speed', value=-1.0)])[0]
    assert not result.successful and 'L < -d' in result.reason
    assert ctl.set_parameters([Parameter('L', value=-0.8)])[0].successful
    probe.speed_pub.publish(Float64(data=-1.5))
    probe.speed_pub.publish(Float64(data=1.0))
    assert spin_until(executor, lambda: ctl.refused_speeds == 4, 5.0)
    assert ctl.desired_speed == -1.5


def test_run_time_parameters_are_validated(ros_context, executor) -> None:
    _, ctl = start_pair(ros_context, executor, (0.0, 0.0, 0.0))
    result = ctl.set_parameters([Parameter('L', value=-P.d)])[0]
    assert not result.successful and 'singular' in result.reason
    result = ctl.set_parameters([Parameter('k_p', value=-1.0)])[0]
    assert not result.successful and 'k_p' in result.reason
    result = ctl.set_parameters([Parameter('mode', value='magic')])[0]
    assert not result.successful
    assert ctl.controller.config.L == 0.0
    result = ctl.set_parameters([Parameter('k_p', value=2.0)])[0]
    assert result.successful and ctl.controller.config.gains.k_p == 2.0


def test_new_path_replaces_the_old_one_while_moving(ros_context, executor) -> None:
    _, ctl = start_pair(ros_context, executor, (0.0, 0.0, 0.0), stop_at_end=False)
    probe = Probe(ros_context, executor)
    probe.speed_pub.publish(Float64(data=1.0))
    probe.path_pub.publish(path_msg(to_poses(GeometricPath([Line((0.0, 0.0), (50.0, 0.0))]))))
    assert spin_until(executor, lambda: len(probe.torques) > 800, 30.0)
    n = len(probe.torques)
    # the same line, shifted 0.5 m to the left: the new error asks for a bounded response
    probe.path_pub.publish(path_msg(to_poses(GeometricPath([Line((0.0, 0.5), (50.0, 0.5))]))))
    # the path is prepared off the control callback: taken some steps later, however many
    assert spin_until(executor, lambda: ctl.controller.path is not None
                      and ctl.controller.path.start[1] == 0.5, 30.0)
    m = len(probe.torques)
    assert spin_until(executor, lambda: len(probe.torques) > m + 1500, 30.0)
    tau = np.array(probe.torques)
    jump = np.max(np.abs(np.diff(tau[n - 5:m + 200], axis=0)))
    # what the new 0.5 m error requires, from the core law at the cruise state on the old line
    from dpf_control.core.law.controller import Controller

    core = Controller(ctl.controller.config)      # the node's (gains: auto)
    core.set_path(GeometricPath([Line((0.0, 0.0), (50.0, 0.0))]), 8.0, 0.0, 0.0)
    old = core.step(0.0, 8.0, 0.0, 0.0, 1.0, 0.0, 1.0)
    core.set_path(GeometricPath([Line((0.0, 0.5), (50.0, 0.5))]), 8.0, 0.0, 0.0)
    new = core.step(0.0, 8.0, 0.0, 0.0, 1.0, 0.0, 1.0)
    required = max(abs(new.tau_r - old.tau_r), abs(new.tau_l - old.tau_l))
    assert 0.5 * required < jump < 1.1 * required
    track = probe.pl_track()
    assert abs(track[-1, 2] - 0.5) < 0.05


def test_shipped_yaml_matches_the_declared_parameters(ros_context) -> None:
    import yaml

    from dpf_control.analysis.resources import config_file
    from dpf_control.core.nodes.controller_params import SPEC_TABLE

    path = config_file('controller.yaml')
    values = yaml.safe_load(path.read_text())['/**/dpf_controller']['ros__parameters']
    assert set(values) == set(SPEC_TABLE)
    for name, value in values.items():
        assert value == SPEC_TABLE[name].default, name
    node = ControllerNode(context=ros_context,
                          cli_args=['--ros-args', '--params-file', str(path)])
    try:
        for name, value in values.items():
            assert node.get_parameter(name).value == value
    finally:
        node.destroy_node()


def test_every_odometry_message_gets_one_stamped_answer(ros_context, executor, capfd) -> None:
    """Copies of a state get the same answer (the simulator applies one per state); a stamp
    that does not advance while the state changes gets a control step each time and one
    warning; every answer carries the stamp of the state it answers."""
    import rclpy.node

    from dpf_control.bags import cdr
    ctl = ControllerNode(context=ros_context)
    show_warnings(ctl)
    executor.add_node(ctl)
    node = rclpy.node.Node('feeder', context=ros_context)
    executor.add_node(node)
    path_pub = node.create_publisher(PathMsg, '/path', LATCHED)
    odom_pub = node.create_publisher(Odometry, '/odom', 10)
    got: list[cdr.WheelCommand] = []
    node.create_subscription(Float64MultiArray, '/wheel_torques',
                             lambda m: got.append(cdr.decode_wheel_command(m)), 100, raw=True)
    path_pub.publish(path_msg(to_poses(MIXED)))
    assert spin_until(executor, lambda: ctl.pending_path is not None, 5.0)
    assert spin_until(executor, lambda: odom_pub.get_subscription_count() > 0 and
                      ctl.count_subscribers('/wheel_torques') > 0, 5.0)
    odom = Odometry()
    odom.header.stamp.sec = 3
    odom.pose.pose.orientation.w = 1.0
    odom.twist.twist.linear.x = 0.5
    for _ in range(3):
        odom_pub.publish(odom)                  # a state and two re-sends of it
    assert spin_until(executor, lambda: len(got) >= 3, 5.0)
    assert got[0].stamp == (3, 0) and got[0].sender and got[0].sender.startswith('/dpf_contr')
    assert got[1] == got[0] and got[2] == got[0]
    assert ctl.steps == 1
    # a source whose stamp never changes (a stuck clock), at 50 Hz, the robot moving sideways
    for i in range(20):
        odom.pose.pose.position.y = 0.002 * (i + 1)   # within the linear range of the gains
        odom_pub.publish(odom)
        spin_until(executor, lambda n=i: len(got) >= 4 + n, 0.02)
    assert spin_until(executor, lambda: len(got) >= 23, 5.0)
    assert ctl.steps == 21 and ctl.repeated_stamps == 20
    assert len({c.data for c in got[3:]}) == 20           # a new step for each
    assert all(c.stamp == (3, 0) for c in got)
    assert capfd.readouterr().err.count('repeated with a different state') == 1
    odom.header.stamp.nanosec = 10_000_000      # the next state
    odom_pub.publish(odom)
    assert spin_until(executor, lambda: len(got) >= 24, 5.0)
    assert got[-1].stamp == (3, 10_000_000) and ctl.steps == 22
