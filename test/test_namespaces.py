"""Relative names: two robots in /r1 and /r2 on one graph, remapping, namespaced runs."""

from __future__ import annotations

import math

import numpy as np
import pytest
import rclpy.node
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter
from std_msgs.msg import Float64
from test_controller_node import path_msg

from dpf_control.bags import topics as tp
from dpf_control.core.paths.geometry import Line
from dpf_control.core.paths.path import GeometricPath, to_poses
from dpf_control.ros.controller_node import ControllerNode
from dpf_control.ros.qos import LATCHED
from dpf_control.ros.rosutil import spin_until
from dpf_control.ros.simulator_node import SimulatorNode
from dpf_sim.params import RobotParams

# two different paths: r1 drives 4 m east along y = 0, r2 4 m north along x = 3
PATHS = {'/r1': GeometricPath([Line((0.0, 0.0), (4.0, 0.0))]),
         '/r2': GeometricPath([Line((3.0, 1.0), (3.0, 5.0))])}
STARTS = {'/r1': (-0.3, 0.2, 0.0), '/r2': (3.2, 0.6, math.pi / 2)}


def p_l(m: Odometry) -> tuple[float, float]:
    """The point the controller steers (L = 0: P_c, ``d`` ahead of base_link)."""
    q, p = m.pose.pose.orientation, m.pose.pose.position
    yaw = 2.0 * math.atan2(q.z, q.w)
    return p.x + RobotParams().d * math.cos(yaw), p.y + RobotParams().d * math.sin(yaw)


def test_names_resolve_in_a_namespace() -> None:
    assert tp.resolve(tp.ODOM.name, '/r1') == '/r1/odom' == tp.ODOM.full_name('r1/')
    assert tp.resolve(tp.ODOM.name) == '/odom'
    assert tp.resolve(tp.CLOCK.name, '/r1') == '/clock'
    assert tp.topic_spec('/r1/odom') is tp.ODOM and tp.topic_spec('/odom') is tp.ODOM
    assert tp.topic_spec('/r1/dpf_controller/state') is tp.CONTROLLER_STATE
    assert tp.topic_spec('/r1/other') is None and tp.topic_spec('/diagnostics') is tp.DIAGNOSTICS
    assert tp.namespace_of('/a/b/odom', tp.ODOM) == '/a/b'
    assert tp.namespace_of('/r1/odom2', tp.ODOM) is None
    assert tp.check_namespace('r1') == '/r1' and tp.check_namespace('/') == '/'
    with pytest.raises(ValueError, match="'1x' is not a name"):
        tp.check_namespace('/r/1x')
    with pytest.raises(ValueError, match='private'):
        tp.resolve('~/state', '/r1')


