"""Velocity-level path followers: a path law giving ``(v, w)``, then the wheel PI loop.

:class:`VelocityController` is a :class:`~dpf_control.core.modes.PathController` as
:class:`~dpf_control.core.law.controller.Controller` is (``configure``, ``set_path``,
``relocate``, ``step(t, x_o, y_o, phi, v, w, v_desired) -> ControlOutput``; no speed plan): a
subclass supplies
:meth:`VelocityController.command`, the velocity command of its law
(:mod:`dpf_control.core.peers.pure_pursuit`, :mod:`dpf_control.core.peers.stanley`), and the base
turns it into torques with :class:`~dpf_control.core.peers.wheel_pi.WheelPI` (same
``torque_limit``).

``ControlOutput`` fields as the dynamic controller fills them: ``h1`` is the signed
cross-track error of the point the law steers (:attr:`VelocityController.lead` ahead of
base_link), ``h1_dot`` its rate (finite difference), ``speed_error`` is ``v_d - v``,
``det_phi`` is ``nan`` (no decoupling matrix), ``x_ref, y_ref`` the law's target point.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from dpf_control.core.law import traction as tr
from dpf_control.core.law.controller import (
    ControllerConfig,
    ControlOutput,
    PreparedPlan,
    Protection,
    output_without_control,
)
from dpf_control.core.law.regime import Regime
from dpf_control.core.law.relocation import RelocationWatch
from dpf_control.core.law.robust import FLOAT_OPS
from dpf_control.core.law.speed_plan import SpeedPlan
from dpf_control.core.law.traction import Wheels
from dpf_control.core.paths.path import GeometricPath
from dpf_control.core.peers.wheel_pi import WheelPI


class VelocityCommand(NamedTuple):
    """What a velocity-level law decides in one step."""

    v: float              # forward speed command of base_link (m/s)
    w: float              # yaw rate command (rad/s)
    h: float              # signed cross-track error of the steered point (m)
    regime: Regime
    finished: bool
    x_ref: float = math.nan
    y_ref: float = math.nan


class VelocityController:
    """Base of the velocity-level peers (see the module docstring)."""

    def __init__(self, config: ControllerConfig | None = None) -> None:
        self.config = config or ControllerConfig()
        self.pi = WheelPI(self.config.model, self.config.velocity.wheel_pi,
                          self.config.torque_limit)
        self.path: GeometricPath | None = None
        self.segment = 0
        self._t_last: float | None = None
        self._h_last: float | None = None
        self._watch = RelocationWatch()
        self.relocations = 0
        """Times the path was re-acquired where the robot is (as the dynamic laws do)."""
        self.relocation_reason = ''
        self._traction = tr.TractionState(self.config.traction.mu)
        self._tk = tr.traction_constants(lambda fn: fn(self.config))
        self._guarded = False     # the last step had joint states (traction control ran)

    @staticmethod
    def lead_for(config: ControllerConfig) -> float:
        """Distance ahead of base_link of the point this law puts on the path (m)."""
        return config.lead

    @property
    def lead(self) -> float:
        return self.lead_for(self.config)

    @property
    def speed_plan(self) -> SpeedPlan | None:
        """The velocity laws plan no speed."""
        return None

    plan_stale = False
    """No plan, so never one made for other settings."""

    def use_plan(self, prepared: PreparedPlan) -> bool:
        """No plan is used (:meth:`Controller.use_plan`)."""
        return False

    def law_estimates(self) -> dict[str, float]:
        """No model is estimated here (the dynamic laws' estimates, for ``~/state``)."""
        return {}

    def protection(self) -> Protection:
        """The traction control of the last step (:class:`Protection`; no estimates to hold,
        no envelope)."""
        if not self._guarded:
            return Protection()
        trs = self._traction
        return Protection(True, bool(trs.slipping), trs.slip_for, trs.slip_time, trs.speed,
                          trs.mu)

    def configure(self, config: ControllerConfig, *, replan: bool = True) -> None:
        """Replace the configuration (integrators kept; ``replan`` is moot: no plan)."""
        integral = self.pi.integral
        last = self.pi.last
        if config.traction.mu != self.config.traction.mu:
            self._traction.mu = config.traction.mu
        self.config = config
        self.pi = WheelPI(config.model, config.velocity.wheel_pi, config.torque_limit)
        self.pi.integral, self.pi.last = integral, last
        self._tk = tr.traction_constants(lambda fn: fn(config))

    def set_path(self, path: GeometricPath, x_o: float, y_o: float, phi: float,
                 plan: PreparedPlan | None = None) -> None:
        """Take a new path; the current segment is the one nearest to the steered point."""
        e = self.lead
        self.segment, _ = path.closest(x_o + e * math.cos(phi), y_o + e * math.sin(phi))
        self.path = path
        self._t_last = None
        self._h_last = None
        self._watch.anchor(x_o, y_o)
        self.pi.reset()
        self.reset()

    def relocate(self, x_o: float, y_o: float, phi: float, reason: str = '') -> None:
        """Re-acquire the path where the robot is: taken up afresh (:meth:`set_path`)."""
        if self.path is None:
            return
        self.set_path(self.path, x_o, y_o, phi)
        self.relocations += 1
        self.relocation_reason = reason

    def reset(self) -> None:
        """Hook for the law's own state on a new path."""

    def command(self, x_o: float, y_o: float, phi: float, v: float, w: float, v_d: float,
                dt: float) -> VelocityCommand:
        """The law's velocity command (``self.path`` is set, inputs finite)."""
        raise NotImplementedError

    def step(self, t: float, x_o: float, y_o: float, phi: float, v: float, w: float,
             v_desired: float, wheels: Wheels | None = None) -> ControlOutput:
        """Torques for the base_link pose ``(x_o, y_o, phi)``, speed ``v``, yaw rate ``w``."""
        cfg = self.config
        skip = output_without_control(None if self.path is None else self.segment,
                                      (t, x_o, y_o, phi, v, w, v_desired))
        if skip is not None:
            return skip
        reason = self._watch.due(t, self._t_last, x_o, y_o, cfg.relocate_distance)
        if reason is not None:
            self.relocate(x_o, y_o, phi, reason)
        v_d = max(-cfg.max_speed, min(cfg.max_speed, v_desired))
        dt = 0.0 if self._t_last is None else max(0.0, t - self._t_last)
        self._t_last = t
        cmd = self.command(x_o, y_o, phi, v, w, v_d, dt)
        h_dot = 0.0 if self._h_last is None or dt <= 0.0 else (cmd.h - self._h_last) / dt
        self._h_last = cmd.h
        self._guarded = guarded = (wheels is not None and cfg.protect
                                   and all(map(math.isfinite, wheels)))
        if guarded:   # traction control: the learned floor's limit, hold while slipping
            assert wheels is not None
            slipping = tr.observe(self._traction, self._tk, FLOAT_OPS, dt, v, w, wheels)
            limit = tr.wheel_limit(self._traction, self._tk, FLOAT_OPS)
            rise = cfg.velocity.wheel_pi.torque_rate * dt
            v_cmd = tr.lateral_speed(self._traction, self._tk, cmd.v, cmd.w,
                                     cfg.speed_plan_margin)
            tau_r, tau_l, saturated = self.pi.torques(v_cmd, cmd.w, v, w, dt, limit, slipping,
                                                      rise)
        else:
            self._traction.restart()
            tau_r, tau_l, saturated = self.pi.torques(cmd.v, cmd.w, v, w, dt)
        return ControlOutput(tau_r, tau_l, self.segment, cmd.h, h_dot, v_d - v, math.nan,
                             cmd.regime, cmd.finished, saturated, cmd.x_ref, cmd.y_ref)
