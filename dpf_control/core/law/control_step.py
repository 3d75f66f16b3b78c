"""One control step of the dynamic laws, written once for one robot (floats) and a batch (arrays).

:class:`~dpf_control.core.law.controller.Controller` calls these functions with plain floats and
:data:`~dpf_control.core.law.ops.FLOAT_OPS`,
:class:`~dpf_control.core.law.batch_controller.BatchController` with arrays of one value per robot
and :data:`~dpf_control.core.law.ops.ARRAY_OPS`; the controllers keep only what differs (path
lookups, state, invalid input, output). What the laws are is in the module docstring of
:mod:`dpf_control.core.law.controller`; the linearisation is
:mod:`dpf_control.core.law.decoupling`, the robust and adaptive parts
:mod:`dpf_control.core.law.robust`.

* :func:`follow_regime`: the switch between ``follow`` and ``align`` (hysteresis).
* :func:`follow_accelerations`: wheel accelerations ``u`` of path following. ``follow``: Type IV
  (eqs. 27-33), ``u = Phi^-1 (w - b)`` with the distance loop ``w_1 = -k_d h_1' - k_p sat(h_1)``
  (eq. 32, :func:`distance_command`) and the speed loop ``w_2`` (eq. 33,
  :func:`speed_command`); ``align``: outputs ``(v, phi)`` with
  ``phi'' = -k_hd phi' - k_hp wrap(phi - phi_d)`` (:func:`heading_command`).
* :func:`track_accelerations`: trajectory tracking (Type I, eqs. 18-23) with the speed bound.
* :func:`torques`: the computed torque ``tau = H u + C(nu)`` (or the adaptive ``Y theta^``),
  scaled together to the torque limit.

Every gain or model value comes from :func:`loop_constants` (a float each for one robot, a
column for a batch).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from types import SimpleNamespace
from typing import Any, NamedTuple

import numpy as np

from dpf_control.core.law import robust
from dpf_control.core.law.decoupling import computed_torque, signed_distance_rows, solve2_terms
from dpf_control.core.law.envelope import speed_envelope
from dpf_control.core.paths.geometry import wrap_angle
from dpf_sim.model import reduced_inertia

Value = Any
"""A float (one robot) or a numpy array (one value per robot)."""
Mask = Any
"""A bool (one robot, or the same for all) or a numpy bool array."""


def _flag(value: Mask) -> Mask:
    """A per-robot flag as ``False`` when no robot has it (the step then skips that part)."""
    if isinstance(value, np.ndarray):
        return value if bool(value.any()) else False
    return bool(value)


def loop_constants(get: Callable[[Callable[[Any], float]], Value]) -> SimpleNamespace:
    """The gains and model values of :class:`~dpf_control.core.law.controller.ControllerConfig` the
    step uses, computed once: ``get(fn)`` evaluates ``fn(config)`` (a float for one robot, a
    column for a batch)."""
    return SimpleNamespace(
        k_p=get(lambda c: c.gains.k_p), k_d=get(lambda c: c.gains.k_d),
        k_v=get(lambda c: c.gains.k_v), k_heading_p=get(lambda c: c.gains.k_heading_p),
        k_heading_d=get(lambda c: c.gains.k_heading_d), k_stop=get(lambda c: c.gains.k_stop),
        speed_accel_max=get(lambda c: c.gains.speed_accel_max),
        distance_accel_max=get(lambda c: c.gains.distance_accel_max),
        scheduled=_flag(get(lambda c: math.isfinite(c.gains.distance_accel_max))),
        speed_bounded=_flag(get(lambda c: math.isfinite(c.gains.speed_accel_max))),
        sqrt_k_stop=get(lambda c: math.sqrt(c.gains.k_stop)),
        direction=get(lambda c: c.direction), e=get(lambda c: c.lead),
        half_r=get(lambda c: 0.5 * c.model.r), c=get(lambda c: c.model.c),
        ec=get(lambda c: c.lead * c.model.c),
        mcd=get(lambda c: c.model.m_c * c.model.d),
        h11=get(lambda c: reduced_inertia(c.model)[0]),
        h12=get(lambda c: reduced_inertia(c.model)[1]),
        r=get(lambda c: c.model.r),
        sum_per_accel=get(lambda c: 2.0 * sum(reduced_inertia(c.model)) / c.model.r),
        torque_limit=get(lambda c: c.torque_limit), max_speed=get(lambda c: c.max_speed),
        cos_enter=get(lambda c: math.cos(c.follow_enter_angle)),
        cos_exit=get(lambda c: math.cos(c.follow_exit_angle)),
        sin_approach=get(lambda c: math.sin(c.approach_angle)),
        approach_angle=get(lambda c: c.approach_angle),
        approach_distance=get(lambda c: c.approach_distance))


class Regimes(NamedTuple):
    """Which robots run ``follow`` (Type IV) and which ``align`` in this step."""

    follow: Mask
    """Per robot: in ``follow`` (else ``align``)."""
    any_follow: bool
    """Some robot is in ``follow`` (only the regimes some robot is in are computed)."""
    any_align: bool


class Motion(NamedTuple):
    """The robot's heading and twist, and its heading against the path."""

    phi: Value
    v: Value
    w: Value
    cos_psi: Value
    """``cos psi``: the heading (``-X`` when reversing) against the path tangent."""


