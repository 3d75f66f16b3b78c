"""When a controller takes its path up afresh where the robot is (every mode alike).

The robot was moved under the controller (a simulator's ``~/reset`` or ``initialpose``, another
simulator, a restarted one) when base_link jumps by more than ``relocate_distance`` between two
steps or when time goes backwards; a mode switch asks for the same (trajectory tracking's
reference then starts at the robot's progress). :class:`RelocationWatch` tells each step
whether and why; the controller then re-acquires the path (``relocate``).
"""

from __future__ import annotations

import math


class RelocationWatch:
    """The last position seen, and a reason waiting for the next step (a mode switch)."""

    __slots__ = ('_x', '_y', 'pending')

    def __init__(self) -> None:
        self._x = self._y = math.nan    # base_link at the last step (NaN: none yet)
        self.pending: str | None = None
        """A reason to re-acquire at the next step whatever the motion (a mode switch)."""

    def due(self, t: float, t_last: float | None, x_o: float, y_o: float,
            distance: float) -> str | None:
        """Why the path must be re-acquired at this step (``None``: it need not); ``t_last``
        is the time of the previous step (``None``: none since the path was taken up).
        Remembers ``(x_o, y_o)`` for the next step."""
        reason = self.pending
        if t_last is not None and t < t_last:
            reason = f'time went back from {t_last:.6f} s to {t:.6f} s'
        dx, dy = x_o - self._x, y_o - self._y      # NaN without a last position
        if dx * dx + dy * dy > distance * distance:
            reason = (f'the robot moved {math.hypot(dx, dy):.3f} m between two steps (more '
                      f'than relocate_distance {distance} m)')
        self._x, self._y = x_o, y_o
        return reason

    def anchor(self, x_o: float, y_o: float) -> None:
        """The path was taken up at ``(x_o, y_o)``: nothing pending, motion counted from here."""
        self._x, self._y = x_o, y_o
        self.pending = None
