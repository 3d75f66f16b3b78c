"""Work too slow for an executor callback, done in a thread (pure, no ROS).

:class:`LatestWorker` runs one function on the latest item submitted, in a daemon thread; the
node hands it the item from a callback and takes the results from a timer on its executor's
thread. :func:`without_gc` pauses the cyclic garbage collector around such work.
"""

from __future__ import annotations

import gc
import threading
from collections.abc import Callable
from typing import Any


def without_gc(work: Callable[[Any], Any]) -> Callable[[Any], Any]:
    """``work`` with Python's cyclic garbage collector paused: building a large path allocates
    hundreds of thousands of objects, which would run several full collections, each holding
    the GIL (and so the thread that answers odometry) for long."""
    def run(item: Any) -> Any:
        enabled = gc.isenabled()
        gc.disable()
        try:
            return work(item)
        finally:
            if enabled:
                gc.enable()
    return run


class LatestWorker:
    """Runs ``work(item)`` in a daemon thread, for the latest item submitted.

    For work too slow for an executor callback (a large path): the callback calls
    :meth:`submit` and returns at once; a timer callback calls :meth:`results` and gets
    ``(item, result, error)`` for each finished item, on the executor's thread (publishing or
    logging there, not from the worker). An item submitted while another waits replaces it
    (the one being worked on is finished). Exceptions of ``work`` come back as ``error`` (the
    worker goes on). :attr:`work` may be replaced (to observe or slow the work in a test).
    """

    def __init__(self, work: Callable[[Any], Any], name: str = 'worker') -> None:
        self.work = work
        self._cond = threading.Condition()
        self._next: Any = None
        self._waiting = False
        self._done: list[tuple[Any, Any, BaseException | None]] = []
        self._stopped = False
        self._busy = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def submit(self, item: Any) -> None:
        with self._cond:
            self._next, self._waiting = item, True
            self._cond.notify()

    @property
    def unclaimed(self) -> bool:
        """Results wait to be taken by :meth:`results`."""
        with self._cond:
            return bool(self._done)

    @property
    def busy(self) -> bool:
        """An item waits or is being worked on."""
        with self._cond:
            return self._busy or self._waiting

    def results(self) -> list[tuple[Any, Any, BaseException | None]]:
        """The finished items since the last call: ``(item, result, error)``."""
        with self._cond:
            done, self._done = self._done, []
        return done

    def stop(self, timeout: float = 1.0) -> None:
        with self._cond:
            self._stopped = True
            self._next, self._waiting = None, False
            self._cond.notify()
        self._thread.join(timeout)

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._waiting and not self._stopped:
                    self._cond.wait()
                if self._stopped:
                    return
                item, self._next, self._waiting = self._next, None, False
                self._busy = True
            result, error = None, None
            try:
                result = self.work(item)
            except Exception as err:  # handed back to the executor's thread
                error = err
            with self._cond:
                self._busy = False
                self._done.append((item, result, error))
