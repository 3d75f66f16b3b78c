"""Two sources of odometry told from one, without ROS (:mod:`.odometry_sources`)."""

from __future__ import annotations

import math

import pytest

from dpf_control.core.nodes.odometry_sources import SourceWatch

MS = 1_000_000


def test_one_source_with_resends_and_a_restart_is_one_source() -> None:
    watch = SourceWatch()
    t = 0.0
    for k in range(200):
        t += 0.01
        assert not watch.stamp(10 * MS * k, t)
        assert not watch.stamp(10 * MS * k, t + 0.001)      # a lockstep re-send: equal stamp
        assert not watch.sequence(k + 1, t)
    assert not watch.stamp(0, t + 0.01)                      # a new simulator: one jump back
    assert not watch.sequence(1, t + 0.01)
    for k in range(1, 200):                                  # ... which then goes on
        t += 0.01
        assert not watch.stamp(10 * MS * k, t)
        assert not watch.sequence(k + 1, t)
    assert watch.total == 2 and not watch.conflict


def test_interleaved_stamps_make_two_sources_until_one_is_left() -> None:
    watch = SourceWatch()
    t = 0.0
    found = []
    for k in range(100):          # a simulator at 5 s and another at 0 s, interleaved
        t += 0.01
        found.append(watch.stamp(5000 * MS + 10 * MS * k, t))
        found.append(watch.stamp(10 * MS * k, t + 0.005))
    start = found.index(True)
    assert start <= 3 and all(found[start:])                 # the second back-jump
    assert watch.conflict and watch.announce() and not watch.announce()
    assert 'two sources of odometry' in watch.message()
    t_end = t
    for k in range(100, 300):     # the second is gone
        t += 0.01
        watch.stamp(5000 * MS + 10 * MS * k, t)
    assert not watch.conflict and math.isnan(watch.since)
    assert t - t_end > watch.clear_after


def test_two_writers_show_in_their_sequence_numbers() -> None:
    watch = SourceWatch()
    t = 0.0
    for k in range(1, 20):        # identical stamps, two counters: 5000, 3, 5001, 4 ...
        t += 0.05
        watch.sequence(5000 + k, t)
        watch.sequence(k, t)
    assert watch.conflict
    assert 'sequence number' in watch.message()


def test_the_rule_takes_only_sane_settings() -> None:
    with pytest.raises(ValueError):
        SourceWatch(events=0)
    with pytest.raises(ValueError):
        SourceWatch(window=0.0)
