"""Robust and adaptive additions to the Type IV law, written once for floats and numpy arrays.

The paper's law (sections 2.2-2.5) linearises the outputs ``h_1`` (distance) and ``h_2 = v``
(speed) by the computed torque ``tau = H u + C(nu)`` of a *model*; on a plant that differs from
the model the linearised outputs see a disturbance,

    h_1'' = w_1 + d_1,    v' = w_2 + d_2

(a mass error ``alpha`` gives ``d = (1/alpha - 1) (w - b)``, friction a torque through
``H^-1``). The laws here keep the structure (outputs, decoupling ``u = Phi^-1 (w - b)``) and add:

``integral``
    integral action, ``w_1 -= k_i int h_1``, ``w_2 += k_vi int (v_d - v)``; anti-windup by
    conditional integration (not while the torques are scaled to the limit, and ``h_1``
    not while ``|h_1| >= integral_band``: not during an approach) and a clamp of each
    integral term to ``integral_limit`` (m/s^2).
``dob``
    a disturbance observer on each linearised output: an extended-state observer on
    ``y = h_1'`` (resp. ``v``) with the commanded ``w`` as input,

        y^ <- y^ + T (w + d^),   e = y - y^,   y^ <- y^ + 2 beta T e,   d^ <- d^ + beta^2 T e

    (both observer poles near ``-beta``), and the compensation ``w <- w - d^``. The update is
    skipped while the torques are scaled to the limit (the observer would learn the
    saturation) and the distance channel restarts from ``y^ = h_1'`` when ``follow`` is
    re-entered or the segment changes.
``adaptive``
    adaptive computed torque. The reduced dynamics with wheel friction are linear in
    ``theta = (m_c, m_w, I_c, I_w, f_v, f_c)``: with ``a = (v', w')``,
    ``F = (m_c + 2 m_w) a_v - m_c d w^2``, ``M = (I_c + m_c d^2 + 2 m_w b^2 + 2 I_m) a_w +
    m_c d v w``,

        tau_r,l = r/2 F +- c M + I_w nu_r,l' + f_v nu_r,l + f_c tanh(nu_r,l / eps) = Y theta

    The torque is ``tau = Y(u, nu) theta^`` (the paper's ``H u + C`` when ``theta^`` is the
    model). ``theta^`` is estimated from the torques sent: both sides filtered by
    ``lambda / (s + lambda)`` (the accelerations become ``lambda (nu - nu_f)``, no
    differentiation), the normalised gradient step
    ``theta^ += T gamma Gamma Y_f^T (tau_f - Y_f theta^) / (1 + |Y_f|^2_Gamma)`` with
    ``Gamma = diag(scale_j^2)``, then projected onto the box of physical bounds
    ``[bound_low, bound_high] x model`` for the inertial parameters and ``[0, max]`` for the
    friction ones.
``adaptive_dob``
    both: the adaptive torque removes the structured error, the observer what is left (delay,
    unmodelled effects) and the transients while the estimates converge.

Every function takes an ``ops`` namespace (:data:`FLOAT_OPS` or :data:`ARRAY_OPS`) for the few
operations that differ between floats and arrays (``where``, ``clip``, ``tanh``); the rest is
arithmetic, so :class:`~dpf_control.controller.Controller` and
:class:`~dpf_control.batch.BatchController` run the same code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from types import SimpleNamespace
from typing import Any

import numpy as np

from dpf_sim.params import RobotParams

LAWS = ('paper', 'integral', 'dob', 'adaptive', 'adaptive_dob')
"""Names of the laws; ``paper`` is the exact law of the paper."""
PARAM_NAMES = ('m_c', 'm_w', 'I_c', 'I_w', 'f_v', 'f_c')
"""Order of the adaptive parameters ``theta``."""


def _clip_float(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def _where_float(cond: bool, a: float, b: float) -> float:
    return a if cond else b


FLOAT_OPS = SimpleNamespace(clip=_clip_float, where=_where_float, tanh=math.tanh)
"""Operations on plain floats (one robot)."""
ARRAY_OPS = SimpleNamespace(clip=np.clip, where=np.where, tanh=np.tanh)
"""Operations on numpy arrays (a batch)."""


@dataclass(frozen=True)
class LawConfig:
    """The law and its gains (``config/controller.yaml``, ``law.*``)."""

    law: str = 'adaptive_dob'
    dob_bandwidth: float = 12.0       # beta (1/s): observer poles
    k_i: float = 0.2                  # distance integral gain (1/s^3)
    k_vi: float = 1.0                 # speed integral gain (1/s^2)
    integral_limit: float = 3.0       # clamp of each integral term (m/s^2)
    integral_band: float = 0.05       # integrate h_1 only while |h_1| < band (m)
    adapt_gain: float = 40.0          # gamma (1/s)
    adapt_filter: float = 5.0         # lambda (1/s) of the regressor filter
    bound_low: float = 0.25           # inertial parameters >= bound_low x model
    bound_high: float = 4.0           # inertial parameters <= bound_high x model
    max_viscous: float = 2.0          # f_v bound (N m s/rad)
    max_coulomb: float = 4.0          # f_c bound (N m)
    coulomb_speed: float = 0.05       # eps of tanh(nu / eps) in the regressor (rad/s)

    def __post_init__(self) -> None:
        if self.law not in LAWS:
            raise ValueError(f'law must be one of {LAWS}, got {self.law!r}')
        for f in fields(self):
            if f.name == 'law':
                continue
            value = float(getattr(self, f.name))
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'law.{f.name} must be a positive finite number, got {value}')
            object.__setattr__(self, f.name, value)
        if not self.bound_low <= 1.0 <= self.bound_high:
            raise ValueError('need law.bound_low <= 1 <= law.bound_high')

    @property
    def uses_dob(self) -> bool:
        return self.law in ('dob', 'adaptive_dob')

    @property
    def uses_integral(self) -> bool:
        return self.law == 'integral'

    @property
    def adaptive(self) -> bool:
        return self.law in ('adaptive', 'adaptive_dob')


def nominal_theta(model: RobotParams) -> tuple[float, ...]:
    """``theta`` of the controller's model (no friction)."""
    return (model.m_c, model.m_w, model.I_c, model.I_w, 0.0, 0.0)