class PathFrame(NamedTuple):
    """The path at the projection of ``P_l``: signed distance (left positive), curvature,
    unit tangent and left normal."""

    h: Value
    kappa: Value
    tx: Value
    ty: Value
    nx: Value
    ny: Value


class SpeedTarget(NamedTuple):
    """What the speed loop aims at: the desired speed, the speed plan here (``(v_lim, u)``,
    or ``None``), and the end stop (``stopping``: on the last segment with ``stop_at_end``;
    ``remaining``: the arc length left on it)."""

    v_d: Value
    plan: tuple[Value, Value] | None
    stopping: Mask
    remaining: Value
    overspeed: Value | None = None
    """Faster than the reference, brake at least at ``v' = -overspeed (|v| - |v_ref|)``
    (1/s; ``None``: the speed loop alone), e.g. after the floor turned out worse than planned
    for."""


LawInputs = tuple[robust.LawState, Any, Value, Mask, Mask, Mask, Mask]
"""What the robust laws' outer-loop corrections need (:mod:`dpf_control.core.law.robust`):
``(state, gains, dt, hold, restart, integral, dob)``. ``hold``: no observer or integral update
(torques at the limit last step, invalid input); ``restart``: the distance observer restarts at
the measurement (the segment changed, or ``follow`` was not the regime last step);
``integral``, ``dob``: the parts of the law in use (``False``, ``True`` or per-robot masks).
A plain tuple (as the results below): its parts are the law's state and constants, which
the bundles above do not name.
"""


def desired_speed(k: Any, v_desired: Value, ops: Any) -> Value:
    """``v_d``: the desired speed clamped to ``+-max_speed``; one against the direction of
    travel set by ``L`` is 0 (the platform stops on the path)."""
    v_d = ops.maximum(-k.max_speed, ops.minimum(k.max_speed, v_desired))
    return ops.where(v_d * k.direction < 0.0, 0.0, v_d)


# --- path following ----------------------------------------------------------------------------

def follow_regime(k: Any, following: Mask, align: Value, kappa: Value, h: Value, ops: Any
                  ) -> Mask:
    """The regime after this measurement (``True``: ``follow``, ``False``: ``align``).

    ``align = cos psi``, the heading against the path direction. ``follow`` is left when
    ``cos psi < cos(follow_exit_angle)`` or ``P_l`` is near the arc's centre
    (``|1 - k h| < 0.2``, where the distance's Hessian blows up), and entered again when
    ``cos psi >= cos(follow_enter_angle)`` away from the centre.
    """
    near = abs(1.0 - kappa * h) < 0.2
    # where(following, not (leave), enter) in operators that bools and bool arrays share
    # (x ^ True is "not x"): no function call on the scalar path
    stay = following & (((align < k.cos_exit) | near) ^ True)
    return stay | ((following ^ True) & (align >= k.cos_enter) & (near ^ True))


def distance_command(k: Any, h: Value, h_dot: Value, v_ref: Value, ops: Any) -> Value:
    """``w_1 = -k_d h_1' - k_p sat(h_1, h_max)`` (eq. 32) with the approach limit
    ``h_max = k_d max(|v_ref|, 0.2) sin(approach_angle) / k_p``; beyond the offset where
    ``k_p |h_1|`` reaches ``distance_accel_max`` the gains are scheduled down to
    ``k_p = distance_accel_max / |h_1|``, the damping ratio kept
    (:mod:`dpf_control.core.law.gains`; none with the paper's ``.inf``)."""
    k_p, k_d = k.k_p, k.k_d
    if k.scheduled is not False:      # (False: the paper's, whose step pays nothing for it)
        k_p = ops.minimum(k_p, k.distance_accel_max / ops.maximum(abs(h), 1e-9))
        k_d = k_d * (k_p / k.k_p) ** 0.5
    h_max = k_d * ops.maximum(abs(v_ref), 0.2) * k.sin_approach / k_p
    return -k_d * h_dot - k_p * ops.maximum(-h_max, ops.minimum(h_max, h))


