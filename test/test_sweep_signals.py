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


def test_workers_killed_while_one_is_idle_break_the_pool_without_a_hang() -> None:
    """Both workers killed, one of them idle (``multiprocessing.Pool``'s idle worker holds its
    task queue's lock: stopping that pool waited for the lock for ever): the results end with
    :class:`WorkerDied` and the pool stops."""
    import threading

    from dpf_control.analysis import sweep
    from dpf_control.core.paths.geometry import Line
    from dpf_control.core.paths.path import GeometricPath

    spec = sweep.SweepSpec(path=GeometricPath([Line((0.0, 0.0), (50.0, 0.0))]), duration=30.0)
    table = sweep._complete(spec, {'k_p': [1.0] * 40})
    bounds = [(i, i + 20) for i in range(0, 40, 20)]
    pool, first = sweep._start_pool(2, spec, table, bounds[:1])    # one busy, one idle
    outcome: list[BaseException | None] = []

    def consume() -> None:
        try:
            list(sweep._pool_results(pool, first, iter(bounds[1:]), poll=0.05))
            outcome.append(None)
        except BaseException as err:
            outcome.append(err)
        finally:
            sweep._stop_pool(pool, timeout=5.0)
            outcome.append(None)

    pids = [p.pid for p in pool._processes.values()]
    assert len(pids) == 2
    for pid in pids:
        os.kill(pid, signal.SIGKILL)
    thread = threading.Thread(target=consume, daemon=True)
    thread.start()
    thread.join(DEADLINE)
    assert not thread.is_alive(), 'the pool did not stop'
    assert isinstance(outcome[0], sweep.WorkerDied), outcome
    assert not any(alive(pid) for pid in pids)


def test_a_pool_broken_between_two_results_is_a_dead_worker() -> None:
    """The workers killed after a task finished: the next submission finds the pool broken,
    which is a :class:`WorkerDied` too (not the executor's own error)."""
    from dpf_control.analysis import sweep
    from dpf_control.core.paths.geometry import Line
    from dpf_control.core.paths.path import GeometricPath

    spec = sweep.SweepSpec(path=GeometricPath([Line((0.0, 0.0), (5.0, 0.0))]), duration=0.1)
    table = sweep._complete(spec, {'k_p': [1.0] * 2})
    pool, first = sweep._start_pool(2, spec, table, [(0, 1)])
    try:
        first[0].result(timeout=DEADLINE)
        pids = [p.pid for p in pool._processes.values()]
        for pid in pids:
            os.kill(pid, signal.SIGKILL)
        assert wait_for(lambda: pool._broken, DEADLINE)
        results = sweep._pool_results(pool, first, iter([(1, 2)]), poll=0.05)
        with pytest.raises(sweep.WorkerDied, match='a worker process died'):
            list(results)
    finally:
        sweep._stop_pool(pool, timeout=5.0)