def theta_bounds(cfg: LawConfig, model: RobotParams) -> tuple[tuple[float, ...],
                                                              tuple[float, ...]]:
    """The box ``theta`` is projected onto: ``(low, high)``."""
    nom = nominal_theta(model)[:4]
    low = (*tuple(cfg.bound_low * x for x in nom), 0.0, 0.0)
    high = (*tuple(cfg.bound_high * x for x in nom), cfg.max_viscous, cfg.max_coulomb)
    return low, high


class LawState:
    """Per-robot state of the law: floats (one robot) or arrays of shape ``(N,)``.

    Attributes: ``y1``, ``d1`` (distance observer), ``y2``, ``d2`` (speed observer), ``i1``,
    ``i2`` (integrals), ``w1``, ``w2`` (the commands of the last step), ``theta`` (6 estimates),
    ``filt`` (10 filtered signals: v, w, w^2, v w, nu_r, nu_l, sigma_r, sigma_l, tau_r, tau_l),
    ``tau`` (torques of the last step), ``primed`` (filters initialised, one flag for all).
    """

    def __init__(self, model: RobotParams, zero: Any = 0.0) -> None:
        self.reset(model, zero)

    def reset(self, model: RobotParams | None = None, zero: Any = 0.0) -> None:
        self.y1 = self.d1 = self.y2 = self.d2 = zero
        self.i1 = self.i2 = self.w1 = self.w2 = zero
        self.tau = (zero, zero)
        if model is not None:
            self.theta = tuple(zero + x for x in nominal_theta(model))
        self.filt = (zero,) * 10
        self.primed = False


# --- outer loop: integral and disturbance observer -------------------------------------------

