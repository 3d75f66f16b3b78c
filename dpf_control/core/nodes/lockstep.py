"""Which torque command advances the simulation (pure, no ROS: the node logs the rulings).

*One chain, whatever restarts or joins* (README, "The lockstep protocol"): a command stamped
with the state it answers advances a lockstep simulation only if it answers the current state
and is the first to do so; a second answer, a late one (to a state answered already, or
replaced by a reset) and one to a state not yet published are ignored. Answers from two
senders to one state mean two controllers, in either mode (realtime applies every command, as
it holds the latest). Unstamped commands are not ruled on: they apply to the current state.
"""

from __future__ import annotations

from typing import NamedTuple

ANSWERS_KEPT = 64
"""How many recent states' first answers are remembered to detect a second controller."""


class Ruling(NamedTuple):
    """Whether a command is applied, and what to log about it (``''``: nothing)."""

    apply: bool
    conflict: str = ''
    """Two controllers answer the same state (an error)."""
    ignored: str = ''
    """Why a lockstep command is not applied (a warning)."""


_APPLY = Ruling(True)


class LockstepArbiter:
    """Rules on stamped commands (module docstring); ``lockstep`` false: realtime."""

    def __init__(self, lockstep: bool, kept: int = ANSWERS_KEPT) -> None:
        self.lockstep = lockstep
        self.kept = kept
        self.ignored = 0
        """Lockstep commands not applied."""
        self.conflicts = 0
        """Commands answering a state that another sender answered first."""
        self._first: dict[int, str | None] = {}   # stamp (ns) -> sender of its first answer

    def rule(self, stamp_ns: int, sender: str | None, current_ns: int) -> Ruling:
        """The ruling on a command stamped ``stamp_ns`` by ``sender`` (``None``: unnamed)
        while the current state is stamped ``current_ns``."""
        answered = stamp_ns in self._first
        first = self._first.get(stamp_ns)
        conflict = ''
        if not answered and stamp_ns <= current_ns:      # (never a state still to come)
            self._first[stamp_ns] = sender
            if len(self._first) > self.kept:
                del self._first[next(iter(self._first))]
        elif sender is not None and first is not None and sender != first:
            self.conflicts += 1
            applied = ('only the first answer to each state is applied' if self.lockstep
                       else 'the latest command is held')
            conflict = (f'two controllers answer the same states ({first} and {sender}, at '
                        f't = {stamp_ns * 1e-9:.6f} s; {self.conflicts} such commands so far): '
                        f'{applied}; stop one of them')
        if not self.lockstep or (stamp_ns == current_ns and not answered):
            return Ruling(True, conflict) if conflict else _APPLY
        self.ignored += 1
        why = 'answered already' if stamp_ns <= current_ns else 'not sent yet'
        return Ruling(False, conflict, f'ignored a command for the state at t = '
                                       f'{stamp_ns * 1e-9:.6f} s ({why}; waiting for t = '
                                       f'{current_ns * 1e-9:.6f} s; {self.ignored} ignored so '
                                       'far)')
