"""A wall-time throttle for repeated log messages, shared by the nodes (pure, no ROS).

A problem that repeats at the control rate (a malformed command, odometry with NaN) is logged
at most once per ``period`` wall seconds per kind, whatever the node's clock (simulated time
may stand still or run fast).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable


class Throttle:
    """``ready(key)`` is true at most once per ``period`` seconds of ``clock`` for each key."""

    def __init__(self, period: float, clock: Callable[[], float] = time.monotonic) -> None:
        self.period = period
        self._clock = clock
        self._last: dict[str, float] = {}

    def ready(self, key: str, period: float | None = None) -> bool:
        """Whether a message of kind ``key`` may go out now (then counted as the last one);
        ``period`` for this kind instead of the throttle's."""
        now = self._clock()
        if now - self._last.get(key, -math.inf) < (self.period if period is None else period):
            return False
        self._last[key] = now
        return True
