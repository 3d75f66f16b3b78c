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
    proc, workers, out = running_sweep
    os.kill(workers[0], signal.SIGKILL)
    _, err = proc.communicate(timeout=DEADLINE)
    assert proc.returncode == 1, err
    assert err.splitlines()[-1] == (
        'dpf_sweep: error: a worker process died (killed, or out of memory?); the sweep is '
        f'incomplete: 0 of 200000 runs finished are kept in {out / "sweep.parts"}; --resume '
        'continues the sweep'), err
    assert 'Traceback' not in err
    assert wait_for(lambda: not any(alive(pid) for pid in workers), DEADLINE)


def _sweep_command(out, *extra: str) -> list[str]:
    return [sys.executable, '-m', 'dpf_control.tools.sweep', '--random', '100', '--range',
            'heading_deg=-180:180', 'initial_speed=0:3', '--duration', '3', '--workers', '2',
            '--chunk', '10', '--no-plot', '--out', str(out), *extra]


def test_ctrl_c_keeps_the_finished_chunks_and_resume_runs_only_the_others(tmp_path) -> None:
    """Stopped after a few chunks: what finished is on disk (one Parquet file per chunk);
    ``--resume`` runs the other chunks only, and the table is the uninterrupted sweep's."""
    import csv

    import pyarrow.parquet as pq

    out = tmp_path / 'out'
    parts = out / 'sweep.parts'
    proc = subprocess.Popen(_sweep_command(out), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, process_group=0)
    try:
        assert wait_for(lambda: len(list(parts.glob('*.parquet'))) >= 2, DEADLINE), \
            proc.poll()
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=DEADLINE)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=DEADLINE)
    assert proc.returncode == 130, err
    assert 'Traceback' not in err, err
    kept = {p.name: p.stat().st_mtime_ns for p in parts.glob('*.parquet')}
    runs_kept = sum(pq.read_metadata(parts / name).num_rows for name in kept)
    assert len(kept) >= 2 and runs_kept == 10 * len(kept) < 100
    assert f'{runs_kept} of 100 runs finished are kept in {parts}' in err, err

    with pytest.raises(subprocess.CalledProcessError):    # the interrupted sweep is not lost
        subprocess.run(_sweep_command(out, '--quiet'), check=True, capture_output=True,
                       timeout=DEADLINE)
    assert {p.name: p.stat().st_mtime_ns for p in parts.glob('*.parquet')} == kept

    done = subprocess.run(_sweep_command(out, '--resume'), capture_output=True, text=True,
                          timeout=3 * DEADLINE)
    assert done.returncode == 0, done.stderr
    assert f'{runs_kept} of 100 runs taken from the interrupted sweep' in done.stderr
    assert not parts.exists()

    fresh = subprocess.run(_sweep_command(tmp_path / 'fresh', '--quiet'),
                           capture_output=True, text=True, timeout=3 * DEADLINE)
    assert fresh.returncode == 0, fresh.stderr

    def rows(folder):
        with open(folder / 'sweep.csv', newline='', encoding='utf-8') as f:
            return list(csv.reader(f))

    resumed = rows(out)
    assert [int(r[0]) for r in resumed[1:]] == list(range(100))    # each run once, in order
    assert resumed == rows(tmp_path / 'fresh')


def test_resume_of_another_sweep_or_of_nothing_is_refused(tmp_path) -> None:
    from dpf_control.tools.sweep import main

    out = tmp_path / 'out'
    argv = ['--random', '4', '--range', 'k_p=1:2', '--duration', '0.5', '--workers', '1',
            '--chunk', '2', '--no-plot', '--quiet', '--out', str(out)]
    with pytest.raises(SystemExit) as stop:
        main([*argv, '--resume'])
    assert stop.value.code == 2
    assert main(argv) == 0
    with pytest.raises(SystemExit) as stop:                 # finished: nothing to resume
        main([*argv, '--resume'])
    assert stop.value.code == 2
