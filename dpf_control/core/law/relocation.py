"""When a controller takes its path up afresh where the robot is (every mode alike).

The robot was moved under the controller (a simulator's ``~/reset`` or ``initialpose``, another
simulator, a restarted one) when base_link jumps by more than ``relocate_distance`` between two
steps or when time goes backwards; a mode switch asks for the same (trajectory tracking's
reference then starts at the robot's progress). :class:`RelocationWatch` tells each step
whether and why; the controller then re-acquires the path (``relocate``).

Two sources of odometry (two simulators on one topic, a replayed bag beside a live robot)
show as such jumps again and again: :class:`SourceWatch` counts them, and a controller given
joint states answers with zero torque while it says so.
"""

from __future__ import annotations

import math


class RelocationWatch:
    """The last position seen, and a reason waiting for the next step (a mode switch)."""

    __slots__ = ('_x', '_y', 'jumped', 'pending')

    def __init__(self) -> None:
        self._x = self._y = math.nan    # base_link at the last step (NaN: none yet)
        self.jumped = False
        """The last :meth:`due` saw the robot jump or time go back."""
        self.pending: str | None = None
        """A reason to re-acquire at the next step whatever the motion (a mode switch)."""

    def due(self, t: float, t_last: float | None, x_o: float, y_o: float,
            distance: float) -> str | None:
        """Why the path must be re-acquired at this step (``None``: it need not); ``t_last``
        is the time of the previous step (``None``: none since the path was taken up).
        Remembers ``(x_o, y_o)`` for the next step."""
        reason = self.pending
        jumped = False
        if t_last is not None and t < t_last:
            reason = f'time went back from {t_last:.6f} s to {t:.6f} s'
            jumped = True
        dx, dy = x_o - self._x, y_o - self._y      # NaN without a last position
        if dx * dx + dy * dy > distance * distance:
            reason = (f'the robot moved {math.hypot(dx, dy):.3f} m between two steps (more '
                      f'than relocate_distance {distance} m)')
            jumped = True
        self._x, self._y = x_o, y_o
        self.jumped = jumped
        return reason

    def anchor(self, x_o: float, y_o: float) -> None:
        """The path was taken up at ``(x_o, y_o)``: nothing pending, motion counted from here."""
        self._x, self._y = x_o, y_o
        self.pending = None


class SourceWatch:
    """Two sources of odometry: states that jump back and forth.

    A jump (:attr:`RelocationWatch.jumped`: base_link moved more than ``relocate_distance``,
    or time went back) ``JUMPS`` times within ``WINDOW`` steps means two sources; it lasts
    until ``QUIET`` steps in a row without a jump.
    """

    JUMPS = 3
    WINDOW = 20
    QUIET = 100

    __slots__ = ('_recent', '_since', 'conflict', 'episodes')

    def __init__(self) -> None:
        self._recent: list[int] = []     # step counts of the recent jumps
        self._since = 0                  # steps so far
        self.conflict = False
        """Two sources seen, and not yet quiet again."""
        self.episodes = 0
        """Times two sources were detected."""

    def update(self, jumped: bool) -> bool:
        """Take a step; returns :attr:`conflict`."""
        self._since += 1
        now = self._since
        if jumped:
            self._recent = [k for k in self._recent if now - k < self.WINDOW] + [now]
            if not self.conflict and len(self._recent) >= self.JUMPS:
                self.conflict = True
                self.episodes += 1
        elif self.conflict and (not self._recent or now - self._recent[-1] >= self.QUIET):
            self.conflict = False
            self._recent = []
        return self.conflict
