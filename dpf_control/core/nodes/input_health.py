"""The health of a node's inputs: silenced readers and undecodable messages (pure, no ROS).

*A silenced reader.* Fast DDS drops, at reception, a message whose serialized payload is empty
(0 bytes: a DATA submessage with no payload is "invalid" to its message receiver), so a
*reliable* reader in another process never acknowledges that sequence number and holds
everything the writer sends after it: a writer that then goes quiet (a speed or a pose set once)
is silenced for good, one that keeps publishing is heard again seconds later, in a burst that
loses what exceeds the reader's depth (README, "Known middleware limits"). A best-effort reader
is not held. So each reliable input has a best-effort watcher, and :class:`StallWatch` compares
the two: messages the watcher takes that the reliable reader has not delivered for ``grace``
seconds mean the reader is stalled; the node then recreates it and takes the watcher's latest
message.

*What the nodes report* (:class:`InputProblems`, merged into their ``/diagnostics`` status by
:func:`merge`): WARN for a stalled reader, for undecodable messages refused on a topic and for
messages refused for what they say (an ``initialpose`` beyond the path limits,
:mod:`.plausibility`); ERROR for the problems a node declares so (two sources of odometry,
:mod:`.odometry_sources`).
"""

from __future__ import annotations

from collections import Counter, deque
from dataclasses import dataclass, field

OK, WARN, ERROR = 0, 1, 2
"""Levels, as ``diagnostic_msgs/DiagnosticStatus`` numbers them."""

STALL_GRACE = 0.5
"""Wall seconds a message the watcher took may stay undelivered by the reliable reader before
the reader counts as stalled (discovery of a recreated reader takes ~0.1-0.2 s here)."""
RECENT = 32
"""Messages the reliable reader delivered that are remembered, to recognise them when the
watcher takes them too."""


class StallWatch:
    """One input: its reliable reader's deliveries against its best-effort watcher's.

    :meth:`delivered` for each message the reliable reader delivers, :meth:`watched` for each
    the watcher takes, :meth:`stalled` periodically: the watcher's latest message when the
    reader has delivered nothing for ``grace`` seconds since the watcher took a message the
    reader had not delivered (then the watch starts anew), else ``None``.

    Limits: messages are told apart by their bytes (the message info of these wheels names no
    publisher), so while a second publisher's messages keep arriving on the reliable reader, a
    silenced one is not seen.
    """

    def __init__(self, grace: float = STALL_GRACE, recent: int = RECENT) -> None:
        if not grace > 0.0:
            raise ValueError(f'grace must be > 0, got {grace}')
        self.grace = grace
        self._recent: deque[bytes] = deque(maxlen=recent)
        self._pending_since: float | None = None
        self._latest: bytes | None = None
        self.stalls = 0
        """Stalls found so far."""

    def delivered(self, data: bytes) -> None:
        """The reliable reader delivered ``data``: it is alive."""
        self._recent.append(data)
        self._pending_since = None
        self._latest = None

    def watched(self, data: bytes, now: float) -> None:
        """The watcher took ``data`` at wall time ``now``."""
        if data in self._recent:
            return
        if self._pending_since is None:
            self._pending_since = now
        self._latest = data

    def stalled(self, now: float) -> bytes | None:
        """The watcher's latest message if the reader is stalled at ``now``, else ``None``."""
        since = self._pending_since
        if since is None or now - since < self.grace:
            return None
        latest = self._latest
        self._pending_since = None
        self._latest = None
        self._recent.clear()
        self.stalls += 1
        return latest


@dataclass
class InputProblems:
    """What went wrong with the inputs since the last report (:meth:`clear`)."""

    undecodable: Counter[str] = field(default_factory=Counter)
    """Messages refused as undecodable, by topic."""
    stalled: Counter[str] = field(default_factory=Counter)
    """Stalled reliable readers recreated, by topic."""
    errors: list[str] = field(default_factory=list)
    """ERROR conditions the node found (each a message)."""
    refusals: Counter[str] = field(default_factory=Counter)
    """Messages decoded but refused (WARN), by what was wrong."""
    stalls_total: int = 0
    undecodable_total: int = 0

    def refused(self, topic: str) -> None:
        """A message on ``topic`` could not be decoded and was refused."""
        self.undecodable[topic] += 1
        self.undecodable_total += 1

    def stall(self, topic: str) -> None:
        """The reliable reader of ``topic`` was found stalled (and recreated)."""
        self.stalled[topic] += 1
        self.stalls_total += 1

    def clear(self) -> None:
        """A report was made: the window starts anew (the totals stay)."""
        self.undecodable.clear()
        self.stalled.clear()
        self.errors.clear()
        self.refusals.clear()

    def warnings(self) -> list[str]:
        """The WARN messages of the window, one per topic and kind."""
        out = [f'{n} undecodable message{"s" * (n > 1)} on {topic} refused'
               for topic, n in sorted(self.undecodable.items())]
        out += [f'{topic}: a publisher was silenced by the middleware (its messages stopped '
                'arriving after a bad one); subscription recreated, its latest message taken'
                for topic in sorted(self.stalled)]
        out += [reason if n == 1 else f'{reason} ({n} times)'
                for reason, n in self.refusals.items()]
        return out

    def values(self) -> dict[str, str]:
        return {'input_stalls_total': str(self.stalls_total),
                'undecodable_inputs_total': str(self.undecodable_total)}


def merge(level: int, message: str, values: dict[str, str], problems: InputProblems
          ) -> tuple[int, str, dict[str, str]]:
    """A report (``level``, ``message``, ``values``) with the input problems added: the level
    is the worst of both; the message lists the problems, errors first (an OK message, which
    says what the node does, gives way to them)."""
    warnings = problems.warnings()
    extra = ERROR if problems.errors else WARN if warnings else OK
    own = [message] if level > OK and message else []
    if extra == OK:
        return level, message, {**values, **problems.values()}
    parts = [*problems.errors, *own, *warnings]
    return max(level, extra), '; '.join(parts), {**values, **problems.values()}
