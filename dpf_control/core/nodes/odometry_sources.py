"""Two sources of odometry on the controller's ``odom`` (pure, no ROS).

One simulator (or one robot's odometry) publishes states whose stamps never go back (a reset or
an ``initialpose`` takes the next stamp) from one writer, whose publication sequence numbers
rise. Two sources on one topic (a second simulator, a bag played into a running loop, a bridge
that merges two robots) show as states that jump back and forth: stamps older than the one
before, or sequence numbers that fall (two writers' counters interleave; the controller's input
watcher sees them, :mod:`dpf_control.ros.input_watch`). One such event can be a restart (a new
simulator, a bag played from its start: its stamps and its counter start again, one event of
each kind); :class:`SourceWatch` declares two sources at ``events`` events of one kind within
``window`` wall seconds, and one source again after ``clear_after`` wall seconds without
any. Meanwhile the controller answers every state with zero torque and
reports ERROR (README, "``dpf_controller``").
"""

from __future__ import annotations

import math
from collections import deque

EVENTS = 2
"""Back-and-forth events within :data:`WINDOW` that make two sources."""
WINDOW = 1.0
"""Wall seconds over which :data:`EVENTS` are counted."""
CLEAR_AFTER = 1.0
"""Wall seconds without an event after which one source remains."""


class SourceWatch:
    """Whether ``odom`` has more than one source, from stamps and sequence numbers."""

    def __init__(self, events: int = EVENTS, window: float = WINDOW,
                 clear_after: float = CLEAR_AFTER) -> None:
        if events < 1 or not window > 0.0 or not clear_after > 0.0:
            raise ValueError('events must be >= 1, window and clear_after > 0')
        self.events, self.window, self.clear_after = events, window, clear_after
        self._last_stamp = -1
        self._last_sequence = -1
        self._times: dict[str, deque[float]] = {'stamp': deque(), 'sequence': deque()}
        self._last_event = -math.inf
        self.conflict = False
        """Two sources now: answer with zero torque, report ERROR."""
        self.since = math.nan
        """Wall time the conflict began (NaN: none)."""
        self.total = 0
        """Back-and-forth events so far."""
        self.last_reason = ''
        self._announced = False

    def stamp(self, stamp_ns: int, now: float) -> bool:
        """A state stamped ``stamp_ns`` arrived at wall time ``now``; returns :attr:`conflict`.
        An equal stamp is a re-send (lockstep), not an event; after a jump back the stamps
        count from the new one (a restarted source is one event)."""
        if stamp_ns < self._last_stamp:
            self._event('stamp', now, f'a state stamped {stamp_ns * 1e-9:.9g} s after one '
                                      f'stamped {self._last_stamp * 1e-9:.9g} s')
        self._last_stamp = stamp_ns
        return self.update(now)

    def sequence(self, number: int, now: float) -> bool:
        """A message with publication sequence number ``number`` (one writer's counter) was
        taken at ``now``; returns :attr:`conflict`."""
        if number <= self._last_sequence:
            self._event('sequence', now, f'publication sequence number {number} after '
                             f'{self._last_sequence}')
        self._last_sequence = number
        return self.update(now)

    def _event(self, kind: str, now: float, reason: str) -> None:
        self.total += 1
        self._times[kind].append(now)
        self._last_event = now
        self.last_reason = reason

    def update(self, now: float) -> bool:
        """:attr:`conflict` at ``now`` (declared or cleared as the module docstring says)."""
        for times in self._times.values():
            while times and now - times[0] > self.window:
                times.popleft()
        if not self.conflict and max(map(len, self._times.values())) >= self.events:
            self.conflict, self.since = True, now
        elif self.conflict and now - self._last_event >= self.clear_after:
            self.conflict, self.since = False, math.nan
            self._announced = False
            for times in self._times.values():
                times.clear()
        return self.conflict

    def announce(self) -> bool:
        """True once per conflict, the first time it is asked during it (log it, report)."""
        if not self.conflict or self._announced:
            return False
        self._announced = True
        return True

    def message(self) -> str:
        """The ERROR's text."""
        return ('two sources of odometry (states jump back and forth: '
                f'{self.last_reason}): zero torque until one remains')
