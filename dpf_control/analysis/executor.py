"""Where the chunks of a study run: in this process, in local worker processes, or on a Dask
cluster.

A study (a sweep, the benchmark comparison, a tuning of gains) is cut into **chunks**: a
:class:`Chunk` is a picklable function and its arguments, returning the rows of a few runs. An
executor runs a list of chunks and hands each result to a callback as it finishes, in any
order, once per chunk:

- :class:`LocalExecutor` (``workers`` processes; the default, it needs nothing started): a
  ``concurrent.futures.ProcessPoolExecutor`` of forked processes, or this process for one
  worker. A worker that dies ends the run with :class:`WorkerDied` (the finished chunks are
  kept by :func:`run_chunks`' store).
- :class:`DaskExecutor` (``tcp://host:port``): the workers of a Dask ``distributed`` scheduler,
  on this machine or others. A worker that dies loses nothing: the scheduler gives its chunks to
  the others (a chunk whose workers died more than ``distributed.scheduler.allowed-failures``
  times, 3 by default, is a :class:`WorkerDied`; a lost scheduler a :class:`ClusterError`).
- :class:`PoolExecutor`: a ``multiprocessing.Pool`` the caller already has (``make demo``'s).

:func:`run_chunks` runs chunks on an executor, optionally with a :class:`ChunkStore` (one
Parquet file per finished chunk, :mod:`dpf_control.analysis.chunk_store`): chunks already in
the store are read back instead of run, so an interrupted study resumes where it stopped.

Interrupting a run (``KeyboardInterrupt``, what the tools make of SIGTERM too) stops the local
workers at once (they ignore Ctrl-C themselves: the parent stops them) or cancels the cluster's
queued chunks; chunks that had finished by then still reach the callback first.

No printing and no argv here.
"""

from __future__ import annotations

import itertools
import os
import re
import signal
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    from concurrent.futures import Future

    from dpf_control.analysis.chunk_store import ChunkStore

__all__ = [
    'MAX_LOCAL_WORKERS',
    'Chunk',
    'ClusterError',
    'DaskExecutor',
    'Executor',
    'LocalExecutor',
    'PoolExecutor',
    'WorkerDied',
    'check_address',
    'chunk_bounds',
    'make_executor',
    'run_chunks',
]

MAX_LOCAL_WORKERS = 64
"""Most local worker processes (more than the machine's cores only adds start-up time)."""
ADDRESS = re.compile(r'(tcp|tls)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(\d{1,5})')
"""A scheduler address, ``tcp://host:port`` (``tls://`` for a scheduler with TLS)."""
CONNECT_TIMEOUT = 10.0
"""Seconds to reach the scheduler."""
WORKERS_TIMEOUT = 60.0
"""Seconds to wait for the scheduler's first worker."""

OnResult = Callable[[int, Any], None]
"""``on_result(index, result)``: chunk ``index`` of the list given to ``run`` finished."""


class WorkerDied(RuntimeError):
    """A worker died and its chunks cannot be redone here; the run is incomplete."""


class ClusterError(RuntimeError):
    """The Dask scheduler cannot be reached, has no workers, or went away during the run."""


@dataclass(frozen=True)
class Chunk:
    """A unit of work: ``fn(*args)`` returns the rows of ``runs`` runs.

    ``fn`` must be importable by the workers (a module-level function of the package) and
    ``args`` picklable. ``key`` names the chunk (in a store, on a cluster's dashboard).
    """

    key: str
    fn: Callable[..., Any]
    args: tuple[Any, ...]
    runs: int = 1

    def __call__(self) -> Any:
        return self.fn(*self.args)


class Executor(Protocol):
    """Runs chunks; ``slots`` is how many it runs at once (for sizing the chunks)."""

    @property
    def slots(self) -> int: ...

    def run(self, chunks: Sequence[Chunk], on_result: OnResult) -> None: ...

    def close(self) -> None: ...


def check_address(address: str) -> str:
    """``address`` if it is ``tcp://host:port`` (or ``tls://``), else ``ValueError``."""
    match = ADDRESS.fullmatch(address)
    if match is None or not 0 < int(match.group(3)) < 65536:
        raise ValueError(f'expected a scheduler address tcp://HOST:PORT, got {address!r}')
    return address


def make_executor(scheduler: str | None = None, workers: int = 1) -> Executor:
    """A :class:`DaskExecutor` at ``scheduler``, else a :class:`LocalExecutor` of ``workers``."""
    if scheduler is not None:
        return DaskExecutor(scheduler)
    return LocalExecutor(workers)


# --- local processes ------------------------------------------------------------------------

_STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}
_DIED = 'a worker process died (killed, or out of memory?)'


