"""The command-line conventions shared by every tool (``dpf_control.tools.cli``)."""

from __future__ import annotations

import pytest

from dpf_control.tools.cli import ToolError, run_tool, split_ros_args


def test_split_ros_args_takes_every_group_until_a_lone_double_dash():
    own, ros = split_ros_args(['1.5', '--ros-args', '-r', '__ns:=/r1', '--', '--once',
                               '--ros-args', '-p', 'a:=1'])
    assert own == ['1.5', '--once']
    assert ros == ['--ros-args', '-r', '__ns:=/r1', '--ros-args', '-p', 'a:=1']


def test_split_ros_args_without_ros_args_changes_nothing():
    assert split_ros_args(['a', '--b', '--']) == (['a', '--b', '--'], [])


def test_run_tool_maps_failures_to_one_line_and_exit_1(capsys):
    def fail() -> int:
        raise ToolError('the bag is damaged')

    assert run_tool('dpf_x', fail) == 1
    err = capsys.readouterr().err
    assert err == 'dpf_x: error: the bag is damaged\n'


def test_run_tool_shows_the_traceback_with_debug(capsys):
    def fail() -> int:
        raise OSError(28, 'No space left on device')

    assert run_tool('dpf_x', fail, debug=True) == 1
    err = capsys.readouterr().err
    assert 'Traceback' in err
    assert err.endswith('dpf_x: error: [Errno 28] No space left on device\n')


def test_run_tool_is_quiet_on_ctrl_c(capsys):
    def interrupted() -> int:
        raise KeyboardInterrupt

    assert run_tool('dpf_x', interrupted) == 130
    assert capsys.readouterr().err == ''


def test_run_tool_passes_exit_codes_and_usage_errors_through():
    assert run_tool('dpf_x', lambda: 0) == 0
    with pytest.raises(SystemExit):
        run_tool('dpf_x', lambda: (_ for _ in ()).throw(SystemExit(2)))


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
