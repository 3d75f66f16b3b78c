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

from dpf_control.paths import from_poses
from dpf_control.pathspec import parse_spec_text
from dpf_control.rosutil import spin_until
from dpf_control.topics import DESIRED_SPEED, PATH, qos_profile

SPEC = 'start 0 0 0; line 5; arc 3 90; line 4; arc -2 90'


def run_tool(module: str, *args: str, timeout: float = 30.0) -> subprocess.Popen:
    env = dict(os.environ)
    return subprocess.Popen([sys.executable, '-m', module, *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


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
    node.create_subscription(PathMsg, PATH.name, got.append, qos_profile(PATH))
    args = [SPEC, '--once', '--timeout', '10'] + (['--dense', dense] if dense else [])
    proc = run_tool('dpf_control.tools.path_cli', *args)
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
    node.create_subscription(Float64, DESIRED_SPEED.name, lambda m: got.append(m.data),
                             qos_profile(DESIRED_SPEED))
    proc = run_tool('dpf_control.tools.speed_cli', '1.25', '--once', '--timeout', '10')
    assert spin_until(executor, lambda: bool(got), 20.0)
    proc.communicate(timeout=20)
    assert proc.returncode == 0
    assert got == [1.25]


@pytest.mark.parametrize('module,args,needle', [
    ('dpf_control.tools.path_cli', ['start 0 0 0; line 5; arc 3 9x'], "'9x' is not a number"),
    ('dpf_control.tools.path_cli', ['line -1'], 'line'),
    ('dpf_control.tools.path_cli', [], 'required'),
    ('dpf_control.tools.path_cli', ['line 1', '--dense', '-1'], 'positive'),
    ('dpf_control.tools.speed_cli', ['nan'], 'finite'),
    ('dpf_control.tools.speed_cli', ['fast'], 'invalid float'),
])
def test_bad_arguments_give_a_usage_error(module, args, needle) -> None:
    proc = run_tool(module, *args)
    _, err = proc.communicate(timeout=20)
    assert proc.returncode == 2
    assert 'usage:' in err and needle in err


def test_sigterm_interrupts_like_ctrl_c_and_is_restored():
    import os
    import signal

    from dpf_control.tools.cli import sigterm_interrupts

    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(KeyboardInterrupt), sigterm_interrupts():
        os.kill(os.getpid(), signal.SIGTERM)
        for _ in range(1000):       # the handler runs between bytecodes, at once
            pass
    assert signal.getsignal(signal.SIGTERM) is before