def _init_worker() -> None:
    """Workers leave Ctrl-C to the parent (which terminates them) and die on SIGTERM.

    They start with both signals blocked (see :meth:`LocalExecutor._start`), so none arrives
    before this.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if hasattr(signal, 'pthread_sigmask'):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOP_SIGNALS)


def _call(chunk: Chunk) -> Any:
    return chunk()


class LocalExecutor:
    """``workers`` forked processes (``spawn`` where there is no fork), or this process.

    At most two chunks per worker are in flight, so stopping is quick and a dead worker loses
    few. The executor, unlike ``multiprocessing.Pool``, notices a worker that dies (the pool is
    broken: :class:`WorkerDied`) and holds no lock a dead worker could take with it, so stopping
    it cannot hang.
    """

    def __init__(self, workers: int = 1, *, poll: float = 0.5) -> None:
        if not 1 <= workers <= MAX_LOCAL_WORKERS:
            raise ValueError(f'workers must be in [1, {MAX_LOCAL_WORKERS}], got {workers}')
        self.workers = workers
        self.poll = poll
        self.pool: Any = None

    @property
    def slots(self) -> int:
        return self.workers

    def run(self, chunks: Sequence[Chunk], on_result: OnResult) -> None:
        if self.workers == 1 or len(chunks) <= 1:
            for index, chunk in enumerate(chunks):
                on_result(index, chunk())
            return
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        count = min(self.workers, len(chunks))
        todo = iter(enumerate(chunks))
        in_flight = self._start(count, list(itertools.islice(todo, 2 * count)))
        try:
            while in_flight:
                done, _ = wait(in_flight, timeout=self.poll,      # a timeout lets Ctrl-C in
                               return_when=FIRST_COMPLETED)
                for future in sorted(done, key=in_flight.__getitem__):
                    index = in_flight.pop(future)
                    try:
                        result = future.result()
                    except BrokenProcessPool:
                        raise WorkerDied(_DIED) from None
                    on_result(index, result)
                    for item in itertools.islice(todo, 1):
                        try:   # a worker may have died since the last result: a broken pool
                            in_flight[self.pool.submit(_call, item[1])] = item[0]
                        except BrokenProcessPool:
                            raise WorkerDied(_DIED) from None
        except BaseException:
            try:
                _hand_over_finished(in_flight, on_result)
            finally:
                self.stop()
            raise
        self.pool.shutdown(wait=True)
        self.pool = None

    def _start(self, workers: int, first: Sequence[tuple[int, Chunk]]) -> dict[Future[Any], int]:
        """The pool and the futures of the ``first`` chunks, submitted (which starts every
        worker) with SIGINT and SIGTERM held back.

        A Ctrl-C while the pool starts would otherwise interrupt its start (leaving workers
        nobody stops) or reach a worker before it ignores Ctrl-C. Held back, the signal is
        raised in the caller once the pool exists (``KeyboardInterrupt``), and the workers
        never see it.
        """
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        context = multiprocessing.get_context('fork' if os.name == 'posix' else 'spawn')
        posix = hasattr(signal, 'pthread_sigmask')
        held = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS) if posix else None
        try:
            self.pool = ProcessPoolExecutor(workers, mp_context=context,
                                            initializer=_init_worker)
            return {self.pool.submit(_call, chunk): index for index, chunk in first}
        finally:
            if held is not None:
                signal.pthread_sigmask(signal.SIG_SETMASK, held)

    def processes(self) -> list[Any]:
        """The worker processes of the running pool (none outside :meth:`run`)."""
        return list((getattr(self.pool, '_processes', None) or {}).values())

    def stop(self, timeout: float = 10.0) -> None:
        """Stop the pool now: queued chunks cancelled, the workers terminated (SIGTERM, which
        they die on; SIGKILL after ``timeout``), then joined."""
        pool, self.pool = self.pool, None
        if pool is None:
            return
        processes = list((getattr(pool, '_processes', None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.terminate()
        for process in processes:
            process.join(timeout)
            if process.is_alive():
                process.kill()
                process.join(timeout)
        pool.shutdown(wait=True)

    def close(self) -> None:
        self.stop()


def _hand_over_finished(in_flight: dict[Future[Any], int], on_result: OnResult) -> None:
    """Give ``on_result`` the chunks that finished but were not handed over yet (the run is
    being stopped: what finished is kept)."""
    for future, index in sorted(in_flight.items(), key=lambda item: item[1]):
        if future.done() and not future.cancelled() and future.exception() is None:
            on_result(index, future.result())


class PoolExecutor:
    """A ``multiprocessing.Pool`` owned by the caller (who starts and stops it)."""

    def __init__(self, pool: Any, slots: int | None = None) -> None:
        self.pool = pool
        self._slots = slots or int(getattr(pool, '_processes', 1) or 1)

    @property
    def slots(self) -> int:
        return self._slots

    def run(self, chunks: Sequence[Chunk], on_result: OnResult) -> None:
        for index, result in self.pool.imap_unordered(_indexed, enumerate(chunks)):
            on_result(index, result)

    def close(self) -> None:
        pass


def _indexed(item: tuple[int, Chunk]) -> tuple[int, Any]:
    return item[0], item[1]()


# --- a Dask cluster -------------------------------------------------------------------------

class DaskExecutor:
    """The workers of the Dask scheduler at ``address`` (``tcp://host:port``).

    Each chunk is one task (keyed ``<chunk key>-<run id>``); the scheduler balances them over
    its workers and redoes the chunks of a worker that dies on another one (beyond its
    ``allowed-failures``, 3 by default: :class:`WorkerDied`). A chunk that raises ends the run
    with its exception. The workers must run the same version of this package (``dask
    worker`` from the same environment).
    """

    def __init__(self, address: str, *, timeout: float = CONNECT_TIMEOUT,
                 workers_timeout: float = WORKERS_TIMEOUT) -> None:
        check_address(address)
        from distributed import Client

        self.address = address
        try:
            self.client = Client(address, timeout=timeout, set_as_default=False)
        except (OSError, TimeoutError) as err:
            raise ClusterError(f'cannot reach the Dask scheduler at {address}: '
                               f'{str(err).splitlines()[0] if str(err) else type(err).__name__}'
                               ) from None
        try:
            self.client.wait_for_workers(1, timeout=workers_timeout)
        except (OSError, TimeoutError):
            self.client.close()
            raise ClusterError(f'the Dask scheduler at {address} has no workers (none joined '
                               f'within {workers_timeout:g} s; start them with: dask worker '
                               f'{address})') from None

    @property
    def slots(self) -> int:
        """The worker threads the scheduler has now (at least 1)."""
        return max(1, sum(self.client.nthreads().values()))

    def run(self, chunks: Sequence[Chunk], on_result: OnResult) -> None:
        from distributed import as_completed
        from distributed.client import FutureCancelledError
        from distributed.scheduler import KilledWorker

        run_id = uuid.uuid4().hex[:8]
        futures = [self.client.submit(chunk.fn, *chunk.args, key=f'{chunk.key}-{run_id}',
                                      pure=False, retries=0) for chunk in chunks]
        index = {future.key: i for i, future in enumerate(futures)}
        delivered: set[int] = set()
        try:
            for future in as_completed(futures, loop=self.client.loop):
                i = index[future.key]
                try:
                    result = future.result()
                except KilledWorker as err:
                    raise WorkerDied(f'chunk {chunks[i].key} was lost with every worker that '
                                     f'ran it ({err})') from None
                except (FutureCancelledError, OSError) as err:
                    raise ClusterError(f'the Dask scheduler at {self.address} went away '
                                       f'({type(err).__name__})') from None
                if i not in delivered:
                    delivered.add(i)
                    on_result(i, result)
                future.release()
        except BaseException:
            try:
                for i, future in enumerate(futures):     # what finished is handed over
                    if i not in delivered and future.status == 'finished':
                        try:
                            result = future.result(timeout=5.0)
                        except Exception:    # a chunk that cannot be had is redone later
                            continue
                        delivered.add(i)
                        on_result(i, result)
            finally:
                self.client.cancel([f for f in futures if not f.done()], force=True)
            raise

    def close(self) -> None:
        self.client.close()


# --- running chunks with a store ------------------------------------------------------------

Progress = Callable[[int, int, int, int], None]
"""``progress(runs_done, runs_total, chunks_done, chunks_total)``, after each chunk."""


def run_chunks(executor: Executor, chunks: Sequence[Chunk], *,
               store: ChunkStore | None = None, progress: Progress | None = None) -> list[Any]:
    """The result of every chunk, in the order of ``chunks``.

    With ``store``, a chunk already in it is read back instead of run, and each result is
    written to it as it arrives (so what finished is on disk whatever happens next). A chunk
    handed over twice (an executor's retry) is taken once.
    """
    results: list[Any] = [None] * len(chunks)
    have = [False] * len(chunks)
    if store is not None:
        for i, chunk in enumerate(chunks):
            if store.has(chunk.key):
                results[i], have[i] = store.read(chunk.key), True
    todo = [i for i in range(len(chunks)) if not have[i]]
    runs_total = sum(c.runs for c in chunks)
    counts = [sum(chunks[i].runs for i in range(len(chunks)) if have[i]), len(chunks) - len(todo)]
    if progress is not None:
        progress(counts[0], runs_total, counts[1], len(chunks))

    def on_result(j: int, result: Any) -> None:
        i = todo[j]
        if have[i]:
            return
        if store is not None:
            store.write(chunks[i].key, result)
        results[i], have[i] = result, True
        counts[0] += chunks[i].runs
        counts[1] += 1
        if progress is not None:
            progress(counts[0], runs_total, counts[1], len(chunks))

    executor.run([chunks[i] for i in todo], on_result)
    missing = [chunks[i].key for i in range(len(chunks)) if not have[i]]
    if missing:
        raise WorkerDied(f'{len(missing)} chunk(s) never finished ({missing[0]}, ...)')
    return results


def chunk_bounds(count: int, size: int, slots: int = 1) -> list[tuple[int, int]]:
    """``[start, stop)`` of chunks of at most ``size`` items, smaller when there are fewer than
    two per slot (so that every slot is busy)."""
    if slots > 1:
        size = max(1, min(size, -(-count // slots)))
    return [(i, min(i + size, count)) for i in range(0, count, size)]
