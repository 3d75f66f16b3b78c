"""The controller node's slow work, off the thread that answers odometry (pure, no ROS).

Two :class:`~dpf_control.core.nodes.worker.LatestWorker` threads: one prepares each new path
(the node's function: decode, :class:`~dpf_control.core.nodes.path_intake.PathIntake`, draw),
the other makes the speed plans a new configuration needs
(:func:`~dpf_control.core.law.controller.prepare_plan`). :meth:`Preparation.take`, called on
the node's executor thread, hands what they finished to the
:class:`~dpf_control.core.nodes.answerer.OdometryAnswerer` (which swaps it in at the next
odometry) and asks for the next plan it misses.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

from dpf_control.core.law.controller import prepare_plan
from dpf_control.core.nodes.answerer import OdometryAnswerer
from dpf_control.core.nodes.path_intake import PreparedPath
from dpf_control.core.nodes.worker import LatestWorker, without_gc


class Taken(NamedTuple):
    """What :meth:`Preparation.take` found finished."""

    path: PreparedPath | None
    """The newest path prepared (offered to the answerer), if any."""
    drawing: Any
    """What the node's function made of it besides (its markers message)."""
    refused: int
    """Paths refused since the last call."""
    errors: tuple[str, ...]
    """Why (one message each), and speed plans that failed."""


def refusal(what: str, error: BaseException, has_path: bool) -> str:
    """The error message for a path refused (``what``: which, e.g. its pose count)."""
    kept = 'keeping the previous path' if has_path else 'no path yet'
    reason = str(error) if isinstance(error, ValueError) else f'{type(error).__name__}: {error}'
    return f'path refused ({what}): {reason}; {kept}'


class Preparation:
    """The path and plan workers (module docstring).

    ``prepare(msg)`` returns ``None`` (nothing new) or ``(PreparedPath, drawing)``;
    ``describe(msg)`` names a message in a refusal (its pose count).
    """

    def __init__(self, prepare: Callable[[Any], tuple[PreparedPath, Any] | None],
                 describe: Callable[[Any], str], name: str = 'dpf_controller') -> None:
        self._describe = describe
        self.paths = LatestWorker(without_gc(prepare), name=f'{name} path')
        self.plans = LatestWorker(without_gc(lambda need: prepare_plan(*need)),
                                  name=f'{name} plan')

    def submit(self, msg: Any) -> None:
        """A new path message (the latest waiting one replaces an earlier one)."""
        self.paths.submit(msg)

    def request(self, answerer: OdometryAnswerer) -> None:
        """Ask the plan worker for the plan the answerer misses (once)."""
        need = answerer.plan_request()
        if need is not None:
            self.plans.submit(need)

    def take(self, answerer: OdometryAnswerer) -> Taken:
        """Hand the finished paths and plans to ``answerer``, then :meth:`request`."""
        errors: list[str] = []
        refused = 0
        latest = None
        for msg, result, error in self.paths.results():
            if error is not None:
                refused += 1
                errors.append(refusal(f'{self._describe(msg)} poses', error,
                                      answerer.controller.path is not None))
            elif result is not None:
                latest = result
        if latest is not None:
            answerer.offer_path(latest[0].path, latest[0].plan)
        for (path, _), plan, error in self.plans.results():
            if error is None:
                if plan is not None:
                    answerer.offer_plan(plan)
            elif answerer.plan_failed(path):
                refused += 1
                errors.append(refusal('speed plan', error, answerer.controller.path is not None))
            else:
                errors.append(f'speed plan failed ({error}); keeping the plan in use')
        self.request(answerer)
        prepared, drawing = latest if latest is not None else (None, None)
        return Taken(prepared, drawing, refused, tuple(errors))

    def stop(self) -> None:
        self.paths.stop()
        self.plans.stop()
