"""``dpf_path`` and ``dpf_speed`` as a person runs them: subprocesses on this test's domain."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest
from nav_msgs.msg import Path as PathMsg
from std_msgs.msg import Float64

from dpf_control.bags.topics import DESIRED_SPEED, PATH
from dpf_control.core.paths.path import from_poses
from dpf_control.core.paths.pathspec import parse_spec_text
from dpf_control.ros.qos import qos_profile
from dpf_control.ros.rosutil import spin_until

SPEC = 'start 0 0 0; line 5; arc 3 90; line 4; arc -2 90'


def run_tool(module: str, *args: str, timeout: float = 30.0) -> subprocess.Popen:
    env = dict(os.environ)
    return subprocess.Popen([sys.executable, '-m', module, *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finish(proc: subprocess.Popen, timeout: float = 60.0) -> str:
    """The stderr of ``proc`` once it exited; killed (and the test failed) past ``timeout``."""
    try:
        return proc.communicate(timeout=timeout)[1]
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        raise


def poses_of(msg: PathMsg) -> np.ndarray:
    return np.array([(p.pose.position.x, p.pose.position.y,
                      2 * math.atan2(p.pose.orientation.z, p.pose.orientation.w))
                     for p in msg.poses])


@pytest.mark.ros
@pytest.mark.parametrize('dense', [None, '0.05'])
def test_dpf_path_publishes_the_spec(ros_context, executor, dense) -> None:
    import rclpy.node

    node = rclpy.node.Node('listener', context=ros_context)
    executor.add_node(node)
    got: list[PathMsg] = []
    node.create_subscription(PathMsg, PATH.full_name(), got.append, qos_profile(PATH))
    args = [SPEC, '--once', '--timeout', '10'] + (['--dense', dense] if dense else [])
    proc = run_tool('dpf_control.tools.path', *args)
    assert spin_until(executor, lambda: bool(got), 20.0)
    out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    assert '4 segments' in out
    expected = parse_spec_text(SPEC)
    received = from_poses(poses_of(got[0]), form='dense' if dense else 'sparse')
    assert got[0].header.frame_id == 'odom'
    assert received.length == pytest.approx(expected.length, rel=1e-3 if dense else 1e-9)
    assert np.allclose(received.end, expected.end, atol=1e-6)
    if not dense:
        assert len(received.segments) == 4


@pytest.mark.ros
def test_dpf_speed_publishes(ros_context, executor) -> None:
    import rclpy.node

    node = rclpy.node.Node('listener', context=ros_context)
    executor.add_node(node)
    got: list[float] = []
    node.create_subscription(Float64, DESIRED_SPEED.full_name(), lambda m: got.append(m.data),
                             qos_profile(DESIRED_SPEED))
    proc = run_tool('dpf_control.tools.speed', '1.25', '--once', '--timeout', '10')
    assert spin_until(executor, lambda: bool(got), 20.0)
    proc.communicate(timeout=20)
    assert proc.returncode == 0
    assert got == [1.25]


@pytest.mark.parametrize('module,args,needle', [
    ('dpf_control.tools.path', ['start 0 0 0; line 5; arc 3 9x'], "'9x' is not a number"),
    ('dpf_control.tools.path', ['line -1'], 'line'),
    ('dpf_control.tools.path', [], 'required'),
    ('dpf_control.tools.path', ['line 1', '--dense', '-1'], 'positive'),
    ('dpf_control.tools.path', ['line 1', '--dense', '1e-9'],
     '--dense 1e-09 makes 1000000001 poses for 1 m; at most 100000'),
    ('dpf_control.tools.path', ['line 100', '--dense', '1e-4', '--once', '--timeout', '0'],
     '--dense 0.0001 makes 1000002 poses'),
    ('dpf_control.tools.path', ['line 1', '--dense', '0.5'], '--dense SPACING must be in'),
    ('dpf_control.tools.path', ['line 1', '--topic', 'bad topic'],
     "argument --topic: 'bad topic' is not a valid topic name"),
    ('dpf_control.tools.path', ['line 1', '--topic', '/a//b'], 'argument --topic'),
    ('dpf_control.tools.path', ['line 1', '--frame', 'my frame'], 'argument --frame'),
    ('dpf_control.tools.path', ['line 1', '--timeout', 'nan'], 'argument --timeout'),
    ('dpf_control.tools.path', ['line 1', '--ros-args', '--bogus'],
     '--ros-args: not valid ROS arguments'),
    ('dpf_control.tools.speed', ['nan'], 'finite'),
    ('dpf_control.tools.speed', ['fast'], 'invalid float'),
    ('dpf_control.tools.speed', ['1e9'], 'speed must be in [-100, 100] m/s, got 1e+09'),
    ('dpf_control.tools.speed', ['1', '--topic', 'bad topic'], 'argument --topic'),
    ('dpf_control.tools.speed', ['1', '--timeout', '-1'],
     'argument --timeout: must be in [0, 3600] s'),
    ('dpf_control.tools.speed', ['1', '--ros-args', '--bogus'], '--ros-args'),
])
def test_bad_arguments_give_a_usage_error(module, args, needle) -> None:
    proc = run_tool(module, *args)
    err = finish(proc)
    assert proc.returncode == 2, err
    assert err.startswith('usage: ') and needle in err, err
    assert 'Traceback' not in err


def test_a_huge_path_file_is_refused_before_it_is_read(tmp_path) -> None:
    huge = tmp_path / 'huge.csv'
    with open(huge, 'wb') as f:
        f.truncate(60 << 20)            # sparse: no disk space used
    proc = run_tool('dpf_control.tools.path', '--csv', str(huge))
    err = finish(proc)
    assert proc.returncode == 2, err
    assert 'is 60 MiB; a path file is at most 50 MiB' in err


# (more in test_tool_exit_codes: dpf_path --file and --once without a subscriber, with --debug)
@pytest.mark.parametrize('module,args,needle', [
    ('dpf_control.tools.path', ['--csv', '/'], 'cannot read /: Is a directory'),
    ('dpf_control.tools.speed', ['1', '--once', '--timeout', '0', '--topic',
                                     '/nobody_listens', '--ros-args', '-r',
                                     '__ns:=/r1', '--'], 'the speed was sent but nobody'),
])
def test_runtime_errors_are_one_line_exit_1(module, args, needle) -> None:
    proc = run_tool(module, *args)
    err = finish(proc)
    assert proc.returncode == 1, err
    prog = 'dpf_path' if module.endswith('.path') else 'dpf_speed'
    assert err.startswith(f'{prog}: error: ') and err.count('\n') == 1, err
    assert needle in err


@pytest.mark.ros
def test_ros_args_reach_the_node(ros_context, executor) -> None:
    """``dpf_speed 1 --ros-args -r __ns:=/r1`` is not a usage error: the node is in /r1."""
    import rclpy.node

    node = rclpy.node.Node('listener', context=ros_context)
    executor.add_node(node)
    got: list[float] = []
    node.create_subscription(Float64, '/r1/desired_speed', lambda m: got.append(m.data),
                             qos_profile(DESIRED_SPEED))
    proc = run_tool('dpf_control.tools.speed', '0.75',     # the default topic: relative
                    '--ros-args', '-r', '__ns:=/r1', '-r', '__node:=speed_r1', '--')
    try:
        assert spin_until(executor, lambda: bool(got) and ('speed_r1', '/r1')
                          in node.get_node_names_and_namespaces(), 20.0)
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    assert got == [0.75]      # the relative topic is /r1/desired_speed for the node in /r1



@pytest.mark.ros
def test_sigterm_at_any_moment_of_dpf_speed_exits_0_quietly() -> None:
    """SIGTERM while dpf_speed starts ROS, creates its node, waits or sends: exit 0, nothing on
    stderr (rclpy's own handler shut the context down under the executor: 'Failed to create
    publisher: rcl node's context is invalid', exit 1, about one run in five)."""
    import signal
    import time

    for delay in (0.0, 0.05, 0.1, 0.2, 0.3, 0.45, 0.6, 0.8):
        proc = run_tool('dpf_control.tools.speed', '0.5', '--timeout', '0',
                        '--topic', '/sigterm_probe')
        assert proc.stdout is not None
        proc.stdout.readline()                 # its first line: rclpy starts next
        time.sleep(delay)
        proc.send_signal(signal.SIGTERM)
        err = finish(proc)
        assert proc.returncode == 0 and err == '', (delay, proc.returncode, err)
