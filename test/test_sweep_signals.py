"""``dpf_sweep`` stopped by Ctrl-C or SIGTERM: the pool stops, the tool exits 130 quietly.

Real processes: the sweep runs in a process group of its own, as at a terminal, where Ctrl-C
signals the whole group (the parent and every worker).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import pytest
from processes import alive, children_of, wait_for

DEADLINE = 60.0


@pytest.fixture
def running_sweep(tmp_path):
    out = tmp_path / 'out'
    proc = subprocess.Popen([sys.executable, '-m', 'dpf_control.tools.sweep', '--random',
                             '200000', '--range', 'heading_deg=-180:180', '--duration', '60',
                             '--workers', '2', '--chunk', '500', '--no-plot', '--out',
                             str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, process_group=0)
    workers: list[int] = []

    def started() -> bool:
        workers[:] = children_of(proc.pid)
        return len(workers) >= 2
    try:
        assert wait_for(started, DEADLINE), proc.poll()
        yield proc, workers, out
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=DEADLINE)
        for pid in workers:
            if alive(pid):
                os.kill(pid, signal.SIGKILL)


@pytest.mark.parametrize('how', ['ctrl-c', 'sigterm'])
def test_interrupting_stops_the_pool_and_exits_130(running_sweep, how) -> None:
    proc, workers, out = running_sweep
    if how == 'ctrl-c':
        os.killpg(proc.pid, signal.SIGINT)      # what the terminal does
    else:
        proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=DEADLINE)
    assert proc.returncode == 130, err
    assert 'Traceback' not in err and 'KeyboardInterrupt' not in err, err
    assert wait_for(lambda: not any(alive(pid) for pid in workers), DEADLINE)
    assert not (out / 'sweep.csv').exists()


def test_a_killed_worker_ends_the_sweep_with_an_error(running_sweep) -> None:
    """``multiprocessing.Pool`` would wait forever for the lost chunk."""
    proc, workers, _ = running_sweep
    os.kill(workers[0], signal.SIGKILL)
    _, err = proc.communicate(timeout=DEADLINE)
    assert proc.returncode == 1, err
    assert err.endswith('dpf_sweep: error: a worker process died (killed, or out of memory?); '
                        'the sweep is incomplete\n'), err
    assert 'Traceback' not in err
    assert wait_for(lambda: not any(alive(pid) for pid in workers), DEADLINE)
