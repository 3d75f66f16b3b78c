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

Every function takes an ``ops`` namespace (:data:`~dpf_control.core.law.ops.FLOAT_OPS` or
:data:`~dpf_control.core.law.ops.ARRAY_OPS`) for the few operations that differ between floats and
arrays (``where``, ``clip``, ``tanh``); the rest is arithmetic, so
:class:`~dpf_control.core.law.controller.Controller` and
:class:`~dpf_control.core.law.batch_controller.BatchController` run the same code.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

from dpf_control.core.law.ops import ARRAY_OPS, FLOAT_OPS
from dpf_control.core.param_spec import check_fields, spec_field
from dpf_sim.model import bias_torques
from dpf_sim.params import RobotParams

LAWS = ('paper', 'integral', 'dob', 'adaptive', 'adaptive_dob')
"""Names of the laws; ``paper`` is the exact law of the paper."""
PARAM_NAMES = ('m_c', 'm_w', 'I_c', 'I_w', 'f_v', 'f_c')
"""Order of the adaptive parameters ``theta``."""
__all__ = ['ARRAY_OPS', 'FLOAT_OPS', 'LAWS', 'PARAM_NAMES', 'LawConfig', 'LawState', 'adapt',
           'adapt_constants', 'adaptive_torque', 'at_bounds', 'leak', 'nominal_theta',
           'observe', 'observer_bounds', 'outer', 'project', 'remember', 'scales_of',
           'theta_bounds']


def _gain(default: float, description: str, high: float, low: float = 0.0) -> Any:
    """A law parameter > ``low`` (a closed bound when ``low`` is not 0), at most ``high``."""
    return spec_field(default, description, low, high, open_low=low == 0.0)