def _not(x: Any) -> Any:
    return (not x) if isinstance(x, bool) else ~x


def observe(st: LawState, g: Any, ops: Any, dt: Any, h_dot: Any, v: Any, follow: Any,
            restart: Any, hold: Any) -> None:
    """Advance the observers to the measurement ``(h_1', v)`` taken ``dt`` after the last one.

    ``g``: the gains (a :class:`LawConfig`, or columns of them). ``follow``: the distance
    channel is active (Type IV); ``restart``: its observer restarts at the measurement (follow
    re-entered, new segment); ``hold``: no update, the observers restart at the measurement
    and keep their estimates (saturated torques, or a robot without the observer); so does the
    first measurement (``dt = 0``).
    """
    beta = g.dob_bandwidth
    l1, l2 = 2.0 * beta * dt, beta * beta * dt
    run = _not(hold) & (dt > 0.0)
    # speed channel: v' = w2 + d2
    y2p = st.y2 + dt * (st.w2 + st.d2)
    e2 = v - y2p
    st.y2 = ops.where(run, y2p + l1 * e2, v)
    st.d2 = ops.where(run, st.d2 + l2 * e2, st.d2)
    # distance channel: h1'' = w1 + d1
    y1p = st.y1 + dt * (st.w1 + st.d1)
    e1 = h_dot - y1p
    upd = run & follow & _not(restart)
    st.y1 = ops.where(upd, y1p + l1 * e1, h_dot)
    st.d1 = ops.where(upd, st.d1 + l2 * e1, st.d1)


def outer(st: LawState, g: Any, ops: Any, dt: Any, h: Any, speed_error: Any, follow: Any,
          hold: Any, use_integral: Any, use_dob: Any) -> tuple[Any, Any]:
    """Corrections ``(dw_1, dw_2)`` added to the paper's ``(w_1, w_2)``; integrates first.

    ``use_integral``, ``use_dob``: ``False``, ``True`` or per-robot masks (a robot without the
    observer has ``d^ = 0``, one without integral action has zero integrals).
    """
    c1: Any = 0.0
    c2: Any = 0.0
    if use_integral is not False:
        run = _not(hold) & use_integral
        near = h * h < g.integral_band * g.integral_band
        lim1, lim2 = g.integral_limit / g.k_i, g.integral_limit / g.k_vi
        st.i1 = ops.where(run & follow & near, ops.clip(st.i1 + dt * h, -lim1, lim1), st.i1)
        st.i2 = ops.where(run, ops.clip(st.i2 + dt * speed_error, -lim2, lim2), st.i2)
        c1 = -g.k_i * st.i1
        c2 = g.k_vi * st.i2
    if use_dob is not False:
        c1 = c1 - st.d1
        c2 = c2 - st.d2
    return c1, c2


def remember(st: LawState, w1: Any, w2: Any) -> None:
    """The linearised commands actually used this step (the observers' input next step)."""
    st.w1, st.w2 = w1, w2


# --- inner loop: adaptive computed torque ------------------------------------------------------

def regressor(p: Any, a_v: Any, a_w: Any, v: Any, w: Any, ww: Any, vw: Any,
              acc_r: Any, acc_l: Any, nu_r: Any, nu_l: Any, sig_r: Any, sig_l: Any
              ) -> tuple[tuple[Any, ...], tuple[Any, ...], Any, Any]:
    """``Y`` (rows right, left; columns :data:`PARAM_NAMES`) and the known term ``2 c I_m a_w``
    (+ right, - left) of ``tau = Y theta + known``; ``ww``, ``vw`` stand for ``w^2``, ``v w``
    (filtered ones in the estimator)."""
    del v, w
    hr, c, d, b = 0.5 * p.r, p.c, p.d, p.b
    f_mc = hr * (a_v - d * ww)
    m_mc = c * (d * d * a_w + d * vw)
    f_mw = p.r * a_v
    m_mw = 2.0 * c * b * b * a_w
    m_ic = c * a_w
    known = 2.0 * c * p.I_m * a_w
    right = (f_mc + m_mc, f_mw + m_mw, m_ic, acc_r, nu_r, sig_r)
    left = (f_mc - m_mc, f_mw - m_mw, -m_ic, acc_l, nu_l, sig_l)
    return right, left, known, -known


