"""The controller's health for ``/diagnostics``: OK, WARN or ERROR from a window of steps.

Pure (no ROS): the node counts what happened since its last report in a :class:`Window`,
follows the robot's progress with a :class:`ProgressWatch`, and :func:`assess` turns both into
a level, a message and key-values; the node only wraps them in a
``diagnostic_msgs/DiagnosticStatus`` (levels as there: 0 OK, 1 WARN, 2 ERROR).

Rules (thresholds in :class:`Thresholds`, node parameters ``diagnostics.*``):

ERROR
  - *stuck*: a speed is commanded (``|desired_speed| >= stuck_speed``), the path is not
    finished, and over the last ``stuck_time`` seconds of odometry time the robot has
    travelled less than ``max(stuck_distance, stuck_fraction * commanded)``, where
    ``commanded`` is the distance the speed reference asked for (its integral over those
    seconds); it clears when the travel reaches twice that (:class:`ProgressWatch`);
  - *refused odometry*: a message with NaN/inf was answered with zero torque in the window;
  - *a second controller*: commands from more than one sender arrived on the controller's
    ``wheel_torques`` (an idle publisher is not counted: :mod:`.torque_senders`).
WARN
  - *no path yet*;
  - *stale odometry*: no new state (an odometry message with a new stamp; a lockstep
    simulator's re-sends of a waiting state do not count) for ``odom_timeout`` wall seconds:
    the simulator stopped or stalled;
  - *near singular*: a step in the ``align`` or ``singular`` regime (the controller turns the
    platform because Type IV's decoupling matrix nears singularity, section 2.3), or
    ``|det Phi| < det_warn`` in a step;
  - *saturated*: more than ``saturation_warn`` of the window's steps had their torques scaled
    to ``torque_limit``.
OK
  otherwise (the message says what it does: following, finished, waiting).

The level is the worst of the rules that hold; the message lists every problem found.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any

from dpf_control.core.law.controller import ControlOutput
from dpf_control.core.law.regime import Regime
from dpf_control.core.param_spec import ParamSpec, check_fields, defaults, field_specs, spec_field

OK, WARN, ERROR = 0, 1, 2
"""Levels, as ``diagnostic_msgs/DiagnosticStatus`` numbers them."""

NEAR_SINGULAR_REGIMES = frozenset((Regime.ALIGN, Regime.SINGULAR))
"""Regimes the controller enters when its decoupling matrix nears (or is) singular."""


@dataclass(frozen=True)
class Thresholds:
    """When a rule of the module docstring fires (defaults of the ``diagnostics.*`` params).

    ``det_warn``: ``|det Phi|`` below this is near singular; for the LABMATE model the Type IV
    determinant is ~4.5e-3 aligned with the path, ~1.6e-3 at the ``follow_enter_angle`` (70
    deg) and ~7.8e-4 at the ``follow_exit_angle`` (80 deg).
    """

    det_warn: float = spec_field(
        1e-3, '|det Phi| below this warns: near singular (LABMATE: 4.5e-3 aligned, 1.6e-3 '
              'at 70 deg, 7.8e-4 at 80 deg off the path)', 1e-12, 1.0)
    saturation_warn: float = spec_field(
        0.25, 'fraction of saturated steps in a report window above which it warns', 1e-6, 1.0)
    odom_timeout: float = spec_field(
        2.0, 'wall seconds without odometry after which it warns', 1e-3, 3600.0)
    stuck_time: float = spec_field(
        5.0, 'seconds (odometry time) without progress while a speed is commanded: error, '
             'stuck', 1e-3, 3600.0)
    stuck_distance: float = spec_field(
        0.02, 'least motion (m) within stuck_time that counts as progress (travel is counted '
              'in steps of at least this)', 1e-6, 100.0)
    stuck_speed: float = spec_field(
        0.05, 'least |desired_speed| (m/s) that counts as a commanded motion', 1e-6, 100.0)
    stuck_fraction: float = spec_field(
        0.1, 'fraction of the commanded distance (the speed reference over stuck_time) below '
             'which the robot is stuck (cleared at twice that)', 1e-6, 0.5)

    def __post_init__(self) -> None:
        check_fields(self, 'diagnostics.')


SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('diagnostics_period', 1.0, 'wall seconds between two /diagnostics reports; '
              '0 disables', 0.0, 3600.0, read_only=True, section='--- diagnostics'),
    *field_specs(Thresholds(), 'diagnostics.', read_only=True),
)
"""The node's diagnostics parameters (read-only: fixed when the node starts)."""