@dataclass(frozen=True)
class LawConfig:
    """The law and its gains (``config/controller.yaml``, ``law.*``)."""

    law: str = 'adaptive_dob'
    dob_bandwidth: float = _gain(12.0, 'disturbance observer poles beta (1/s)', 1e4)
    k_i: float = _gain(0.2, "distance integral gain (1/s^3), law 'integral'", 1e4)
    k_vi: float = _gain(1.0, "speed integral gain (1/s^2), law 'integral'", 1e4)
    integral_limit: float = _gain(3.0, 'clamp of each integral term (m/s^2)', 1e3)
    integral_band: float = _gain(0.05, 'integrate h_1 only while |h_1| is below this (m)', 100.0)
    adapt_gain: float = _gain(40.0, 'adaptation gain gamma (1/s) of the normalised gradient', 1e4)
    adapt_filter: float = _gain(5.0, 'regressor filter lambda (1/s)', 1e4)
    bound_low: float = _gain(0.25, 'inertial estimates >= this x the model value', 1.0)
    bound_high: float = _gain(4.0, 'inertial estimates <= this x the model value', 1e3, 1.0)
    max_viscous: float = _gain(2.0, 'upper bound of the viscous friction estimate (N m s/rad)',
                               1e3)
    max_coulomb: float = _gain(4.0, 'upper bound of the Coulomb friction estimate (N m)', 1e3)
    coulomb_speed: float = _gain(0.05, 'wheel rate (rad/s) of the tanh smoothing of the '
                                 'Coulomb regressor', 100.0)
    leak_time: float = _gain(2.0, 'with joint states: time constant (s) of the leak of the '
                             'estimates, observers and integrals back to the model while they '
                             'are held', 1e6)
    effort_tolerance: float = spec_field(0.5, 'with joint states: the observers and estimates '
                                         'hold while an applied torque differs from the one '
                                         'commanded by more than this (N m) plus '
                                         'law.effort_fraction of it', 0.0, 1e4)
    effort_fraction: float = spec_field(0.1, 'relative part of the applied-torque tolerance',
                                        0.0, 10.0)
    max_gap: float = _gain(0.25, 'with joint states: a step more than this after the last (s) '
                           'restarts the law from the model', 1e6)

    def __post_init__(self) -> None:
        if self.law not in LAWS:
            raise ValueError(f'law must be one of {LAWS}, got {self.law!r}')
        check_fields(self, 'law.')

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
    ``filt`` (8 filtered signals: v, w, w^2, v w, sigma_r, sigma_l, tau_r, tau_l),
    ``tau`` (torques of the last step), ``primed`` (filters initialised: a bool, or in a
    batch a bool for all or a per-robot mask, for robots whose measurements start later).
    """

    def __init__(self, model: RobotParams, zero: Any = 0.0) -> None:
        self.reset(model, zero)

    def reset(self, model: RobotParams | None = None, zero: Any = 0.0) -> None:
        self.y1 = self.d1 = self.y2 = self.d2 = zero
        self.i1 = self.i2 = self.w1 = self.w2 = zero
        self.tau = (zero, zero)
        if model is not None:
            self.theta = tuple(zero + x for x in nominal_theta(model))
        self.filt = (zero,) * 8
        self.primed = False
        self.sigma: tuple[Any, ...] | None = None   # (v, w, tanh features) of adapt()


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
    upd = run & follow & _not(restart)
    # speed channel: v' = w2 + d2
    y2p = st.y2 + dt * (st.w2 + st.d2)
    e2 = v - y2p
    # distance channel: h1'' = w1 + d1
    y1p = st.y1 + dt * (st.w1 + st.d1)
    e1 = h_dot - y1p
    if run is True and upd is True:      # one robot, both channels updated
        st.y2, st.d2 = y2p + l1 * e2, st.d2 + l2 * e2
        st.y1, st.d1 = y1p + l1 * e1, st.d1 + l2 * e1
        return
    st.y2 = ops.where(run, y2p + l1 * e2, v)
    st.d2 = ops.where(run, st.d2 + l2 * e2, st.d2)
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

def adapt_constants(get: Callable[[Callable[[LawConfig, RobotParams], float]], Any]
                    ) -> SimpleNamespace:
    """The constants of :func:`adaptive_torque` and :func:`adapt`, computed once: ``get(fn)``
    evaluates ``fn(law_config, model)`` (a float for one robot, a column for a batch)."""
    k = SimpleNamespace(
        hr=get(lambda c, p: 0.5 * p.r), c=get(lambda c, p: p.c), d=get(lambda c, p: p.d),
        dd=get(lambda c, p: p.d * p.d), b=get(lambda c, p: p.b),
        bb2=get(lambda c, p: 2.0 * p.b * p.b), im2=get(lambda c, p: 2.0 * p.I_m),
        inv_r=get(lambda c, p: 1.0 / p.r), inv_eps=get(lambda c, p: 1.0 / c.coulomb_speed),
        lam=get(lambda c, p: c.adapt_filter), gamma=get(lambda c, p: c.adapt_gain))
    k.s2 = tuple(get(_entry(lambda c, p: scales_of(c, p), i, 2)) for i in range(6))
    k.low = tuple(get(_entry(lambda c, p: theta_bounds(c, p)[0], i)) for i in range(6))
    k.high = tuple(get(_entry(lambda c, p: theta_bounds(c, p)[1], i)) for i in range(6))
    return k


def _entry(fn: Callable[[LawConfig, RobotParams], tuple[float, ...]], i: int, power: int = 1
           ) -> Callable[[LawConfig, RobotParams], float]:
    """``(c, p) -> fn(c, p)[i] ** power``."""
    return lambda c, p: fn(c, p)[i] ** power


def adaptive_torque(st: LawState, k: Any, ops: Any, u0: Any, u1: Any, v: Any, w: Any
                    ) -> tuple[Any, Any]:
    """``tau = Y(u, nu) theta^`` (``k``: :func:`adapt_constants`), evaluated as
    ``tau_r,l = r/2 F +- c M + I_w u_r,l + f_v nu_r,l + f_c tanh(nu_r,l / eps)`` with
    ``a = (r/2 (u_r + u_l), c (u_r - u_l))`` and ``nu = (v +- b w) / r``."""
    m_c, m_w, i_c, i_w, f_v, f_c = st.theta
    a_v = k.hr * (u0 + u1)
    a_w = k.c * (u0 - u1)
    bw = k.b * w
    nu_r, nu_l = (v + bw) * k.inv_r, (v - bw) * k.inv_r
    if st.sigma is None or st.sigma[0] is not v or st.sigma[1] is not w:
        s_r, s_l = ops.tanh(k.inv_eps * nu_r), ops.tanh(k.inv_eps * nu_l)
    else:  # computed by adapt() for this measurement
        s_r, s_l = st.sigma[2], st.sigma[3]
    c_r, c_l = bias_torques(m_c * k.d, k.hr, k.c, v, w)
    hf = k.hr * ((m_c + 2.0 * m_w) * a_v)
    cm = k.c * ((i_c + m_c * k.dd + m_w * k.bb2 + k.im2) * a_w)
    return (hf + cm + c_r + i_w * u0 + f_v * nu_r + f_c * s_r,
            hf - cm + c_l + i_w * u1 + f_v * nu_l + f_c * s_l)


def adapt(st: LawState, k: Any, ops: Any, dt: Any, v: Any, w: Any, hold: Any) -> None:
    """One estimator step at the measurement ``(v, w)``, with the torque sent last step
    (``st.tau``) held over the period in between; no update where ``hold`` (saturated).

    The filtered signals ``(v, w, w^2, v w, tanh(nu_r/eps), tanh(nu_l/eps), tau_r, tau_l)``
    give the filtered regressor (wheel rates and accelerations are linear in ``v``, ``w``, so
    their filtered values follow from those of ``v`` and ``w``); the prediction error
    ``e = tau_f - Y_f theta^`` enters as ``Y_f^T e`` column by column, with
    ``e_s = e_r + e_l``, ``e_d = e_r - e_l``.
    """
    b, inv_r, lam, c, hr, d = k.b, k.inv_r, k.lam, k.c, k.hr, k.d
    bw = b * w
    s_r = ops.tanh(k.inv_eps * ((v + bw) * inv_r))
    s_l = ops.tanh(k.inv_eps * ((v - bw) * inv_r))
    st.sigma = (v, w, s_r, s_l)
    tau_r, tau_l = st.tau
    primed = st.primed
    if primed is False:
        st.filt = (v, w, w * w, v * w, s_r, s_l, tau_r, tau_l)
        st.primed = True
        return
    g = lam * dt
    fv, fw, fww, fvw, fsr, fsl, ftr, ftl = st.filt
    fv = fv + g * (v - fv)
    fw = fw + g * (w - fw)
    fww = fww + g * (w * w - fww)
    fvw = fvw + g * (v * w - fvw)
    fsr = fsr + g * (s_r - fsr)
    fsl = fsl + g * (s_l - fsl)
    ftr = ftr + g * (tau_r - ftr)
    ftl = ftl + g * (tau_l - ftl)
    st.filt = (fv, fw, fww, fvw, fsr, fsl, ftr, ftl)
    a_v, a_w = lam * (v - fv), lam * (w - fw)          # filtered accelerations
    ba, bf = b * a_w, b * fw
    acc_r, acc_l = (a_v + ba) * inv_r, (a_v - ba) * inv_r
    nfr, nfl = (fv + bf) * inv_r, (fv - bf) * inv_r
    m_c, m_w, i_c, i_w, f_v, f_c = st.theta
    # regressor pieces: tau_r,l = hr F +- c M + ...
    p_mc = hr * (a_v - d * fww)                   # m_c: hr (a_v - d w^2) +- c (d^2 a_w + d vw)
    q_mc = c * (k.dd * a_w + d * fvw)
    p_mw = 2.0 * hr * a_v                         # m_w: hr 2 a_v +- c 2 b^2 a_w
    q_ic = c * a_w                                # I_c: +- c a_w
    q_mw = k.bb2 * q_ic
    hf = m_c * p_mc + m_w * p_mw
    cm = m_c * q_mc + m_w * q_mw + (i_c + k.im2) * q_ic   # + the known 2 c I_m a_w
    e_r = ftr - (hf + cm + i_w * acc_r + f_v * nfr + f_c * fsr)
    e_l = ftl - (hf - cm + i_w * acc_l + f_v * nfl + f_c * fsl)
    e_s, e_d = e_r + e_l, e_r - e_l
    s0, s1, s2, s3, s4, s5 = k.s2
    norm = 1.0 + 2.0 * (s0 * (p_mc * p_mc + q_mc * q_mc) + s1 * (p_mw * p_mw + q_mw * q_mw)
                        + s2 * q_ic * q_ic) + s3 * (acc_r * acc_r + acc_l * acc_l) \
        + s4 * (nfr * nfr + nfl * nfl) + s5 * (fsr * fsr + fsl * fsl)
    step = k.gamma * dt / norm
    low, high, clip = k.low, k.high, ops.clip
    new = (clip(m_c + step * s0 * (p_mc * e_s + q_mc * e_d), low[0], high[0]),
           clip(m_w + step * s1 * (p_mw * e_s + q_mw * e_d), low[1], high[1]),
           clip(i_c + step * s2 * (q_ic * e_d), low[2], high[2]),
           clip(i_w + step * s3 * (acc_r * e_r + acc_l * e_l), low[3], high[3]),
           clip(f_v + step * s4 * (nfr * e_r + nfl * e_l), low[4], high[4]),
           clip(f_c + step * s5 * (fsr * e_r + fsl * e_l), low[5], high[5]))
    if primed is not True:
        # robots not primed yet (per-robot mask): their filters start at this measurement,
        # their estimates wait for the next one
        start = (v, w, w * w, v * w, s_r, s_l, tau_r, tau_l)
        st.filt = tuple(ops.where(primed, f, s) for f, s in zip(st.filt, start, strict=True))
        hold = ops.not_(primed) if hold is False else hold | ops.not_(primed)
        st.primed = True
    if hold is False:
        st.theta = new
    elif hold is not True:
        st.theta = tuple(ops.where(hold, old, n) for old, n in zip(st.theta, new, strict=True))


# --- anti-windup: the leak, the projection of the observers, the bounds ------------------------

def leak(st: LawState, nominal: tuple[Any, ...], ops: Any, factor: Any, hold: Any) -> None:
    """Where ``hold``: the estimates a fraction ``factor = min(1, T / leak_time)`` of the way
    back to the model's ``nominal`` values, the disturbance estimates and integrals the same
    fraction towards zero (a first-order leak with the time constant ``leak_time``)."""
    if hold is False:
        return
    keep = 1.0 - factor
    theta = tuple(t + factor * (n - t) for t, n in zip(st.theta, nominal, strict=True))
    d1, d2, i1, i2 = keep * st.d1, keep * st.d2, keep * st.i1, keep * st.i2
    if hold is True:
        st.theta, st.d1, st.d2, st.i1, st.i2 = theta, d1, d2, i1, i2
        return
    st.theta = tuple(ops.where(hold, n, t) for n, t in zip(theta, st.theta, strict=True))
    st.d1, st.d2 = ops.where(hold, d1, st.d1), ops.where(hold, d2, st.d2)
    st.i1, st.i2 = ops.where(hold, i1, st.i1), ops.where(hold, i2, st.i2)


def observer_bounds(model: RobotParams, lead: float, wheel_torque: float
                    ) -> tuple[float, float]:
    """``(d1_max, d2_max)``: the largest disturbances (m/s^2) the torque budget could ever
    produce on the linearised outputs, and so the projection of the observers' estimates. Both
    wheels at ``wheel_torque`` give the forward acceleration ``2 T / (r m)``; opposite, the
    yaw acceleration ``2 T b / (r I_o)``, which moves ``P_l`` across the path at ``|d + L|``
    times it: ``d2_max = 2 T / (r m)``, ``d1_max = d2_max + |d + L| 2 T b / (r I_o)`` (the
    model's mass and inertia)."""
    forward = 2.0 * wheel_torque / (model.r * model.m)
    yaw = 2.0 * wheel_torque * model.b / (model.r * model.I_o)
    return forward + abs(lead) * yaw, forward


def project(st: LawState, ops: Any, d1_max: Any, d2_max: Any) -> None:
    """The disturbance estimates clipped to ``+-d_max`` (:func:`observer_bounds`)."""
    st.d1 = ops.clip(st.d1, -d1_max, d1_max)
    st.d2 = ops.clip(st.d2, -d2_max, d2_max)


def at_bounds(theta: tuple[float, ...], low: tuple[float, ...], high: tuple[float, ...]
              ) -> tuple[str, ...]:
    """The names of the estimates at a bound of their box (one robot; the friction
    coefficients only at their upper bound: zero friction is the model)."""
    out = []
    for i, (name, value, lo, hi) in enumerate(zip(PARAM_NAMES, theta, low, high, strict=True)):
        if value >= hi * (1.0 - 1e-9) or (i < 4 and value <= lo * (1.0 + 1e-9)):
            out.append(name)
    return tuple(out)


def scales_of(cfg: LawConfig, model: RobotParams) -> tuple[float, ...]:
    """``Gamma = diag(scale^2)``: each inertial parameter's model value; for the friction
    coefficients a tenth of their bound (a friction regressor, ``nu`` up to ~10 rad/s, is
    much larger than an inertial one, which is an acceleration)."""
    return (model.m_c, model.m_w, model.I_c, model.I_w, 0.1 * cfg.max_viscous,
            0.1 * cfg.max_coulomb)
