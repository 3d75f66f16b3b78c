"""The controller node's odometry answer protocol (pure, no ROS: the node converts messages).

*Every odometry message gets exactly one answer* once a path has arrived (README, "The lockstep
protocol"); :meth:`OdometryAnswerer.answer` decides which:

- a copy of the state answered last (same stamp, same pose and twist: a lockstep simulator's
  re-send) gets the same torques again, without a control step;
- a stamp that does not advance while the state changes (a stuck clock) is answered with a
  control step each time and counted (:attr:`Counts.repeated_stamps`); time then stands still
  for the law;
- a state with NaN/inf (or no orientation: ``yaw`` NaN) gets zero torque and no step
  (:attr:`Counts.invalid_odometry`);
- anything else a control step. The first step after an inactive spell re-acquires the path
  where the robot is (the time in between was not controlled: the law's filters restart).

A new path (:meth:`OdometryAnswerer.offer_path`) is swapped in at the next odometry, once the
speed plan made for it fits the configuration in use; until then odometry is answered on the
path and plan in use. A new configuration (:meth:`OdometryAnswerer.reconfigure`) keeps the plan
in use until the one it needs arrives (:meth:`OdometryAnswerer.offer_plan`); a mode of another
class is a new controller that takes the path over the same way, the old one answering until
then. :meth:`OdometryAnswerer.plan_needed` says which plan to make (the node makes it in its
worker): nothing here plans.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from typing import Any, NamedTuple

from dpf_control.core.law.controller import (
    ControllerConfig,
    ControlOutput,
    PlanKey,
    PreparedPlan,
    plan_key,
)
from dpf_control.core.law.traction import Wheels
from dpf_control.core.modes import PathController, controller_class, reconfigure
from dpf_control.core.paths.path import GeometricPath

RESUME_REASON = 'active again after a deactivate'
"""Why the path is re-acquired at the first step after an inactive spell."""


def repeated_stamp_warning(sec: int, nanosec: int, count: int) -> str:
    """The warning about a stamp that did not advance (``count`` so far)."""
    return (f'odometry stamp {sec}.{nanosec:09d} repeated with a different state ({count} so '
            'far): stamps must increase; each message is answered as a new state (trajectory '
            "tracking's reference does not advance while time stands still)")


class Kind(IntEnum):
    """What an odometry message is answered with."""

    NONE = 0
    """No answer: no path yet."""
    STEP = 1
    """The torques of a control step."""
    REPEAT = 2
    """The torques of the state answered last, again (its re-send)."""
    ZERO = 3
    """Zero torque: a state with NaN/inf, refused."""


class Answer(NamedTuple):
    """The answer to one odometry message, and what the node logs and counts of it."""

    kind: Kind
    tau_r: float = 0.0
    tau_l: float = 0.0
    output: ControlOutput | None = None
    """The control step (``STEP`` only)."""
    new_state: bool = True
    """A new stamp (not a re-send of the state before)."""
    repeated_stamp: bool = False
    """The stamp of the state before with another state (a stuck clock)."""
    notes: tuple[str, ...] = ()
    """Why the path was re-acquired where the robot is, if it was (info logs)."""


@dataclass
class Counts:
    """What the answers so far were (kept across configurations by the node)."""

    steps: int = 0
    """Control steps taken."""
    repeated_stamps: int = 0
    """States whose stamp did not advance although the state changed."""
    invalid_odometry: int = 0
    """States with NaN/inf (or no orientation), answered with zero torque."""


class PendingPath(NamedTuple):
    """A path waiting to be swapped in, with the plan made for it (``None``: none yet)."""

    path: GeometricPath
    plan: PreparedPlan | None
    takeover: bool = False
    """The path in use, handed to the controller of a new mode (not a new path)."""


class OdometryAnswerer:
    """Answers odometry with ``controller`` (module docstring)."""

    def __init__(self, controller: PathController, counts: Counts | None = None) -> None:
        self.controller = controller
        self.counts = counts or Counts()
        self.pending: PendingPath | None = None
        self.successor: PathController | None = None
        """The controller of a new mode, waiting for its plan (the pending path)."""
        self.resume = False
        """The next step follows an inactive spell: re-acquire first."""
        self._stamp: tuple[int, int] | None = None   # of the state answered last
        self._state: Any = None
        self._answer = (0.0, 0.0)
        self._requested: PlanKey | None = None    # the plan last asked for

    @property
    def has_path(self) -> bool:
        """A path is in use or waiting to be swapped in."""
        return self.controller.path is not None or self.pending is not None

    def forget_state(self) -> None:
        """No state answered yet (after an activate: the next one is new)."""
        self._stamp = self._state = None

    # --- paths and plans -----------------------------------------------------------------------
    def offer_path(self, path: GeometricPath, plan: PreparedPlan | None) -> None:
        """A new path, to be swapped in at the next odometry once its plan fits."""
        self.pending = PendingPath(path, plan)

    def _ready(self, pending: PendingPath) -> bool:
        key = plan_key(pending.path, (self.successor or self.controller).config)
        return key is None or (pending.plan is not None and pending.plan.key == key)

    def offer_plan(self, prepared: PreparedPlan) -> bool:
        """A plan made elsewhere: for the pending path, or for the path in use (taken if it
        fits the configuration in use). Returns whether it was of use."""
        pending = self.pending
        if pending is not None and prepared.key.path is pending.path:
            self.pending = pending._replace(plan=prepared)
            return self._ready(self.pending)
        return self.controller.use_plan(prepared)

    def plan_needed(self) -> tuple[GeometricPath, ControllerConfig] | None:
        """The path and configuration whose plan is missing (the pending path's first), or
        ``None``."""
        ctl, pending = self.controller, self.pending
        if pending is not None:
            target = self.successor or ctl
            return None if self._ready(pending) else (pending.path, target.config)
        if ctl.plan_stale:
            assert ctl.path is not None
            return ctl.path, ctl.config
        return None

    def plan_request(self) -> tuple[GeometricPath, ControllerConfig] | None:
        """:meth:`plan_needed`, unless it was asked for already (then ``None``)."""
        need = self.plan_needed()
        key = None if need is None else plan_key(*need)
        if key == self._requested:
            return None
        self._requested = key
        return need

    def plan_failed(self, path: GeometricPath) -> bool:
        """The plan for ``path`` could not be made: the pending path is dropped if it is
        ``path`` (returns whether), the plan in use kept otherwise (not asked for again until
        the settings change)."""
        if self.pending is not None and self.pending.path is path:
            self.pending = self.successor = None   # (a new mode without its plan: not taken)
            self._requested = None
            return True
        return False

    def reconfigure(self, config: ControllerConfig) -> None:
        """A new configuration; the plan in use is kept until the new one is offered. A mode
        of another class is a successor that takes the path over once its plan is offered
        (at once without one), the controller in use answering until then."""
        ctl = self.controller
        if type(ctl) is controller_class(config):
            self.successor = None
            if self.pending is not None and self.pending.takeover:
                self.pending = None
            ctl.configure(config, replan=False)
            return
        self.successor = reconfigure(self.successor or ctl, config, replan=False)
        if self.successor.path is None and self.pending is None and ctl.path is not None:
            self.pending = PendingPath(ctl.path, None, takeover=True)

    # --- the answer ----------------------------------------------------------------------------
    def answer(self, sec: int, nanosec: int, x: float, y: float, yaw: float, v: float,
               w: float, desired_speed: float, state: Any, wheels: Wheels | None = None
               ) -> Answer:
        """The answer to the state stamped ``(sec, nanosec)`` with base_link pose
        ``(x, y, yaw)``, speed ``v`` and yaw rate ``w``; ``state`` is everything the message
        says of it (a copy of the state answered last is recognised by it); ``wheels``: the
        joint states of that state, if any (the controller's protections)."""
        ctl = self.controller
        stamp = (sec, nanosec)
        same_stamp = stamp == self._stamp
        finite = all(map(math.isfinite, (x, y, yaw, v, w)))
        repeated = False
        pending = self.pending
        if pending is not None and finite and self._ready(pending):
            if self.successor is not None:
                self.controller = ctl = self.successor
                self.successor = None
            ctl.set_path(pending.path, x, y, yaw, plan=pending.plan)
            self.pending = None
        elif same_stamp:
            if state == self._state:
                # the same state again (a lockstep simulator re-sends it when our answer did
                # not reach it): the same answer; the simulator applies one per state
                return Answer(Kind.REPEAT, *self._answer, new_state=False)
            self.counts.repeated_stamps += 1
            repeated = True
        if ctl.path is None:
            return Answer(Kind.NONE, new_state=not same_stamp, repeated_stamp=repeated)
        if not finite:
            self.counts.invalid_odometry += 1
            self._stamp = self._state = None
            return Answer(Kind.ZERO, new_state=not same_stamp, repeated_stamp=repeated)
        notes: tuple[str, ...] = ()
        if self.resume:
            self.resume = False
            ctl.relocate(x, y, yaw, RESUME_REASON)
            notes = (f'path re-acquired where the robot is: {RESUME_REASON}',)
        relocations = ctl.relocations
        out = ctl.step(sec + 1e-9 * nanosec, x, y, yaw, v, w, desired_speed, wheels=wheels)
        if ctl.relocations != relocations:
            notes += (f'path re-acquired at segment {out.segment} where the robot is: '
                      f'{ctl.relocation_reason}',)
        self._stamp, self._state = stamp, state
        self._answer = (out.tau_r, out.tau_l)
        self.counts.steps += 1
        return Answer(Kind.STEP, out.tau_r, out.tau_l, out, not same_stamp, repeated, notes)
