"""``dpf_sweep`` and ``dpf_compare`` on a real Dask cluster on this machine: a ``dask scheduler``
and two ``dask worker`` processes (the README's commands), bound to 127.0.0.1 on free ports.

The cluster's results are the local ones row for row; a worker killed mid-run loses nothing:
the chunks it was running are redone by the other worker, and every run is in the table once.
"""

from __future__ import annotations

import csv
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from processes import wait_for

pytestmark = pytest.mark.xdist_group('dask_cluster')

DEADLINE = 120.0
DASK = [sys.executable, '-m', 'dask']


class Cluster:
    """A scheduler and its workers, each ``dask`` command in a process group of its own."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.scheduler: subprocess.Popen | None = None
        self.workers: dict[str, subprocess.Popen] = {}
        self.address = ''
        self._count = 0

    def _start(self, args: list[str], log: str) -> subprocess.Popen:
        with open(self.folder / log, 'wb') as out:
            return subprocess.Popen([*DASK, *args], stdout=out, stderr=subprocess.STDOUT,
                                    process_group=0, cwd=self.folder)

    def start_scheduler(self) -> None:
        # port 0: a free port, read back from the log; it stops itself after 10 idle minutes
        self.scheduler = self._start(['scheduler', '--host', '127.0.0.1', '--port', '0',
                                      '--no-dashboard', '--idle-timeout', '600'],
                                     'scheduler.log')
        log = self.folder / 'scheduler.log'
        pattern = re.compile(r'Scheduler at:\s+(tcp://127\.0\.0\.1:\d+)')

        def started() -> bool:
            match = pattern.search(log.read_text(errors='replace'))
            if match:
                self.address = match.group(1)
            return bool(match) or self.scheduler.poll() is not None
        assert wait_for(started, DEADLINE) and self.address, log.read_text()

    def start_worker(self) -> str:
        """One more worker (one process, one thread); its name. It stops itself a minute
        after losing the scheduler."""
        name = f'w{self._count}'
        self._count += 1
        self.workers[name] = self._start(
            ['worker', self.address, '--host', '127.0.0.1', '--nworkers', '1', '--nthreads',
             '1', '--name', name, '--no-dashboard', '--death-timeout', '60',
             '--local-directory', os.fspath(self.folder / name)], f'{name}.log')
        return name

    def client(self):   # type: ignore[no-untyped-def]
        from distributed import Client

        return Client(self.address, timeout=DEADLINE, set_as_default=False)

    def wait_for_workers(self, count: int) -> None:
        with self.client() as client:
            client.wait_for_workers(count, timeout=DEADLINE)

    def kill_worker(self, name: str) -> None:
        """SIGKILL the worker's whole process group (its nanny and its worker process)."""
        process = self.workers.pop(name)
        os.killpg(process.pid, signal.SIGKILL)
        process.wait(timeout=DEADLINE)

    def stop(self) -> None:
        for process in [*self.workers.values(), self.scheduler]:
            if process is not None and process.poll() is None:
                os.killpg(process.pid, signal.SIGTERM)
        for process in [*self.workers.values(), self.scheduler]:
            if process is None:
                continue
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait(timeout=DEADLINE)


@pytest.fixture(scope='module')
def cluster(tmp_path_factory):
    cluster = Cluster(tmp_path_factory.mktemp('dask'))
    try:
        cluster.start_scheduler()
        cluster.start_worker()
        cluster.start_worker()
        cluster.wait_for_workers(2)
        yield cluster
    finally:
        cluster.stop()


def tool(module: str, *argv: str, timeout: float = 3 * DEADLINE) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, '-m', f'dpf_control.tools.{module}', *argv],
                          capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, proc.stderr
    return proc


def csv_rows(path: Path, drop: tuple[str, ...] = ()) -> list[list[str]]:
    with open(path, newline='', encoding='utf-8') as f:
        rows = list(csv.reader(f))
    keep = [i for i, name in enumerate(rows[0]) if name not in drop]
    return [[row[i] for i in keep] for row in rows]


SWEEP = ('--random', '12', '--range', 'heading_deg=-180:180', 'initial_speed=0:3',
         'm_c_factor=0.5:2', '--set', 'noise_position=0.01', '--duration', '2', '--chunk', '3',
         '--no-plot', '--quiet')


def test_a_sweep_on_the_cluster_is_the_local_sweep_row_for_row(cluster, tmp_path) -> None:
    tool('sweep', *SWEEP, '--workers', '2', '--out', os.fspath(tmp_path / 'local'))
    remote = tool('sweep', *SWEEP, '--scheduler', cluster.address, '--out',
                  os.fspath(tmp_path / 'cluster'))
    assert f'2 worker(s) of {cluster.address}' in remote.stdout
    local_rows = csv_rows(tmp_path / 'local' / 'sweep.csv')
    assert len(local_rows) == 13
    assert csv_rows(tmp_path / 'cluster' / 'sweep.csv') == local_rows


