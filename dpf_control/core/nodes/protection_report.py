"""What the controller's protections add to ``/diagnostics`` (README "Traction, wind-up and the
envelope"): pure, the node feeds each step's
:class:`~dpf_control.core.law.controller.Protection` and merges the window's findings into the
report of :mod:`~dpf_control.core.nodes.diagnostics`.

ERROR
  - *runaway*: the robot ran away from a path it had converged to; the controller brakes to
    rest and re-acquires the path (:mod:`dpf_control.core.law.envelope`).
WARN (each says for how long, in odometry seconds)
  - *slipping*: a wheel slipped in the window (the learned floor's ``mu`` given);
  - *observer held*: the observers and estimates were held (the applied torque differs from
    the command, the torques at their limit, a wheel slipping);
  - *estimates at bounds*: an adaptive estimate sits at a bound of its box.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from dpf_control.core.law.controller import Protection
from dpf_control.core.nodes.diagnostics import ERROR, WARN, Status


@dataclass
class ProtectionWindow:
    """The protections since the last report."""

    slipped: float = 0.0
    """Odometry seconds with a wheel slipping in the window."""
    slip_for: float = 0.0
    """The longest slip that lasted into the window (s)."""
    held_for: float = 0.0
    """The longest hold of the observers that lasted into the window (s)."""
    bounds_for: float = 0.0
    """How long the estimates have sat at a bound, at the last step (s)."""
    at_bounds: tuple[str, ...] = ()
    runaways: int = 0
    mu: float = math.nan
    steps: int = 0


class ProtectionWatch:
    """Per node: the :class:`ProtectionWindow` and the time the estimates sit at bounds."""

    def __init__(self) -> None:
        self.window = ProtectionWindow()
        self._t: float | None = None
        self._bounds_since: float | None = None
        self._runaways = 0

    def step(self, p: Protection, t: float) -> None:
        """One step at odometry time ``t`` (steps without joint states count nothing)."""
        last, self._t = self._t, t
        if not p.guarded:
            return
        dt = 0.0 if last is None or t < last else t - last
        w = self.window
        w.steps += 1
        w.mu = p.mu
        if p.slipping:
            w.slipped += dt
            w.slip_for = max(w.slip_for, p.slip_for)
        if p.held:
            w.held_for = max(w.held_for, p.held_for)
        if p.at_bounds:
            if self._bounds_since is None or t < self._bounds_since:
                self._bounds_since = t
            w.bounds_for, w.at_bounds = t - self._bounds_since, p.at_bounds
        else:
            self._bounds_since = None
        if p.runaways > self._runaways:
            w.runaways += p.runaways - self._runaways
        self._runaways = p.runaways

    def clear(self) -> None:
        """A report went out: the window starts anew."""
        self.window = ProtectionWindow()

    def report(self, status: Status) -> Status:
        """``status`` with the window's findings (the worse level, the messages appended,
        the numbers added)."""
        w = self.window
        errors, warnings = [], []
        if w.runaways:
            errors.append(f'runaway from the path ({w.runaways} in the window): braked to '
                          'rest, the law restarted from the model')
        if w.slip_for > 0.0:
            warnings.append(f'slipping: {w.slipped:.2f} s in the window (longest slip '
                            f'{w.slip_for:.2f} s), floor mu learned {w.mu:.2f}')
        if w.held_for > 0.0:
            warnings.append(f'observer held for {w.held_for:.2f} s (the applied torque short '
                            'of the command, at the limit, or a wheel slipping)')
        if w.at_bounds:
            warnings.append(f'estimates at bounds for {w.bounds_for:.2f} s: '
                            f'{", ".join(w.at_bounds)}')
        values = dict(status.values)
        if w.steps:
            values.update({'slip_time': f'{w.slipped:.6g}', 'held_for': f'{w.held_for:.6g}',
                           'at_bounds_for': f'{w.bounds_for:.6g}', 'runaways': str(w.runaways),
                           'traction_mu': f'{w.mu:.6g}'})
        found = errors + warnings
        if not found:
            return replace(status, values=values)
        level = max(status.level, ERROR if errors else WARN)
        message = '; '.join(found) if status.level < WARN else \
            '; '.join([status.message, *found])
        return Status(level, message, values)