@pytest.mark.ros
def test_two_robots_in_namespaces_follow_their_own_paths(ros_context, executor) -> None:
    sims, ctls, tracks = {}, {}, {}
    probe = rclpy.node.Node('probe', context=ros_context)
    executor.add_node(probe)
    for ns in PATHS:
        sims[ns] = SimulatorNode(context=ros_context, namespace=ns, parameter_overrides=[
            Parameter('initial_pose', value=list(STARTS[ns]))])
        ctls[ns] = ControllerNode(context=ros_context, namespace=ns)
        executor.add_node(sims[ns])
        executor.add_node(ctls[ns])
        tracks[ns] = []
        probe.create_subscription(
            Odometry, f'{ns}/odom',
            lambda m, out=tracks[ns]: out.append(p_l(m)), 1000)
    assert ctls['/r1'].resolve_topic_name('~/state') == '/r1/dpf_controller/state'
    assert {p.topic_name for p in sims['/r2'].publishers} >= {'/r2/odom', '/r2/joint_states',
                                                               '/clock'}
    for ns, path in PATHS.items():
        probe.create_publisher(Float64, f'{ns}/desired_speed', 10).publish(Float64(data=0.8))
        probe.create_publisher(type(path_msg(to_poses(path))), f'{ns}/path',
                               LATCHED).publish(path_msg(to_poses(path)))
    assert spin_until(executor, lambda: all(
        c.last_output is not None and c.last_output.finished for c in ctls.values()), 60.0), \
        {ns: c.last_output for ns, c in ctls.items()}
    for ns, path in PATHS.items():
        sim, ctl = sims[ns], ctls[ns]
        # each controller answered only its simulator, and only it drove the robot
        assert sim.ignored_commands == 0 and sim.conflicting_commands == 0
        assert sim.rejected_commands == 0
        assert ctl.count_publishers(f'{ns}/wheel_torques') == 1
        assert ctl.diagnostic_status().values['torque_publishers'] == '1'
        assert ctl.controller.path.end == path.end
        track = np.array(tracks[ns][len(tracks[ns]) // 2:])   # the second half: on the path
        dist = [abs(path.closest(x, y)[1].distance) for x, y in track]
        assert max(dist) < 0.05, ns
        end = path.end
        assert math.hypot(track[-1, 0] - end[0], track[-1, 1] - end[1]) < 0.1, ns
    # nothing at the root: no node published or subscribed /odom, /wheel_torques
    assert probe.count_publishers('/odom') == 0 and probe.count_subscribers('/wheel_torques') == 0


@pytest.mark.ros
def test_the_recorder_records_the_package_topics_of_its_namespace(ros_context, tmp_path):
    from dpf_control.bags.record_options import RecordOptions
    from dpf_control.ros.recorder import RecorderNode
    from dpf_control.ros.runner import IN_PROCESS

    rec = RecorderNode(RecordOptions(tmp_path / 'bag', in_process=IN_PROCESS),
                       context=ros_context, namespace='/r1',
                       cli_args=['--ros-args', '-r', 'path:=route'])
    try:
        assert set(rec.subscribed) == {'/clock', '/r1/odom', '/r1/joint_states',
                                       '/r1/wheel_torques', '/r1/route', '/r1/desired_speed',
                                       '/r1/dpf_controller/state', '/r1/dpf_controller/markers'}
        assert rec.in_process == {'/clock', '/r1/odom', '/r1/joint_states', '/r1/wheel_torques',
                                  '/r1/dpf_controller/state', '/r1/dpf_controller/markers'}
        assert rec.subscribed['/r1/route'] == tp.PATH.msgtype
    finally:
        rec.close()
        rec.destroy_node()


@pytest.mark.ros
def test_a_remapped_topic_connects_the_pair(ros_context, executor) -> None:
    remap = ['--ros-args', '-r', 'odom:=sim/odometry']
    sim = SimulatorNode(context=ros_context, cli_args=remap)
    ctl = ControllerNode(context=ros_context, cli_args=remap)
    executor.add_node(sim)
    executor.add_node(ctl)
    probe = rclpy.node.Node('probe', context=ros_context)
    executor.add_node(probe)
    path = PATHS['/r1']
    probe.create_publisher(Float64, '/desired_speed', 10).publish(Float64(data=0.5))
    probe.create_publisher(type(path_msg(to_poses(path))), '/path', LATCHED).publish(
        path_msg(to_poses(path)))
    assert spin_until(executor, lambda: ctl.steps >= 50, 30.0)
    assert sim.step_count >= 49 and sim.ignored_commands == 0   # the 50th answer in flight
    assert probe.count_publishers('/sim/odometry') == 1
    assert probe.count_publishers('/odom') == 0 and probe.count_subscribers('/odom') == 0


@pytest.mark.ros
@pytest.mark.parametrize('processes', [False, True])
def test_a_namespaced_run_records_and_evaluates_under_the_namespace(tmp_path,
                                                                   processes) -> None:
    from conftest import DOMAIN_ID
    from test_run import SCENARIO

    from dpf_control.analysis.runlog import RunLogError, read_run
    from dpf_control.analysis.scenario import load_runs
    from dpf_control.bags.reader import bag_info
    from dpf_control.ros.runner import run_scenario
    from dpf_control.tools.evaluate import evaluate

    (run,) = load_runs({**SCENARIO, 'duration': 2.0})
    result = run_scenario(run, tmp_path / 'bag', domain_id=DOMAIN_ID, namespace='r1',
                          processes=processes)
    # in one process the recorder takes every message from the nodes; across processes DDS
    # may drop a few under load, never many
    assert result.lost_odometry <= (0.1 * result.steps if processes else 0)
    topics = set(bag_info(tmp_path / 'bag').topics)
    assert topics == {'/clock', *(f'/r1/{spec.name}' for spec in tp.DEFAULT_TOPICS
                                  if spec is not tp.CLOCK)}
    log = read_run(tmp_path / 'bag')                        # the bag's only namespace
    assert log.torque_source == '/r1/wheel_torques' and log.path_source == '/r1/path'
    assert len(log.t) >= (0.9 if processes else 1.0) * round(2.0 / run.control_period) - 1
    assert log.state is not None and len(log.state) > 0      # the numeric ~/state
    assert set(log.state.regime) <= {'follow', 'align'} and 'follow' in log.state.regime
    assert np.allclose(np.diff(log.state.t) / (10 * run.control_period),
                       np.rint(np.diff(log.state.t) / (10 * run.control_period)))
    assert np.all(np.isfinite(log.state.values['theta.m_c']))
    assert len(read_run(tmp_path / 'bag', namespace='/r1').t) == len(log.t)
    with pytest.raises(RunLogError, match='no /r2/odom'):
        read_run(tmp_path / 'bag', namespace='/r2')
    (ev,) = evaluate([tmp_path / 'bag'], namespace='/r1')
    assert ev.metrics.samples == len(log.t)


def test_eval_refuses_a_bag_with_two_robots_without_a_namespace(tmp_path) -> None:
    from dpf_control.analysis.runlog import RunLogError, read_run
    from dpf_control.bags.writer import BagRecorder
    from dpf_control.tools.evaluate import main as eval_main

    with BagRecorder(tmp_path / 'two') as rec:
        for ns in ('/r1', '/r2'):
            rec.add_topic(tp.ODOM.full_name(ns), tp.ODOM.msgtype)
    with pytest.raises(RunLogError, match=r'several namespaces \(/r1, /r2\)'):
        read_run(tmp_path / 'two')
    assert eval_main([str(tmp_path / 'two'), '--namespace', '1bad']) == 2


@pytest.mark.ros
def test_run_and_demo_take_a_namespace(tmp_path, monkeypatch, capsys) -> None:
    import yaml
    from conftest import DOMAIN_ID
    from test_run import SCENARIO

    from dpf_control.bags.reader import bag_info
    from dpf_control.tools import demo
    from dpf_control.tools import run as run_cli

    scenario = tmp_path / 'short.yaml'
    scenario.write_text(yaml.safe_dump({**SCENARIO, 'duration': 1.0}))
    assert run_cli.main([str(scenario), '--bag', str(tmp_path / 'bag'), '--json',
                         '--namespace', '/robot_a']) == 0, capsys.readouterr().err
    assert '/robot_a/odom' in bag_info(tmp_path / 'bag').topics
    with pytest.raises(SystemExit) as exit_:
        run_cli.main([str(scenario), '--namespace', '/9'])
    assert exit_.value.code == 2 and '--namespace' in capsys.readouterr().err

    # the demo passes its namespace to every run and evaluation
    monkeypatch.setattr(demo, '_DOMAIN', DOMAIN_ID)
    res = demo._run_one((str(scenario), 'short', str(tmp_path / 'demo_bag'), [], '/robot_b'))
    assert res.lost == 0 and res.evaluation.metrics.samples > 0
    assert '/robot_b/odom' in bag_info(tmp_path / 'demo_bag').topics
    seen = {}
    monkeypatch.setattr(demo, 'run_demo', lambda *a, **kw: seen.update(kw) or 0)
    assert demo.main(['--out', str(tmp_path / 'out'), '--only', 'mixed_path',
                      '--namespace', 'robot_c']) == 0
    assert seen['namespace'] == '/robot_c'
    assert demo.main(['--out', str(tmp_path / 'out'), '--only', 'mixed_path']) == 0
    assert seen['namespace'] == '/'


@pytest.mark.parametrize('shipped,node_class,name', [
    ('controller.yaml', ControllerNode, 'k_p'), ('sim.yaml', SimulatorNode, 'noise.seed')])
def test_the_shipped_parameter_files_reach_a_node_in_a_namespace(tmp_path, shipped, node_class,
                                                                 name) -> None:
    """``--params-file config/<node>.yaml`` applies to the node in any namespace (its key is
    ``/**/<node>``): a changed value arrives at ``/r1/<node>``."""
    import yaml
    from conftest import DOMAIN_ID

    from dpf_control.analysis.resources import config_file

    text = config_file(shipped).read_text()
    data = yaml.safe_load(text)
    (key,) = data
    params = data[key]['ros__parameters']
    group, _, leaf = name.rpartition('.')
    (params[group] if group else params)[leaf] = 3 if name == 'noise.seed' else 3.0
    file = tmp_path / shipped
    file.write_text(yaml.safe_dump(data))
    context = rclpy.Context()
    rclpy.init(args=['--ros-args', '--params-file', str(file)], context=context,
               domain_id=DOMAIN_ID)
    try:
        node = node_class(context=context, namespace='/r1')
        try:
            assert node.get_fully_qualified_name() == f'/r1/{node.get_name()}'
            assert node.get_parameter(name).value == 3
        finally:
            node.destroy_node()
    finally:
        context.try_shutdown()
        context.destroy()
