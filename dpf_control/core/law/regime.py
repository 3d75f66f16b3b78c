"""What a controller does in a step: one :class:`Regime`, its number the ``~/state`` wire code.

Every mode reports its step's regime with one of these (``ControlOutput.regime``); the batch
controller's per-robot codes (``BatchOutput.regime``) are the same numbers, and so are the
``regime`` field of the controller node's ``~/state`` (README, "``~/state``: numbers with
names"; :data:`dpf_control.bags.controller_state.REGIMES` lists the names in code order, and
bags recorded so far keep their meaning: the codes never change, new regimes take new ones).
"""

from __future__ import annotations

from enum import IntEnum


class Regime(IntEnum):
    """The regime of a control step; the value is its wire code."""

    FOLLOW = 0
    """Path following, Type IV (the paper's law, eqs. 27-33)."""
    ALIGN = 1
    """Path following far off the path's direction: heading and speed decoupled, turning
    towards the approach direction (the fallback away from Type IV's singular set)."""
    TRACKING = 2
    """Trajectory tracking, Type I (eqs. 18-23)."""
    IDLE = 3
    """No path yet: zero torque."""
    SINGULAR = 4
    """The decoupling matrix was singular (unreachable by design): zero torque."""
    INVALID = 5
    """A non-finite input: zero torque, no step taken."""
    FINISHED = 6
    """A velocity peer at rest at the end of the path: zero command."""
    GOAL = 7
    """Regulated Pure Pursuit at the goal: the final rotation to the end heading."""
    ROTATE = 8
    """Regulated Pure Pursuit turning in place towards its carrot."""
    PURSUIT = 9
    """Regulated Pure Pursuit driving to its carrot."""
    STANLEY = 10
    """The Stanley law steering its front point."""
    MPPI = 11
    """MPPI driving its optimised command."""
    BRAKE = 12
    """A runaway from the path it had converged to: braking to rest, the law restarted from
    the model, the path re-acquired at rest (the motion envelope)."""

    @property
    def label(self) -> str:
        """The name on the wire and in logs (``follow``, ``align``, ...)."""
        return self.name.lower()

    @classmethod
    def from_label(cls, label: str) -> Regime:
        """The regime named ``label`` (``ValueError`` for an unknown one)."""
        try:
            return cls[label.upper()]
        except KeyError:
            raise ValueError(f'unknown regime {label!r}; known: {", ".join(LABELS)}') from None


LABELS: tuple[str, ...] = tuple(r.label for r in Regime)
"""The regimes' names in code order (the ``~/state`` code table)."""
