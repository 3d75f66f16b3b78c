"""The executors of chunks (local processes) and the chunk store: results once per chunk, in
order; a dead worker is an error, never a hang; a store keeps what finished and a resumed run
redoes nothing. (A real Dask cluster: ``test_cluster.py``.)"""

from __future__ import annotations

import math
import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from processes import alive, wait_for

from dpf_control.analysis.chunk_store import ChunkStore, StoreError, digest
from dpf_control.analysis.executor import (
    Chunk,
    LocalExecutor,
    WorkerDied,
    check_address,
    chunk_bounds,
    run_chunks,
)

DEADLINE = 60.0
CALLS: list[int] = []


def square(values: list[int]) -> dict[str, np.ndarray]:
    """A chunk: the squares of its values, as columns."""
    CALLS.append(len(values))
    return {'value': np.asarray(values), 'square': np.asarray(values) ** 2}


def fail_on(values: list[int], bad: int) -> dict[str, np.ndarray]:
    if bad in values:
        raise ValueError(f'value {bad} refused')
    return square(values)


def wait_until_exists(path: str) -> int:
    """A chunk that is busy until ``path`` exists (or a minute passed)."""
    end = time.monotonic() + DEADLINE
    while not os.path.exists(path) and time.monotonic() < end:
        time.sleep(0.01)
    return os.getpid()


def chunks_of(values: list[int], size: int) -> list[Chunk]:
    return [Chunk(f'v-{a}-{b}', square, (values[a:b],), b - a)
            for a, b in chunk_bounds(len(values), size)]


@pytest.mark.parametrize('workers', [1, 2])
def test_results_come_once_per_chunk_and_in_order(workers) -> None:
    values = list(range(23))
    results = run_chunks(LocalExecutor(workers, poll=0.05), chunks_of(values, 3))
    assert np.concatenate([r['value'] for r in results]).tolist() == values
    assert np.concatenate([r['square'] for r in results]).tolist() == [v * v for v in values]


def test_chunk_bounds_keep_every_slot_busy() -> None:
    assert chunk_bounds(10, 4) == [(0, 4), (4, 8), (8, 10)]
    assert chunk_bounds(10, 1000, slots=2) == [(0, 5), (5, 10)]
    assert chunk_bounds(3, 1000, slots=8) == [(0, 1), (1, 2), (2, 3)]


@pytest.mark.parametrize('workers', [1, 2])
def test_a_failing_chunk_ends_the_run_with_its_error_and_the_others_are_kept(
        tmp_path, workers) -> None:
    store = ChunkStore(tmp_path / 'parts')
    chunks = [Chunk(f'c{i}', fail_on, ([i], 5), 1) for i in range(8)]
    store.start('test', 'job', [c.key for c in chunks])
    with pytest.raises(ValueError, match='value 5 refused'):
        run_chunks(LocalExecutor(workers, poll=0.05), chunks, store=store)
    finished = store.finished()
    assert 'c5' not in finished
    if workers == 1:
        assert finished == ['c0', 'c1', 'c2', 'c3', 'c4']
    else:       # c5 is submitted once c0 is done; the others may or may not have finished
        assert 'c0' in finished
    for key in finished:
        assert store.read(key)['square'].tolist() == [int(key[1:]) ** 2]


def test_an_interrupted_run_keeps_what_finished_and_a_resumed_one_redoes_nothing(
        tmp_path) -> None:
    values = list(range(10))
    chunks = chunks_of(values, 2)
    store = ChunkStore(tmp_path / 'parts')
    store.start('test', digest(values), [c.key for c in chunks])

    def stop_after_two(runs, total, done, count) -> None:
        if done == 2:
            raise KeyboardInterrupt
    CALLS.clear()
    with pytest.raises(KeyboardInterrupt):
        run_chunks(LocalExecutor(1), chunks, store=store, progress=stop_after_two)
    assert store.finished() == ['v-0-2', 'v-2-4'] and CALLS == [2, 2]

    again = ChunkStore(tmp_path / 'parts')
    again.resume('test', digest(values))
    seen = []
    CALLS.clear()
    results = run_chunks(LocalExecutor(1), chunks, store=again,
                         progress=lambda *counts: seen.append(counts))
    assert CALLS == [2, 2, 2]                       # only the three chunks not on disk
    assert seen[0] == (4, 10, 2, 5) and seen[-1] == (10, 10, 5, 5)
    assert np.concatenate([r['square'] for r in results]).tolist() == [v * v for v in values]
    for got, want in zip(results, run_chunks(LocalExecutor(1), chunks), strict=True):
        for name in ('value', 'square'):
            assert got[name].dtype == want[name].dtype
            np.testing.assert_array_equal(got[name], want[name])


