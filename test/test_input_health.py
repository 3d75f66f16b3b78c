"""The rules of input health without ROS: a stalled reader found from its watcher, the
problems merged into a report (:mod:`dpf_control.core.nodes.input_health`)."""

from __future__ import annotations

import pytest

from dpf_control.core.nodes.input_health import ERROR, OK, WARN, InputProblems, StallWatch, merge


def test_a_reader_that_delivers_what_its_watcher_takes_is_never_stalled() -> None:
    watch = StallWatch(grace=0.5)
    for k in range(100):
        t = 0.1 * k
        data = bytes([k % 256]) * 8
        if k % 2:          # either order: the watcher first or the reader first
            watch.watched(data, t)
            watch.delivered(data)
        else:
            watch.delivered(data)
            watch.watched(data, t)
        assert watch.stalled(t + 0.05) is None
    assert watch.stalls == 0


def test_messages_only_the_watcher_takes_stall_the_reader_after_the_grace() -> None:
    watch = StallWatch(grace=0.5)
    watch.delivered(b'old')
    watch.watched(b'old', 1.0)              # the same message: not new
    assert watch.stalled(5.0) is None
    watch.watched(b'new-1', 6.0)
    watch.watched(b'new-2', 6.3)
    assert watch.stalled(6.4) is None       # within the grace of the first one
    assert watch.stalled(6.5) == b'new-2'   # the latest
    assert watch.stalls == 1
    assert watch.stalled(9.0) is None       # the watch starts anew


def test_a_delivery_within_the_grace_clears_the_suspicion() -> None:
    watch = StallWatch(grace=0.5)
    watch.watched(b'a', 0.0)
    watch.delivered(b'b')                   # the reader is alive
    assert watch.stalled(1.0) is None


def test_grace_must_be_positive() -> None:
    with pytest.raises(ValueError):
        StallWatch(grace=0.0)


def test_problems_merge_into_a_report_errors_first() -> None:
    problems = InputProblems()
    assert merge(OK, 'running', {'a': '1'}, problems) == (
        OK, 'running', {'a': '1', 'input_stalls_total': '0', 'undecodable_inputs_total': '0'})
    problems.refused('/desired_speed')
    problems.refused('/desired_speed')
    level, message, values = merge(OK, 'running', {}, problems)
    assert level == WARN and message == '2 undecodable messages on /desired_speed refused'
    assert values['undecodable_inputs_total'] == '2'
    problems.stall('/odom')
    problems.errors.append('two sources of odometry')
    level, message, _ = merge(WARN, 'no path yet', {}, problems)
    assert level == ERROR
    assert message.startswith('two sources of odometry; no path yet; 2 undecodable')
    assert '/odom: a publisher was silenced' in message
    problems.clear()
    assert merge(WARN, 'no path yet', {}, problems)[:2] == (WARN, 'no path yet')
    assert problems.stalls_total == 1 and problems.undecodable_total == 2