def test_a_compare_on_the_cluster_is_the_local_compare_row_for_row(cluster, tmp_path) -> None:
    argv = ('--families', 'tight_arcs', '--limit', '1', '--controllers', 'robust', 'rpp',
            'stanley', '--no-plots', '--quiet')
    tool('compare', *argv, '--workers', '2', '--out', os.fspath(tmp_path / 'local'))
    tool('compare', *argv, '--scheduler', cluster.address, '--out',
         os.fspath(tmp_path / 'cluster'))
    local_rows = csv_rows(tmp_path / 'local' / 'results.csv', drop=('wall_time',))
    assert len(local_rows) == 1 + 3
    assert csv_rows(tmp_path / 'cluster' / 'results.csv', drop=('wall_time',)) == local_rows


def test_a_worker_killed_mid_run_loses_nothing_and_doubles_nothing(cluster, tmp_path) -> None:
    """The worker running a chunk is killed once a few chunks are done: the scheduler gives
    its chunks to the other worker; the table has every run once, equal to the local one."""
    argv = ('--random', '24', '--range', 'heading_deg=-180:180', 'initial_speed=0:3',
            '--duration', '6', '--chunk', '3', '--no-plot', '--quiet')
    out = tmp_path / 'cluster'
    proc = subprocess.Popen([sys.executable, '-m', 'dpf_control.tools.sweep', *argv,
                             '--scheduler', cluster.address, '--out', os.fspath(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    parts = out / 'sweep.parts'
    victim, running = None, []
    try:
        with cluster.client() as client:
            def one_done_and_one_running() -> bool:
                nonlocal victim, running
                if proc.poll() is not None or len(list(parts.glob('*.parquet'))) < 1:
                    return proc.poll() is not None
                names = {addr: info['name']
                         for addr, info in client.scheduler_info()['workers'].items()}
                busy = {names[a]: keys for a, keys in client.processing().items() if keys}
                if busy:
                    victim, running = next(iter(busy.items()))
                return victim is not None
            assert wait_for(one_done_and_one_running, DEADLINE, step=0.02), proc.poll()
            assert proc.poll() is None, 'the sweep ended before a worker could be killed'
            cluster.kill_worker(victim)
        _, stderr = proc.communicate(timeout=3 * DEADLINE)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=DEADLINE)
        replacement = cluster.start_worker()        # two workers again for the other tests
    assert proc.returncode == 0, stderr
    assert running, 'the killed worker was running a chunk'
    rows = csv_rows(out / 'sweep.csv')
    assert [int(r[0]) for r in rows[1:]] == list(range(24))        # every run, once
    tool('sweep', *argv, '--workers', '2', '--out', os.fspath(tmp_path / 'local'))
    assert rows == csv_rows(tmp_path / 'local' / 'sweep.csv')
    assert replacement in cluster.workers
    cluster.wait_for_workers(2)


def test_no_scheduler_at_the_address_is_one_line_and_exit_1(tmp_path) -> None:
    import socket

    with socket.socket() as s:            # a port with nothing listening on it
        s.bind(('127.0.0.1', 0))
        port = s.getsockname()[1]
    proc = subprocess.run([sys.executable, '-m', 'dpf_control.tools.sweep', '--duration',
                           '0.1', '--quiet', '--scheduler', f'tcp://127.0.0.1:{port}',
                           '--out', os.fspath(tmp_path)],
                          capture_output=True, text=True, timeout=3 * DEADLINE)
    assert proc.returncode == 1, proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith(f'dpf_sweep: error: cannot reach the Dask scheduler at '
                           f'tcp://127.0.0.1:{port}'), proc.stderr
    assert 'Traceback' not in proc.stderr


@pytest.mark.parametrize('argv, needle', [
    (['--scheduler', '127.0.0.1:8786'], 'expected a scheduler address tcp://HOST:PORT'),
    (['--scheduler', 'tcp://127.0.0.1:8786', '--workers', '2'], 'not allowed with argument'),
])
def test_bad_scheduler_arguments_are_usage_errors(argv, needle, tmp_path, capsys) -> None:
    from dpf_control.tools.compare import main as compare_main
    from dpf_control.tools.sweep import main as sweep_main

    for main in (sweep_main, compare_main):
        with pytest.raises(SystemExit) as stop:
            main([*argv, '--out', os.fspath(tmp_path), '--quiet'])
        assert stop.value.code == 2
        assert needle in capsys.readouterr().err
