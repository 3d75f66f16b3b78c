"""``dpf_run --processes`` stopped by a signal: the node processes end with it, the bag is usable.

Real processes: ``dpf_run`` is started as a person starts it, the test waits until both node
processes run and the bag is being written, sends the signal, then waits (with a deadline) until
the node processes are gone and checks the bag.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys

import pytest
import yaml
from processes import alive, children_of, wait_for

from dpf_control.bags.metadata import mcap_path
from dpf_control.bags.reader import bag_info
from dpf_control.bags.recovery import recover_bag

pytestmark = pytest.mark.ros

DEADLINE = 60.0

LONG = {'name': 'long', 'path': 'start 0 0 0; line 1000', 'desired_speed': 1.0,
        'duration': 900.0, 'controller': {'stop_at_end': True}}


@contextlib.contextmanager
def start_run(tmp_path, processes: bool = True):
    """``dpf_run [--processes]`` on a long scenario, once its nodes run and its bag grows."""
    scenario = tmp_path / 'long.yaml'
    scenario.write_text(yaml.safe_dump(LONG))
    bag = tmp_path / 'bag'
    proc = subprocess.Popen([sys.executable, '-m', 'dpf_control.tools.run', str(scenario),
                             *(['--processes'] if processes else []), '--bag', str(bag)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ))
    children: list[int] = []

    def started() -> bool:
        children[:] = [pid for pid in children_of(proc.pid) if alive(pid)]
        mcap = next(bag.glob('*.mcap'), None) if bag.is_dir() else None
        return (len(children) == (2 if processes else 0) and mcap is not None
                and mcap.stat().st_size > 4096)
    try:
        assert wait_for(started), (proc.poll(), children, proc.stderr.read()
                                   if proc.poll() is not None else '')
        yield proc, children, bag
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=DEADLINE)
        for pid in children:
            if alive(pid):
                os.kill(pid, signal.SIGKILL)


@pytest.fixture
def running_run(tmp_path):
    with start_run(tmp_path) as running:
        yield running


@pytest.mark.parametrize('signum', [signal.SIGTERM, signal.SIGINT])
def test_a_signal_ends_the_nodes_and_closes_the_bag(running_run, signum) -> None:
    proc, children, bag = running_run
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=DEADLINE)
    assert proc.returncode == 130, err
    assert 'Traceback' not in err and 'KeyboardInterrupt' not in err, err
    assert wait_for(lambda: not any(alive(pid) for pid in children))
    info = bag_info(bag)            # closed: metadata.yaml written, summary readable
    assert info.topics['/odom'].message_count > 0


def test_sigkill_ends_the_nodes_and_the_bag_can_be_recovered(running_run) -> None:
    proc, children, bag = running_run
    proc.kill()
    proc.wait(timeout=DEADLINE)
    assert wait_for(lambda: not any(alive(pid) for pid in children)), \
        [pid for pid in children if alive(pid)]
    assert mcap_path(bag).stat().st_size > 0
    result = recover_bag(bag)
    assert result.rebuilt and result.message_counts['/odom'] > 0
    assert bag_info(bag).topics['/odom'].message_count > 0


def test_sigterm_closes_the_bag_of_a_run_in_one_process(tmp_path) -> None:
    with start_run(tmp_path, processes=False) as (proc, _, bag):
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=DEADLINE)
        assert proc.returncode == 130, err
        assert 'Traceback' not in err, err
        assert bag_info(bag).topics['/odom'].message_count > 0