DEFAULTS = defaults(SPECS)
"""``{name: default}`` of the diagnostics parameters."""


def thresholds_from_values(values: dict[str, Any]) -> Thresholds:
    """:class:`Thresholds` from ``diagnostics.*`` parameter values (``ValueError`` if bad)."""
    return Thresholds(**{f.name: values[f'diagnostics.{f.name}'] for f in fields(Thresholds)})


def check_period(value: Any) -> float:
    """``diagnostics_period`` checked: a finite number >= 0."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
            math.isfinite(value) and value >= 0.0):
        raise ValueError(f'diagnostics_period must be a finite number >= 0, got {value!r}')
    return float(value)


@dataclass
class Window:
    """What happened since the last report (the node adds each step, then :meth:`clear`)."""

    steps: int = 0
    saturated: int = 0
    near_singular: int = 0
    """Steps in an ``align``/``singular`` regime or with ``|det Phi| < det_warn``."""
    min_abs_det: float = math.inf
    """Smallest ``|det Phi|`` of the window's steps (inf: none; NaN, the velocity laws',
    is left out)."""
    refused_odometry: int = 0

    def add(self, regime: Regime, det_phi: float, saturated: bool, det_warn: float) -> None:
        """Count one control step (kept lean: it runs in every control step)."""
        self.steps += 1
        if saturated:
            self.saturated += 1
        det = abs(det_phi)
        if det < self.min_abs_det:      # False for NaN
            self.min_abs_det = det
        if det < det_warn or regime in NEAR_SINGULAR_REGIMES:
            self.near_singular += 1

    def clear(self) -> None:
        self.steps = self.saturated = self.near_singular = self.refused_odometry = 0
        self.min_abs_det = math.inf


STUCK_CLEAR = 2.0
"""Hysteresis of the *stuck* rule: it clears at this many times the travel that set it."""


class ProgressWatch:
    """Whether the robot travels as far as it is commanded to (odometry time).

    *Travel* counts base_link's motion in hops of at least ``distance`` (the watch anchors
    where the robot is and adds the distance to the anchor once it reaches ``distance``; so
    odometry noise well below it adds nothing). *Commanded* is the integral of the speed
    reference (``|v_ref|``, the law's: ``v_d`` or the speed plan where lower; ``|v_d|`` when
    not known), at most the distance that was left to the end of the path at the window's
    start (stopping at the last point, the law slows down below its reference; within
    ``distance`` of the end the robot is arriving, not judged). Over the last
    ``time`` seconds (a window that must be full of commanded motion) the robot is *stuck*
    when it travelled less than ``max(distance, fraction * commanded)``, and stays stuck until
    it travels
    :data:`STUCK_CLEAR` times that in a window: a robot held at the edge does not flap
    between the two levels. The window restarts whenever no motion is commanded
    (``|v_d| < speed``), the path is finished, time goes backwards or :meth:`reset`.
    """

    def __init__(self, distance: float, speed: float, time: float = 5.0,
                 fraction: float = 0.1) -> None:
        self.distance = distance
        self.speed = speed
        self.time = time
        self.fraction = fraction
        self.stuck = False
        # t, travel, commanded (totals since the window restarted), distance left to the end
        self._samples: deque[tuple[float, float, float, float]] = deque()
        self._anchor: tuple[float, float] | None = None
        self._travel = self._commanded = 0.0
        self._last_t = -math.inf
        self._since = 0.0          # odometry time the robot became stuck

    def update(self, t: float, x: float, y: float, desired_speed: float, finished: bool,
               reference: float = math.nan, left: float = math.inf) -> None:
        """Add one odometry sample at ``(x, y)`` (finite values); ``reference``: the step's
        speed reference (NaN: ``desired_speed``); ``left``: the distance to the end of the
        path (m), if the robot is on its last segment."""
        if t < self._last_t or finished or abs(desired_speed) < self.speed:
            self._restart(t, x, y, left)
            return
        anchor = self._anchor
        if anchor is None:
            self._restart(t, x, y, left)
            anchor = self._anchor
            assert anchor is not None
        hop = math.hypot(x - anchor[0], y - anchor[1])
        if hop >= self.distance:
            self._travel += hop
            self._anchor = (x, y)
        commanded = abs(reference) if math.isfinite(reference) else abs(desired_speed)
        self._commanded += commanded * (t - self._last_t)
        self._last_t = t
        samples = self._samples
        samples.append((t, self._travel, self._commanded, left))
        while len(samples) > 1 and samples[1][0] <= t - self.time:
            samples.popleft()
        if samples[0][0] > t - self.time or samples[0][3] <= self.distance:
            return            # less than a full window of commanded motion yet, or arriving
        travel, commanded = self.window()
        need = max(self.distance, self.fraction * commanded)
        if not self.stuck and travel < need:
            self.stuck, self._since = True, t
        elif self.stuck and travel >= STUCK_CLEAR * need:
            self.stuck = False

    def _restart(self, t: float, x: float, y: float, left: float) -> None:
        self._samples.clear()
        self._samples.append((t, 0.0, 0.0, left))
        self._anchor = (x, y)
        self._travel = self._commanded = 0.0
        self._last_t = t
        self.stuck = False

    def window(self) -> tuple[float, float]:
        """Travel and commanded distance (m) over the window so far."""
        if not self._samples:
            return 0.0, 0.0
        _, travel0, commanded0, left = self._samples[0]
        return self._travel - travel0, min(self._commanded - commanded0, left)

    def reset(self) -> None:
        """Forget everything (a new path, a relocated robot)."""
        self._samples.clear()
        self._anchor = None
        self._travel = self._commanded = 0.0
        self._last_t = -math.inf
        self.stuck = False

    @property
    def stalled_for(self) -> float:
        """Seconds of odometry time the progress has been short (``time`` at the moment the
        robot is found stuck, growing while it stays so; 0 when not stuck)."""
        return self.time + max(0.0, self._last_t - self._since) if self.stuck else 0.0


@dataclass(frozen=True)
class Status:
    """One report: level, message and key-values (strings, as DiagnosticStatus has them)."""

    level: int
    message: str
    values: dict[str, str]


def _g(value: float) -> str:
    return f'{value:.6g}'


def stuck_message(stalled_for: float, progress: tuple[float, float] | None) -> str:
    """The *stuck* error: how far the robot went and how far it was commanded to."""
    if progress is None:
        return f'stuck: no progress for {stalled_for:.1f} s with a speed commanded'
    travel, commanded = progress
    share = f' ({100.0 * travel / commanded:.1f} %)' if commanded > 0.0 else ''
    return (f'stuck: {100.0 * travel:.1f} cm travelled where {commanded:.2f} m were commanded'
            f'{share}, short for {stalled_for:.1f} s')


def assess(window: Window, thresholds: Thresholds, *, has_path: bool, finished: bool,
           odom_age: float, stalled_for: float, torque_publishers: int,
           regime: Regime | None = None, values: dict[str, float] | None = None,
           progress: tuple[float, float] | None = None) -> Status:
    """The level, message and key-values of one report (rules in the module docstring).

    Args:
        window: The steps since the last report.
        thresholds: When the rules fire.
        has_path: A path has been accepted.
        finished: The last step was at rest at the end of the path.
        odom_age: Wall seconds since the last odometry (inf: none yet).
        stalled_for: :attr:`ProgressWatch.stalled_for`.
        torque_publishers: Publishers on the controller's torque topic whose commands
            arrived (itself included; :class:`~.torque_senders.SenderTally`).
        regime: The last step's regime (``None``: no step yet).
        values: More numbers to report (the last step's ``h1``, ``speed_error`` ...).
        progress: The travel and the commanded distance of :meth:`ProgressWatch.window`.
    """
    errors: list[str] = []
    warnings: list[str] = []
    if stalled_for >= thresholds.stuck_time:
        errors.append(stuck_message(stalled_for, progress))
    if window.refused_odometry:
        errors.append(f'{window.refused_odometry} odometry messages with NaN/inf refused '
                      '(zero torque sent)')
    if torque_publishers > 1:
        errors.append(f'{torque_publishers} publishers on wheel_torques whose commands '
                      'arrive: another controller drives this robot')
    if not has_path:
        warnings.append('no path yet')
    if odom_age >= thresholds.odom_timeout:
        warnings.append('no odometry yet' if math.isinf(odom_age)
                        else f'no new odometry for {odom_age:.1f} s')
    if window.near_singular:
        warnings.append(f'near singular in {window.near_singular} of {window.steps} steps '
                        f'(min |det Phi| {_g(window.min_abs_det)})')
    fraction = window.saturated / window.steps if window.steps else 0.0
    if fraction > thresholds.saturation_warn:
        warnings.append(f'torque saturated in {100.0 * fraction:.0f} % of the steps')
    if errors:
        level, message = ERROR, '; '.join(errors + warnings)
    elif warnings:
        level, message = WARN, '; '.join(warnings)
    elif finished:
        level, message = OK, 'finished: at rest at the end of the path'
    elif window.steps:
        level, message = OK, 'running' if regime is None else regime.label
    else:
        level, message = OK, 'waiting'
    out = {
        'steps': str(window.steps),
        'saturated_fraction': _g(fraction),
        'near_singular_steps': str(window.near_singular),
        'min_abs_det_phi': _g(window.min_abs_det),
        'refused_odometry': str(window.refused_odometry),
        'odometry_age': _g(odom_age),
        'stalled_for': _g(stalled_for),
        **({} if progress is None else {'travelled': _g(progress[0]),
                                        'commanded_distance': _g(progress[1])}),
        'torque_publishers': str(torque_publishers),
        'has_path': str(has_path).lower(),
        'finished': str(finished).lower(),
        'regime': '' if regime is None else regime.label,
        **{k: _g(v) for k, v in (values or {}).items()},
    }
    return Status(level, message, out)


class Monitor:
    """What a controller node keeps between two reports: the :class:`Window` of steps, the
    :class:`ProgressWatch` (anew for each path) and the wall time of the last new state."""

    def __init__(self, thresholds: Thresholds, clock: Callable[[], float] = time.monotonic
                 ) -> None:
        self.thresholds = thresholds
        self.window = Window()
        self.watch = ProgressWatch(thresholds.stuck_distance, thresholds.stuck_speed,
                                   thresholds.stuck_time, thresholds.stuck_fraction)
        self._clock = clock
        self._last_state = -math.inf
        self._path: object = None
        self._last_segment = -1                   # of the path, with its end point
        self._end = (math.nan, math.nan)

    def new_state(self) -> None:
        """Odometry with a new stamp arrived (re-sends of a waiting state do not count)."""
        self._last_state = self._clock()

    def step(self, out: ControlOutput, t: float, x: float, y: float, desired_speed: float,
             path: object, speed: float = math.nan) -> None:
        """Count a control step at odometry time ``t`` and base_link ``(x, y)`` on ``path``;
        ``speed``: the measured forward speed (the step's speed reference is
        ``out.speed_error + speed``)."""
        if path is not self._path:    # a new path: progress anew
            self._path = path
            self.watch.reset()
            segments = getattr(path, 'segments', ())
            self._last_segment = len(segments) - 1
            self._end = tuple(segments[-1].end) if segments else (math.nan, math.nan)
        self.window.add(out.regime, out.det_phi, out.saturated, self.thresholds.det_warn)
        left = (math.hypot(x - self._end[0], y - self._end[1])
                if out.segment == self._last_segment else math.inf)
        self.watch.update(t, x, y, desired_speed, out.finished, out.speed_error + speed, left)

    def status(self, last: ControlOutput | None, *, has_path: bool, torque_publishers: int,
               values: dict[str, float]) -> Status:
        """The report on the window (:func:`assess`); ``last``: the last step, if any."""
        numbers = {} if last is None else {
            'segment': float(last.segment), 'h1': last.h1, 'speed_error': last.speed_error,
            'det_phi': last.det_phi}
        return assess(self.window, self.thresholds, has_path=has_path,
                      finished=bool(last and last.finished),
                      odom_age=self._clock() - self._last_state,
                      stalled_for=self.watch.stalled_for, torque_publishers=torque_publishers,
                      regime=None if last is None else last.regime,
                      values={**numbers, **values}, progress=self.watch.window())
