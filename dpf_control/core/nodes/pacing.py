"""Realtime mode's clock (pure, no ROS): the steps due by the wall clock, the torque held.

A realtime simulator runs ``real_time_factor / control_period`` steps per wall second
(:class:`Pacer`, anchored to the wall clock at its first tick); far behind (more than
:data:`MAX_CATCH_UP` steps: the machine cannot keep up) it drops the missed steps and anchors
anew. Each step holds the latest torque command (:class:`HeldCommand`); one older than
``command_timeout`` seconds of *simulated* time is replaced by zero.
"""

from __future__ import annotations

from typing import NamedTuple

MAX_CATCH_UP = 20
"""Most steps one realtime tick runs to catch up with the wall clock before re-anchoring."""


class Due(NamedTuple):
    """What a tick runs: ``steps`` steps; ``dropped`` steps behind were dropped (0: none)."""

    steps: int
    dropped: int = 0


class Pacer:
    """Steps due by the wall clock, from an anchor ``(wall time, step)``."""

    def __init__(self) -> None:
        self.anchor: tuple[float, int] | None = None

    def restart(self) -> None:
        """Anchor afresh at the next tick (activate)."""
        self.anchor = None

    def reanchor(self, now: float, step: int) -> None:
        self.anchor = (now, step)

    def due(self, now: float, step: int, period: float, factor: float) -> Due:
        """The steps to run at wall time ``now`` with the simulation at ``step``; the first
        tick has one step due (the anchor one period back)."""
        if self.anchor is None:
            self.reanchor(now - period / factor, step)
            return Due(1)
        wall, first = self.anchor
        count = first + int((now - wall) * factor / period) - step
        if count > MAX_CATCH_UP:
            self.reanchor(now, step + 1)
            return Due(1, count)
        return Due(max(count, 0))


class HeldCommand:
    """The latest torque command and when (simulated time) it came."""

    def __init__(self) -> None:
        self.command: tuple[float, float] | None = None
        self.time = 0.0
        self.timed_out = False
        """Zero torque is applied for want of a fresh command."""

    def hold(self, tau: tuple[float, float], sim_time: float) -> bool:
        """A new command; returns whether commands resumed after a timeout."""
        self.command, self.time = tau, sim_time
        resumed, self.timed_out = self.timed_out, False
        return resumed

    def torque(self, sim_time: float, timeout: float) -> tuple[tuple[float, float], bool]:
        """The torque to apply now, and whether the command timed out just now."""
        if self.command is None:
            return (0.0, 0.0), False
        if sim_time - self.time > timeout:
            now = not self.timed_out
            self.timed_out = True
            return (0.0, 0.0), now
        return self.command, False


def timeout_warning(timeout: float) -> str:
    """The warning when the held command times out (once until fresh commands arrive)."""
    return (f'last torque command is older than command_timeout {timeout} s: applying zero '
            'torque until fresh commands arrive')