def speed_command(k: Any, v_ref: Value, v: Value, remaining: Value, stopping: Mask, ops: Any,
                  feedforward: Value = 0.0, capped: Mask = False, ceiling: Value = 0.0
                  ) -> Value:
    """``v'`` demanded: the first-order speed loop ``k_v (v_ref - v)`` (eq. 33), bounded to
    ``+-speed_accel_max`` (:mod:`dpf_control.core.law.gains`), plus the plan's
    ``feedforward``, at most ``ceiling`` (in the direction of travel) where ``capped``, and
    where ``stopping`` (last segment, ``stop_at_end``) at most the critically damped end stop
    ``k_stop s_rem - 2 sqrt(k_stop) v``."""
    sign = k.direction
    accel = k.k_v * (v_ref - v)
    if k.speed_bounded is not False:  # (an infinite bound, the paper's, leaves it as it is)
        accel = ops.maximum(-k.speed_accel_max, ops.minimum(k.speed_accel_max, accel))
    accel = accel + feedforward
    if capped is not False:
        accel = ops.where(capped, sign * ops.minimum(sign * accel, sign * ceiling), accel)
    if stopping is not False:
        stop = sign * k.k_stop * remaining - 2.0 * k.sqrt_k_stop * v
        accel = ops.where(stopping, sign * ops.minimum(sign * accel, sign * stop), accel)
    return accel


def plan_feedforward(k: Any, v_lim: Value, u_plan: Value, bind: Mask, tx: Value, ty: Value,
                     vx: Value, vy: Value, kappa: Value, h: Value, v: Value, ops: Any
                     ) -> tuple[Value, Mask, Value]:
    """``(feedforward, capped, ceiling)`` for :func:`speed_command` from the speed plan.

    Where the plan binds (``v_lim < |v_d|``) the reference ``v_lim(s)`` is tracked with the
    feedforward of its rate, ``d/dt v_ref = sigma (dv_lim/ds) s'`` with ``dv_lim/ds = u / v_lim``
    and ``s' = t.P_l' / (1 - k h)``; faster than the plan with ``v_d`` below it, ``v'`` is at
    most the plan-tracking one (``capped``: brake at least as the plan does).
    """
    sign = k.direction
    capped = ops.not_(bind) & (v_lim < sign * v)
    if bind is False and capped is False:
        return 0.0, False, 0.0
    s_dot = (tx * vx + ty * vy) / (1.0 - kappa * h)
    rate = sign * u_plan * s_dot / v_lim
    return ops.where(bind, rate, 0.0), capped, k.k_v * (sign * v_lim - v) + rate


def heading_command(k: Any, tx: Value, ty: Value, h: Value, phi: Value, w: Value, ops: Any
                    ) -> Value:
    """``align``: ``phi'' = -k_hd w - k_hp wrap(phi - phi_d)`` towards the approach direction
    ``phi_d = theta_path - approach_angle tanh(h_1 / approach_distance)``."""
    sign = k.direction
    theta = ops.arctan2(sign * ty, sign * tx)
    phi_d = theta - k.approach_angle * ops.tanh(h / k.approach_distance)
    return -k.k_heading_d * w - k.k_heading_p * wrap_angle(phi - phi_d)