def adaptive_torque(st: LawState, cfg: Any, p: Any, ops: Any, u0: Any, u1: Any,
                    v: Any, w: Any) -> tuple[Any, Any]:
    """``tau = Y(u, nu) theta^ + known``, ``nu`` from ``(v, w)``: ``nu = (v +- b w) / r``."""
    a_v = 0.5 * p.r * (u0 + u1)
    a_w = p.c * (u0 - u1)
    nu_r, nu_l = (v + p.b * w) / p.r, (v - p.b * w) / p.r
    k = 1.0 / cfg.coulomb_speed
    right, left, kr, kl = regressor(p, a_v, a_w, v, w, w * w, v * w, u0, u1, nu_r, nu_l,
                                    ops.tanh(k * nu_r), ops.tanh(k * nu_l))
    th = st.theta
    tau_r = kr + sum(y * t for y, t in zip(right, th, strict=True))
    tau_l = kl + sum(y * t for y, t in zip(left, th, strict=True))
    return tau_r, tau_l


def adapt(st: LawState, cfg: Any, p: Any, ops: Any, dt: Any, v: Any, w: Any,
          bounds: tuple[tuple[Any, ...], tuple[Any, ...]], scales: tuple[Any, ...],
          hold: Any) -> None:
    """One estimator step at the measurement ``(v, w)``, with the torque sent last step
    (``st.tau``) held over the period in between; skipped where ``hold`` (saturated)."""
    lam = cfg.adapt_filter
    nu_r, nu_l = (v + p.b * w) / p.r, (v - p.b * w) / p.r
    k = 1.0 / cfg.coulomb_speed
    raw = (v, w, w * w, v * w, nu_r, nu_l, ops.tanh(k * nu_r), ops.tanh(k * nu_l),
           st.tau[0], st.tau[1])
    if not st.primed:
        st.filt = raw
        st.primed = True
        return
    g = lam * dt
    filt = tuple(f + g * (r - f) for f, r in zip(st.filt, raw, strict=True))
    fv, fw, fww, fvw, fnr, fnl, fsr, fsl, ftr, ftl = filt
    a_v, a_w = lam * (v - fv), lam * (w - fw)
    acc_r, acc_l = lam * (nu_r - fnr), lam * (nu_l - fnl)
    right, left, kr, kl = regressor(p, a_v, a_w, fv, fw, fww, fvw, acc_r, acc_l, fnr, fnl,
                                    fsr, fsl)
    th = st.theta
    e_r = ftr - kr - sum(y * t for y, t in zip(right, th, strict=True))
    e_l = ftl - kl - sum(y * t for y, t in zip(left, th, strict=True))
    norm = 1.0 + sum(s * s * (yr * yr + yl * yl) for s, yr, yl in zip(scales, right, left,
                                                                       strict=True))
    step = cfg.adapt_gain * dt / norm
    run = _not(hold)
    low, high = bounds
    st.theta = tuple(
        ops.where(run, ops.clip(t + step * s * s * (yr * e_r + yl * e_l), lo, hi), t)
        for t, s, yr, yl, lo, hi in zip(th, scales, right, left, low, high, strict=True))
    st.filt = filt


def scales_of(cfg: LawConfig, model: RobotParams) -> tuple[float, ...]:
    """``Gamma = diag(scale^2)``: each inertial parameter's model value; for the friction
    coefficients a tenth of their bound (a friction regressor, ``nu`` up to ~10 rad/s, is
    much larger than an inertial one, which is an acceleration)."""
    return (model.m_c, model.m_w, model.I_c, model.I_w, 0.1 * cfg.max_viscous,
            0.1 * cfg.max_coulomb)