def test_store_round_trips_columns_and_rows_with_their_types(tmp_path) -> None:
    store = ChunkStore(tmp_path / 'parts')
    store.start('test', 'job', ['cols', 'rows'], {'bounds': [[0, 3]]})
    columns = {'x': np.array([0.1, math.nan, -1e-300]), 'n': np.array([1, 2, 3]),
               'ok': np.array([True, False, True]), 'name': np.array(['a', 'bb', 'c'])}
    rows = [{'family': 'f', 'success': True, 'time': 1.5, 'count': 2},
            {'family': 'g', 'success': False, 'time': math.nan, 'count': 3}]
    store.write('cols', columns)
    store.write('rows', rows)
    back = store.read('cols')
    for name, values in columns.items():
        assert back[name].dtype.kind == values.dtype.kind, name
        np.testing.assert_array_equal(back[name], values)
    got = store.read('rows')
    assert [type(v) for v in got[0].values()] == [str, bool, float, int]
    assert got[0] == rows[0] and got[1]['family'] == 'g' and math.isnan(got[1]['time'])
    assert store.runs('cols') == 3 and store.finished() == ['cols', 'rows']

    with pytest.raises(StoreError, match='interrupted study already'):
        ChunkStore(tmp_path / 'parts').start('test', 'job', ['a'])
    with pytest.raises(StoreError, match='another study'):
        ChunkStore(tmp_path / 'parts').resume('test', 'other job')
    with pytest.raises(StoreError, match='no interrupted study'):
        ChunkStore(tmp_path / 'none').resume('test', 'job')
    assert ChunkStore(tmp_path / 'parts').resume('test', 'job') == {'bounds': [[0, 3]]}

    (tmp_path / 'parts' / 'rows.parquet.tmp').write_bytes(b'half a file')
    (tmp_path / 'parts' / 'notes.txt').write_text('mine')
    store.remove()
    assert [p.name for p in (tmp_path / 'parts').iterdir()] == ['notes.txt']


def test_a_chunk_being_written_is_not_finished(tmp_path) -> None:
    store = ChunkStore(tmp_path / 'parts')
    store.start('test', 'job', ['a'])
    (tmp_path / 'parts' / 'a.parquet.tmp').write_bytes(b'PAR1')
    assert store.finished() == [] and not store.has('a')


def test_scheduler_addresses() -> None:
    assert check_address('tcp://127.0.0.1:8786') == 'tcp://127.0.0.1:8786'
    assert check_address('tcp://node-3.cluster:8786')
    assert check_address('tls://[::1]:8786')
    for bad in ('127.0.0.1:8786', 'tcp://host', 'tcp://host:0', 'tcp://host:99999',
                'http://host:80', 'tcp://a b:1'):
        with pytest.raises(ValueError, match='tcp://HOST:PORT'):
            check_address(bad)


def _run_in_thread(executor: LocalExecutor, chunks: list[Chunk], results: dict,
                   on_result=None) -> tuple[threading.Thread, list]:
    outcome: list[BaseException | None] = []

    def target() -> None:
        try:
            executor.run(chunks, on_result or results.__setitem__)
            outcome.append(None)
        except BaseException as err:
            outcome.append(err)
    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    return thread, outcome


def test_workers_killed_while_one_is_idle_break_the_pool_without_a_hang(tmp_path) -> None:
    """Both workers killed, one of them idle (``multiprocessing.Pool``'s idle worker holds its
    task queue's lock: stopping that pool waited for the lock for ever): the run ends with
    :class:`WorkerDied` and the workers are gone."""
    executor = LocalExecutor(2, poll=0.05)
    never = os.fspath(tmp_path / 'never')
    results: dict = {}
    chunks = [Chunk('busy', wait_until_exists, (never,)),
              Chunk('quick', square, ([1],))]
    thread, outcome = _run_in_thread(executor, chunks, results)
    assert wait_for(lambda: 1 in results and len(executor.processes()) == 2, DEADLINE)
    pids = [p.pid for p in executor.processes()]
    for pid in pids:
        os.kill(pid, signal.SIGKILL)
    thread.join(DEADLINE)
    assert not thread.is_alive(), 'the pool did not stop'
    assert isinstance(outcome[0], WorkerDied), outcome
    assert wait_for(lambda: not any(alive(pid) for pid in pids), DEADLINE)


def test_a_pool_broken_between_two_results_is_a_dead_worker(tmp_path) -> None:
    """The workers killed while a result is handed over: the pool is broken when the next
    chunk is submitted, which is a :class:`WorkerDied` too (not the executor's own error)."""
    executor = LocalExecutor(2, poll=0.05)
    killed: list[int] = []

    def kill_at_first(index, result) -> None:
        if not killed:
            killed.extend(p.pid for p in executor.processes())
            for pid in killed:
                os.kill(pid, signal.SIGKILL)
            assert wait_for(lambda: executor.pool._broken, DEADLINE)
    chunks = [Chunk(f'c{i}', square, ([i],)) for i in range(6)]
    with pytest.raises(WorkerDied, match='a worker process died'):
        executor.run(chunks, kill_at_first)
    assert executor.pool is None
    assert wait_for(lambda: not any(alive(pid) for pid in killed), DEADLINE)


def test_a_finished_run_leaves_no_worker_behind(tmp_path: Path) -> None:
    executor = LocalExecutor(2, poll=0.05)
    never = os.fspath(tmp_path / 'never')
    thread, outcome = _run_in_thread(
        executor, [Chunk(f'b{i}', wait_until_exists, (never,)) for i in range(4)], {})
    assert wait_for(lambda: len(executor.processes()) == 2, DEADLINE)
    pids = [p.pid for p in executor.processes()]
    (tmp_path / 'never').write_text('')       # the chunks finish: the run ends normally
    thread.join(DEADLINE)
    assert outcome == [None]
    assert wait_for(lambda: not any(alive(pid) for pid in pids), DEADLINE)