def follow_accelerations(k: Any, ops: Any, *, regimes: Regimes, point: tuple[Any, ...],
                         motion: Motion, frame: PathFrame, speed: SpeedTarget,
                         law: LawInputs | None = None, det_tol: float | None = None
                         ) -> tuple[Value, Value, Value, Value, Value]:
    """``(u_0, u_1, det, h_1', v_ref)``: the wheel accelerations of path following in the
    regime ``follow`` (per robot), the determinant of the decoupling matrix in use, and the
    speed reference (``v_d``, or the speed plan where lower).

    ``point``: ``P_l`` and its derivatives, ``(x_l, y_l, vx, vy, Ju, a0)`` of
    :func:`~dpf_control.core.law.decoupling.reference_point`; ``law``: the robust law's
    inputs, or None for the paper's law; ``det_tol``: as
    :func:`~dpf_control.core.law.decoupling.solve2_terms` (a float raises
    :class:`~dpf_control.core.law.decoupling.SingularError`)."""
    follow, any_follow, any_align = regimes
    _, _, vx, vy, ju, a0 = point
    phi, v, w, align = motion
    v_d, plan, stopping, remaining, overspeed = speed
    h, kappa, tx, ty, nx, ny = frame
    sign, hr = k.direction, k.half_r
    h_dot = nx * vx + ny * vy
    v_ref: Value = v_d
    bind: Mask = False
    if plan is not None:
        v_lim, u_plan = plan
        bind = v_lim < sign * v_d
        v_ref = ops.where(bind, sign * v_lim, v_d)
    c1: Value = 0.0
    c2: Value = 0.0
    if law is not None:
        # the robust law's (dw_1, dw_2): observers advanced, then integrals and -d^
        st, gains, dt, hold, restart, integral, dob = law
        if dob is not False:
            dob_hold = hold if dob is True else hold | ops.not_(dob)
            robust.observe(st, gains, ops, dt, h_dot, v, follow, restart, dob_hold)
        c1, c2 = robust.outer(st, gains, ops, dt, h, v_ref - v, follow, hold, integral, dob)
    u0 = u1 = det = w1 = w2 = w2a = None
    if any_follow:
        row0, row1, b1, _ = signed_distance_rows(nx, ny, tx, ty, kappa, h, ju, a0, vx, vy)
        w1 = distance_command(k, h, h_dot, v_ref, ops)
        feedforward: Value = 0.0
        capped: Mask = False
        ceiling: Value = 0.0
        if plan is not None:
            feedforward, capped, ceiling = plan_feedforward(k, v_lim, u_plan, bind, tx, ty, vx,
                                                            vy, kappa, h, v, ops)
        w2 = speed_command(k, v_ref, v, remaining, stopping, ops, feedforward, capped, ceiling)
        if overspeed is not None:
            brake = overspeed * (v_ref - v)          # (v_ref carries the direction's sign)
            w2 = ops.where(sign * (v - v_ref) > 0.0, sign * ops.minimum(sign * w2, sign * brake),
                           w2)
        if law is not None:
            w1, w2 = w1 + c1, w2 + c2
        u0, u1, det = solve2_terms(row0, row1, hr, hr, w1 - b1, w2, det_tol)
    if any_align:
        w_phi = heading_command(k, tx, ty, h, phi, w, ops)
        w2a = speed_command(k, v_ref * ops.maximum(align, 0.0), v, remaining, stopping, ops)
        if law is not None:
            w2a = w2a + c2
        ua0, ua1, det_a = solve2_terms(hr, hr, k.c, -k.c, w2a, w_phi, det_tol)
        if any_follow:
            u0, u1 = ops.where(follow, u0, ua0), ops.where(follow, u1, ua1)
            det = ops.where(follow, det, det_a)
        else:
            u0, u1, det = ua0, ua1, det_a
    if law is not None:
        if not any_follow:
            robust.remember(st, 0.0 + c1, w2a)
        elif not any_align:
            robust.remember(st, w1, w2)
        else:
            robust.remember(st, ops.where(follow, w1, 0.0 + c1), ops.where(follow, w2, w2a))
    return u0, u1, det, h_dot, v_ref


# --- trajectory tracking -----------------------------------------------------------------------

def bound_speed(k: Any, u0: Value, u1: Value, v: Value, dt: Value, ops: Any
                ) -> tuple[Value, Value]:
    """Wheel accelerations with the forward acceleration ``v' = r/2 (u_r + u_l)`` limited so
    that ``|v|`` does not pass ``max_speed`` within ``dt`` (none for ``dt <= 0``); the yaw
    acceleration ``w' = c (u_r - u_l)`` is kept. (Type I's error feedback would otherwise drive
    faster than any reference to catch up with it.)"""
    if not ops.array and dt <= 0.0:
        return u0, u1
    hr, cap = k.half_r, k.max_speed
    accel = hr * (u0 + u1)
    bounded = ops.minimum((cap - v) / dt, ops.maximum((-cap - v) / dt, accel))
    keep = (dt <= 0.0) | (bounded == accel)
    if keep is True:
        return u0, u1
    total, diff = bounded / hr, u0 - u1
    return ops.where(keep, u0, 0.5 * (total + diff)), ops.where(keep, u1, 0.5 * (total - diff))


