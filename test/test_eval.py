"""Reading runs from bags (runlog) and ``dpf_eval``: round trips through bags written here."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from collections.abc import Iterable
from importlib.metadata import entry_points
from pathlib import Path as FsPath

import numpy as np
import pytest
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.typesys import Stores, get_typestore

from dpf_control.analysis.evaluation import evaluate
from dpf_control.analysis.metrics import compute_metrics
from dpf_control.analysis.runlog import RunLogError, read_run
from dpf_control.core.loop.closed_loop import Trace, run
from dpf_control.core.paths.geometry import Arc, Line
from dpf_control.core.paths.path import GeometricPath, to_poses
from dpf_control.tools.evaluate import main

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
PATH = GeometricPath([Line((0.0, 0.0), (3.0, 0.0)),
                      Arc.from_heading((3.0, 0.0), 0.0, 2.0, math.pi / 2)])
PERIOD = 0.02
SPEED = 1.0
WALL = 1_700_000_000_000_000_000  # log times: a wall clock, unlike the simulated stamps

Message = tuple[str, str, int, object]  # topic, type, log time (ns), message


# --- building messages and bags -------------------------------------------------------------

def stamp(t_ns: int) -> object:
    return T['builtin_interfaces/msg/Time'](sec=t_ns // 1_000_000_000,
                                            nanosec=t_ns % 1_000_000_000)


def header(t_ns: int, frame: str = 'odom') -> object:
    return T['std_msgs/msg/Header'](stamp=stamp(t_ns), frame_id=frame)


def pose(x: float, y: float, yaw: float) -> object:
    return T['geometry_msgs/msg/Pose'](
        position=T['geometry_msgs/msg/Point'](x=x, y=y, z=0.0),
        orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=math.sin(yaw / 2),
                                                      w=math.cos(yaw / 2)))


def odom(t_ns: int, x: float, y: float, yaw: float, v: float, w: float) -> object:
    vec = T['geometry_msgs/msg/Vector3']
    return T['nav_msgs/msg/Odometry'](
        header=header(t_ns), child_frame_id='base_link',
        pose=T['geometry_msgs/msg/PoseWithCovariance'](pose=pose(x, y, yaw),
                                                       covariance=np.zeros(36)),
        twist=T['geometry_msgs/msg/TwistWithCovariance'](
            twist=T['geometry_msgs/msg/Twist'](linear=vec(x=v, y=0.0, z=0.0),
                                               angular=vec(x=0.0, y=0.0, z=w)),
            covariance=np.zeros(36)))


def torques(tau_r: float, tau_l: float) -> object:
    return T['std_msgs/msg/Float64MultiArray'](
        layout=T['std_msgs/msg/MultiArrayLayout'](dim=[], data_offset=0),
        data=np.array([tau_r, tau_l], dtype=float))


def path_msg(path: GeometricPath) -> object:
    return T['nav_msgs/msg/Path'](
        header=header(0), poses=[T['geometry_msgs/msg/PoseStamped'](header=header(0),
                                                                    pose=pose(*p))
                                 for p in to_poses(path)])


def speed_msg(value: float) -> object:
    return T['std_msgs/msg/Float64'](data=value)


def joint_state(t_ns: int, velocity: Iterable[float], effort: Iterable[float],
                names: tuple[str, str] = ('right_wheel_joint', 'left_wheel_joint')) -> object:
    return T['sensor_msgs/msg/JointState'](
        header=header(t_ns, ''), name=list(names), position=np.zeros(2),
        velocity=np.array(list(velocity), dtype=float),
        effort=np.array(list(effort), dtype=float))


def controller_state(t_ns: int, det_phi: float, regime: str = 'follow') -> object:
    kv = T['diagnostic_msgs/msg/KeyValue']
    values = {'mode': 'path_following', 'regime': regime, 'segment': '0', 'h1': '0.1',
              'h1_dot': '0', 'speed_error': '0', 'det_phi': f'{det_phi:.6g}',
              'saturated': 'false', 'finished': 'false'}
    status = T['diagnostic_msgs/msg/DiagnosticStatus'](
        level=0, name='dpf_controller', message=regime, hardware_id='dpf_controller',
        values=[kv(key=k, value=v) for k, v in values.items()])
    return T['diagnostic_msgs/msg/DiagnosticArray'](header=header(t_ns), status=[status])


def write_bag(bag: FsPath, messages: list[Message], storage: str = 'mcap') -> FsPath:
    """A rosbag2 bag (version 9) with ``messages`` serialized by the Jazzy typestore."""
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    connections = {}
    with Writer(bag, version=9, storage_plugin=plugin) as writer:
        for topic, msgtype, log_ns, msg in messages:
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=TS)
            writer.write(connections[topic], log_ns, TS.serialize_cdr(msg, msgtype))
    return bag


def trace_messages(trace: Trace, path: GeometricPath = PATH, *, with_odom: bool = True,
                   with_path: bool = True) -> list[Message]:
    """A bag as the nodes record it: path and speed first, then odometry and its answer."""
    msgs: list[Message] = []
    if with_path:
        msgs.append(('/path', 'nav_msgs/msg/Path', WALL, path_msg(path)))
    msgs.append(('/desired_speed', 'std_msgs/msg/Float64', WALL + 1000, speed_msg(SPEED)))
    for k in range(len(trace.t)):
        t_ns = round(trace.t[k] * 1e9)
        log = WALL + 1_000_000 + t_ns
        if with_odom:
            msgs.append(('/odom', 'nav_msgs/msg/Odometry', log,
                         odom(t_ns, trace.x[k], trace.y[k], trace.yaw[k], trace.v[k],
                              trace.w[k])))
        msgs.append(('/wheel_torques', 'std_msgs/msg/Float64MultiArray', log + 50_000,
                     torques(*trace.tau[k])))
    return msgs


@pytest.fixture(scope='module')
def trace() -> Trace:
    return run(PATH, initial_pose=(-0.3, 0.4, 0.3), desired_speed=SPEED, duration=12.0,
               period=PERIOD)


@pytest.fixture(scope='module')
def bag(trace: Trace, tmp_path_factory: pytest.TempPathFactory) -> FsPath:
    return write_bag(tmp_path_factory.mktemp('bags') / 'run_a', trace_messages(trace))


def direct_metrics(trace: Trace) -> dict[str, object]:
    return compute_metrics(trace.t, trace.x, trace.y, trace.yaw, trace.v, trace.w, trace.tau,
                           SPEED, PATH).to_dict()


def assert_same_metrics(got: dict[str, object], expected: dict[str, object]) -> None:
    assert set(got) == set(expected)
    for key, want in expected.items():
        value = got[key]
        if isinstance(want, float) and math.isnan(want):
            assert value is None or math.isnan(value), key  # JSON writes nan as null
        elif isinstance(want, bool) or want is None or isinstance(want, int):
            assert value == want, key
        else:
            assert value == pytest.approx(want, rel=1e-9, abs=1e-12), key


# --- runlog ----------------------------------------------------------------------------------

def test_read_run_reproduces_the_trace(bag: FsPath, trace: Trace) -> None:
    log = read_run(bag)
    assert log.name == 'run_a'
    assert log.time_source == 'header'
    assert log.torque_source == '/wheel_torques'
    assert log.path_source == '/path' and log.path_messages == 1
    assert log.dropped_samples == 0
    np.testing.assert_allclose(log.t, trace.t, rtol=0, atol=1e-12)
    for name in ('x', 'y', 'v', 'w'):
        np.testing.assert_array_equal(getattr(log, name), getattr(trace, name))
    np.testing.assert_allclose(log.yaw, trace.yaw, atol=1e-12)
    np.testing.assert_array_equal(log.tau, trace.tau)
    np.testing.assert_array_equal(log.desired_speed, np.full(len(trace.t), SPEED))
    assert log.path.length == pytest.approx(PATH.length, rel=1e-9)
    assert len(log.path.segments) == 2
    assert log.state is None and log.wheel_rates is None
    assert_same_metrics(log.metrics().to_dict(), direct_metrics(trace))


def test_sqlite_storage_reads_the_same(trace: Trace, tmp_path: FsPath) -> None:
    short = run(PATH, initial_pose=(-0.3, 0.4, 0.3), desired_speed=SPEED, duration=2.0,
                period=PERIOD)
    log = read_run(write_bag(tmp_path / 'sq', trace_messages(short), storage='sqlite3'))
    np.testing.assert_array_equal(log.x, short.x)
    np.testing.assert_array_equal(log.tau, short.tau)


def small_run(k_count: int = 5) -> list[tuple[int, Message]]:
    """(k, odom message) at stamps k * 0.1 s, P_o moving along x at 1 m/s."""
    return [(k, ('/odom', 'nav_msgs/msg/Odometry', WALL + k * 100_000_000,
                 odom(k * 100_000_000, 0.1 * k, 0.0, 0.0, 1.0, 0.0)))
            for k in range(k_count)]


def test_torques_are_the_answer_to_each_odometry_and_held(tmp_path: FsPath) -> None:
    msgs: list[Message] = [('/path', 'nav_msgs/msg/Path', WALL - 1, path_msg(PATH))]
    for k, m in small_run():
        msgs.append(m)
        if k in (1, 3):  # the controller answers odometry 1 and 3 only
            msgs.append(('/wheel_torques', 'std_msgs/msg/Float64MultiArray', m[2] + 10,
                         torques(float(k), -float(k))))
    log = read_run(write_bag(tmp_path / 'b', msgs))
    np.testing.assert_array_equal(log.tau[:, 0], [0.0, 1.0, 1.0, 3.0, 3.0])
    np.testing.assert_array_equal(log.tau[:, 1], [0.0, -1.0, -1.0, -3.0, -3.0])
    assert math.isnan(log.desired_speed[0])
    assert read_run(tmp_path / 'b', speed=0.7).desired_speed[0] == 0.7


def test_desired_speed_is_a_step_function_with_a_fallback(tmp_path: FsPath) -> None:
    msgs: list[Message] = [('/path', 'nav_msgs/msg/Path', WALL - 1, path_msg(PATH))]
    for k, m in small_run():
        if k == 2:
            msgs.append(('/desired_speed', 'std_msgs/msg/Float64', m[2] - 5, speed_msg(0.5)))
        if k == 4:
            msgs.append(('/desired_speed', 'std_msgs/msg/Float64', m[2] - 5, speed_msg(2.0)))
        msgs.append(m)
    log = read_run(write_bag(tmp_path / 'b', msgs), speed=1.2)
    np.testing.assert_array_equal(log.desired_speed, [1.2, 1.2, 0.5, 0.5, 2.0])


def test_repeated_stamps_are_dropped_and_the_last_path_counts(tmp_path: FsPath) -> None:
    other = GeometricPath([Line((0.0, 1.0), (5.0, 1.0))])
    runs = small_run(6)
    msgs: list[Message] = [('/path', 'nav_msgs/msg/Path', WALL - 2, path_msg(other))]
    msgs += [m for k, m in runs if k < 2]  # driven on the old path
    msgs.append(('/path', 'nav_msgs/msg/Path', runs[2][1][2] - 2, path_msg(PATH)))
    for k, m in runs[2:]:
        msgs.append(m)
        if k == 3:  # a re-sent state: same stamp, later log time
            msgs.append((m[0], m[1], m[2] + 1000, m[3]))
        if k == 4:  # the same path published again does not restart the run
            msgs.append(('/path', 'nav_msgs/msg/Path', m[2] + 1, path_msg(PATH)))
    log = read_run(write_bag(tmp_path / 'b', msgs))
    np.testing.assert_allclose(log.t, [0.2, 0.3, 0.4, 0.5])
    assert log.path.length == pytest.approx(PATH.length)
    assert log.path_messages == 3
    assert log.dropped_samples == 3
    given = read_run(tmp_path / 'b', path=other)
    assert len(given) == 6 and given.path_source == 'given'


def test_joint_states_give_torques_and_wheel_rates(tmp_path: FsPath) -> None:
    msgs: list[Message] = [('/path', 'nav_msgs/msg/Path', WALL - 1, path_msg(PATH))]
    for k, m in small_run():
        msgs.append(m)
        # effort stamped at the end of the period it was applied over; names left first
        msgs.append(('/joint_states', 'sensor_msgs/msg/JointState', m[2] + 5,
                     joint_state(k * 100_000_000, [-k, k], [-10.0 * k, 10.0 * k],
                                 names=('left_wheel_joint', 'right_wheel_joint'))))
    msgs.append(('/dpf_controller/state', 'diagnostic_msgs/msg/DiagnosticArray', WALL + 7,
                 controller_state(0, det_phi=1e-5)))
    msgs.append(('/dpf_controller/state', 'diagnostic_msgs/msg/DiagnosticArray', WALL + 8,
                 controller_state(100_000_000, det_phi=0.004, regime='align')))
    log = read_run(write_bag(tmp_path / 'b', msgs))
    assert log.torque_source == '/joint_states'
    np.testing.assert_array_equal(log.tau[:, 0], [10.0, 20.0, 30.0, 40.0, 40.0])
    np.testing.assert_array_equal(log.wheel_rates[:, 0], [0.0, 1.0, 2.0, 3.0, 4.0])
    np.testing.assert_array_equal(log.wheel_rates[:, 1], [0.0, -1.0, -2.0, -3.0, -4.0])
    assert log.state is not None and len(log.state) == 2
    assert log.state.regime == ('follow', 'align')
    np.testing.assert_allclose(log.state.det_phi, [1e-5, 0.004])
    assert log.metrics().det_phi_singular_samples == 1


def test_log_times_are_used_without_header_stamps(tmp_path: FsPath) -> None:
    msgs: list[Message] = [('/path', 'nav_msgs/msg/Path', WALL - 1, path_msg(PATH))]
    for k in range(3):
        msgs.append(('/odom', 'nav_msgs/msg/Odometry', WALL + k * 50_000_000,
                     odom(0, 0.1 * k, 0.0, 0.0, 1.0, 0.0)))
    log = read_run(write_bag(tmp_path / 'b', msgs))
    assert log.time_source == 'log'
    np.testing.assert_allclose(log.t - log.t[0], [0.0, 0.05, 0.1], atol=1e-6)


def test_missing_topics_are_named(trace: Trace, tmp_path: FsPath) -> None:
    no_odom = write_bag(tmp_path / 'no_odom', trace_messages(trace, with_odom=False))
    with pytest.raises(RunLogError, match='/odom'):
        read_run(no_odom)
    no_path = write_bag(tmp_path / 'no_path', trace_messages(trace, with_path=False))
    with pytest.raises(RunLogError, match='/path'):
        read_run(no_path)
    assert len(read_run(no_path, path=PATH)) == len(trace.t)
    with pytest.raises(RunLogError, match='not a bag directory'):
        read_run(tmp_path / 'nothing')


# --- dpf_eval ---------------------------------------------------------------------------------

def test_dpf_eval_json_reproduces_the_direct_metrics(bag: FsPath, trace: Trace,
                                                     capsys: pytest.CaptureFixture) -> None:
    assert main([str(bag), '--json']) == 0
    doc = json.loads(capsys.readouterr().out)
    (entry,) = doc['runs']
    assert entry['name'] == 'run_a' and entry['bag'] == str(bag)
    assert_same_metrics(entry['metrics'], direct_metrics(trace))


def test_dpf_eval_prints_a_table(bag: FsPath, capsys: pytest.CaptureFixture) -> None:
    assert main([str(bag), str(bag), '--name', 'first', '--name', 'second']) == 0
    out = capsys.readouterr().out
    header = out.splitlines()[0].split()
    assert header == ['metric', 'first', 'second']
    assert 'cross-track RMS [m]' in out


def test_dpf_eval_console_script(bag: FsPath, trace: Trace) -> None:
    (ep,) = [e for e in entry_points(group='console_scripts') if e.name == 'dpf_eval']
    assert ep.value == 'dpf_control.tools.evaluate:main'
    script = FsPath(sys.executable).with_name('dpf_eval')
    # the script exists once the package is (re)installed into the venv (make venv)
    cmd = [str(script)] if script.exists() else [sys.executable, '-m',
                                                 'dpf_control.tools.evaluate']
    done = subprocess.run([*cmd, str(bag), '--json'], capture_output=True, text=True,
                          timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    assert_same_metrics(json.loads(done.stdout)['runs'][0]['metrics'], direct_metrics(trace))
    bad = subprocess.run([*cmd, '--no-such-option'], capture_output=True, text=True,
                         timeout=120, check=False)
    assert bad.returncode == 2 and 'usage' in bad.stderr


def test_dpf_eval_plots_and_report(bag: FsPath, tmp_path: FsPath,
                                   capsys: pytest.CaptureFixture) -> None:
    plots, report = tmp_path / 'figs', tmp_path / 'out' / 'report.md'
    assert main([str(bag), str(bag), '--name', 'a', '--name', 'b', '--plots', str(plots),
                 '--report', str(report), '--json']) == 0
    doc = json.loads(capsys.readouterr().out)
    files = sorted(plots.glob('*.png'))
    assert [f.name for f in files] == ['cross_track.png', 'path.png', 'speed.png',
                                       'torques.png']
    for f in files:
        data = f.read_bytes()
        assert data[:8] == b'\x89PNG\r\n\x1a\n' and len(data) > 5000
    assert set(doc['plots']) == {'path', 'cross_track', 'speed', 'torques'}
    text = report.read_text()
    assert '| metric | a | b |' in text
    links = [line[line.index('](') + 2:-1] for line in text.splitlines() if line.startswith('![')]
    assert len(links) == 4
    assert all((report.parent / link).is_file() for link in links)


def test_report_without_plots_dir_puts_figures_next_to_it(bag: FsPath, tmp_path: FsPath,
                                                          capsys: pytest.CaptureFixture) -> None:
    report = tmp_path / 'r.md'
    assert main([str(bag), '--report', str(report)]) == 0
    assert 'report:' in capsys.readouterr().out
    assert len(list((tmp_path / 'r_plots').glob('*.png'))) == 4
    assert '![path](r_plots/path.png)' in report.read_text()


def test_dpf_eval_bag_errors_exit_1_usage_errors_2(trace: Trace, tmp_path: FsPath,
                                                   capsys: pytest.CaptureFixture) -> None:
    no_odom = write_bag(tmp_path / 'no_odom', trace_messages(trace, with_odom=False))
    assert main([str(no_odom)]) == 1
    err = capsys.readouterr().err
    assert '/odom' in err and 'no_odom' in err
    no_path = write_bag(tmp_path / 'no_path', trace_messages(trace, with_path=False))
    assert main([str(no_path)]) == 1
    assert '--path-spec' in capsys.readouterr().err
    assert main([str(no_path), '--path-spec', 'start 0 0 0; line 3; arc 2 90', '--json']) == 0
    ok = json.loads(capsys.readouterr().out)
    assert ok['runs'][0]['path_source'] == 'given'
    assert main([str(no_path), '--path-spec', 'line -1']) == 2
    assert '--path-spec' in capsys.readouterr().err
    assert main([str(tmp_path / 'missing')]) == 1
    assert 'not a bag directory' in capsys.readouterr().err
    assert main([str(no_path), '--name', 'a', '--name', 'b']) == 2
    assert '--name' in capsys.readouterr().err
    assert main([]) == 2
    assert main(['--help']) == 0
    assert 'dpf_eval' in capsys.readouterr().out


def test_evaluate_in_process(bag: FsPath, trace: Trace) -> None:
    (ev,) = evaluate([bag], L=0.2)
    shifted = compute_metrics(trace.t, trace.x, trace.y, trace.yaw, trace.v, trace.w,
                              trace.tau, SPEED, PATH, L=0.2)
    assert_same_metrics(ev.metrics.to_dict(), shifted.to_dict())
    assert len(ev.series) == len(trace.t)


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_fast_decoders_give_exactly_the_typed_result(trace: Trace, tmp_path: FsPath,
                                                     storage: str) -> None:
    """/odom and /wheel_torques read by dpf_control.bags.cdr equal rosbags' typed decoding, array
    for array, also with torque messages that carry a layout (a labelled dimension)."""
    import dataclasses

    from dpf_control.analysis.runlog import read_run

    messages = trace_messages(trace)
    dims, layout = T['std_msgs/msg/MultiArrayDimension'], T['std_msgs/msg/MultiArrayLayout']
    for k, (topic, _, _, msg) in enumerate(messages):
        if topic == '/wheel_torques' and k % 3:
            msg.layout = layout(dim=[dims(label='stamp 12.5', size=2, stride=2)], data_offset=0)
    for k in range(0, len(trace.t), 7):  # joint states, names in either order
        t_ns = round(trace.t[k] * 1e9)
        names = ('left_wheel_joint', 'right_wheel_joint') if k % 2 else (
            'right_wheel_joint', 'left_wheel_joint')
        messages.append(('/joint_states', 'sensor_msgs/msg/JointState', WALL + t_ns + 3,
                         joint_state(t_ns + 3, [0.5 * k, -k / 3], [k / 7, 1.5], names)))
    messages.sort(key=lambda m: m[2])
    bag = write_bag(tmp_path / f'run_{storage}', messages, storage)
    fast, typed = read_run(bag), read_run(bag, fast=False)
    assert len(fast) == len(trace.t)
    for f in dataclasses.fields(fast):
        a, b = getattr(fast, f.name), getattr(typed, f.name)
        if isinstance(a, np.ndarray):
            assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True), f.name
        elif f.name not in ('path', 'state'):
            assert a == b, f.name
    assert fast.torque_source == '/wheel_torques'
    assert np.array_equal(fast.tau, trace.tau)
    assert fast.wheel_rates is not None and np.isfinite(fast.wheel_rates[-1]).all()


def test_read_run_opens_the_bag_once(bag: FsPath, monkeypatch: pytest.MonkeyPatch) -> None:
    import dpf_control.bags.reader as bag_module

    opened: list[object] = []
    original = bag_module._open_reader

    def counting(*args: object, **kwargs: object) -> object:
        opened.append(args[0])
        return original(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(bag_module, '_open_reader', counting)
    read_run(bag)
    assert len(opened) == 1
