"""Benchmarks of the package (``make bench`` = ``python -m bench``): one table, ``out/bench.json``.

A benchmark is a function with no arguments returning a list of :class:`Row`; a module adds its
functions to :data:`BENCHMARKS` of :mod:`bench.__main__` (``bench.core`` has the simulator and
controller cores; ROS closed loop, recorder, replay and demo benchmarks can be added the same
way). Each benchmark should take a few seconds: the machine is shared, so measure a few
repetitions and report the median.

Row format (also the JSON, one object per row)::

    name      str    dotted, "<module>.<what>", e.g. "core.batch_plant.n10000"
    value     float  the measurement
    unit      str    "us", "steps/s", "robot-steps/s", "runs/s", "s", ...
    baseline  float  the same quantity for a reference measured in the same run, or null
    ratio     float  value / baseline, or null
    target    str    the requirement in words, e.g. "ratio <= 2", ">= 1e7", or ""
    pass      bool   whether the target is met (null when there is none)
    note      str    anything a reader needs (sizes, repetitions, where time goes)
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = ['Benchmark', 'Row', 'per_call', 'percentile']


@dataclass(frozen=True)
class Row:
    """One line of the benchmark table (see the module docstring)."""

    name: str
    value: float
    unit: str
    baseline: float | None = None
    target: str = ''
    passed: bool | None = None
    note: str = ''

    @property
    def ratio(self) -> float | None:
        if self.baseline is None or self.baseline == 0.0:
            return None
        return self.value / self.baseline

    def to_json(self) -> dict[str, Any]:
        def number(x: float | None) -> float | None:
            return None if x is None or not math.isfinite(x) else float(x)

        return {'name': self.name, 'value': number(self.value), 'unit': self.unit,
                'baseline': number(self.baseline), 'ratio': number(self.ratio),
                'target': self.target, 'pass': self.passed, 'note': self.note}


Benchmark = Callable[[], list[Row]]


def per_call(fn: Callable[[], object], number: int, repeats: int = 5) -> list[float]:
    """Seconds per call of ``fn``: ``repeats`` timings of ``number`` calls each."""
    out = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(number):
            fn()
        out.append((time.perf_counter() - start) / number)
    return out


def percentile(values: list[float], q: float) -> float:
    """The ``q``-th percentile (0-100) by linear interpolation of the sorted values."""
    data = sorted(values)
    if not data:
        return math.nan
    pos = (len(data) - 1) * q / 100.0
    lo = math.floor(pos)
    hi = min(lo + 1, len(data) - 1)
    return data[lo] + (data[hi] - data[lo]) * (pos - lo)