def track_accelerations(k: Any, ops: Any, ju: tuple[Value, Value, Value, Value],
                        a0: tuple[Value, Value], x_l: Value, y_l: Value, vx: Value, vy: Value,
                        v: Value, v_d: Value, dt: Value, ref: tuple[Value, Value, Value, Value],
                        kappa: Value, moving: Mask, det_tol: float | None
                        ) -> tuple[Value, Value, Value, Value]:
    """Type I: ``P_l`` tracks the point ``ref = (x_d, y_d, t_x, t_y)`` moving at ``v_d`` along
    the path (at rest unless ``moving``), ``e'' + k_d e' + k_p e = 0`` on each axis with the
    reference's acceleration ``k v_d^2 n`` as feedforward; ``u = Ju^-1 (w - a0)``, then
    :func:`bound_speed`. Returns ``(u_0, u_1, det, |e|)``."""
    xd, yd, tx, ty = ref
    vx_d, vy_d = ops.where(moving, v_d * tx, 0.0), ops.where(moving, v_d * ty, 0.0)
    kappa = ops.where(moving, kappa, 0.0)
    ax_d, ay_d = -kappa * v_d * v_d * ty, kappa * v_d * v_d * tx
    ex, ey = xd - x_l, yd - y_l
    w1 = ax_d + k.k_d * (vx_d - vx) + k.k_p * ex
    w2 = ay_d + k.k_d * (vy_d - vy) + k.k_p * ey
    ju00, ju01, ju10, ju11 = ju
    u0, u1, det = solve2_terms(ju00, ju01, ju10, ju11, w1 - a0[0], w2 - a0[1], det_tol)
    u0, u1 = bound_speed(k, u0, u1, v, dt, ops)
    return u0, u1, det, ops.hypot(ex, ey)


# --- the inner loop ----------------------------------------------------------------------------

def torques(k: Any, ops: Any, u0: Value, u1: Value, v: Value, w: Value, adaptive: Mask,
            law_state: robust.LawState | None, law_constants: Any, usable: Mask = True,
            limit: Value | None = None, envelope: Value | None = None,
            brake_first: bool = False) -> tuple[Value, Value, Mask, Mask]:
    """``(tau_r, tau_l, saturated, ok)``: the computed torque ``tau = H u + C(nu)`` of the
    model (section 2.2), or where ``adaptive`` the adaptive law's ``Y(u, nu) theta^``, scaled
    down together (direction kept) to ``torque_limit`` (or ``limit``: the step's traction
    limit, :func:`~dpf_control.core.law.traction.wheel_limit`). ``envelope``: the period over
    which the speed must stay within ``max_speed``
    (:func:`~dpf_control.core.law.envelope.speed_envelope`, before the scaling; ``None``:
    none). ``brake_first``: torques over the limit that brake (``(tau_r + tau_l) v < 0``) keep
    their common part (at most the limit) and the difference is scaled into what is left
    (braking is what a robot too fast for the floor needs first). Non-finite torques, and
    those where not ``usable`` (a singular decoupling matrix), are zero, not ``ok`` and count
    as saturated."""
    if adaptive is True:
        assert law_state is not None, 'an adaptive law needs its state'
        tau_r, tau_l = robust.adaptive_torque(law_state, law_constants, ops, u0, u1, v, w)
    else:
        tau_r, tau_l = computed_torque(k.h11, k.h12, k.mcd, k.half_r, k.c, u0, u1, v, w)
        if adaptive is not False:
            assert law_state is not None, 'an adaptive law needs its state'
            ta_r, ta_l = robust.adaptive_torque(law_state, law_constants, ops, u0, u1, v, w)
            tau_r, tau_l = ops.where(adaptive, ta_r, tau_r), ops.where(adaptive, ta_l, tau_l)
    if envelope is not None:
        tau_r, tau_l = speed_envelope(k, ops, tau_r, tau_l, v, w, envelope)
    if limit is None:
        limit = k.torque_limit
    peak = ops.maximum(abs(tau_r), abs(tau_l))
    ok = ops.isfinite(tau_r) & ops.isfinite(tau_l) & usable
    over = peak > limit
    if ok is True and over is False:
        return tau_r, tau_l, False, True
    scale = limit / ops.maximum(peak, limit)     # 1 unless over (never a division by zero)
    scaled_r, scaled_l = tau_r * scale, tau_l * scale
    if brake_first:
        common, half = 0.5 * (tau_r + tau_l), 0.5 * (tau_r - tau_l)
        braking = common * v < 0.0
        common = ops.maximum(-limit, ops.minimum(limit, common))
        room = limit - abs(common)
        half = ops.maximum(-room, ops.minimum(room, half))
        scaled_r = ops.where(braking, common + half, scaled_r)
        scaled_l = ops.where(braking, common - half, scaled_l)
    tau_r = ops.where(ok, ops.where(over, scaled_r, tau_r), 0.0)
    tau_l = ops.where(ok, ops.where(over, scaled_l, tau_l), 0.0)
    return tau_r, tau_l, ops.not_(ok) | over, ok
