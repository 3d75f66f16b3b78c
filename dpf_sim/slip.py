"""Wheels that slide: the hybrid stick/slip integration of the slip model (``PlantOptions.slip``).

The state grows to ten entries (:data:`dpf_sim.model.SLIP_STATE_NAMES`):

    (x_c, y_c, phi, theta_r, theta_l, theta_r', theta_l', sigma_r, sigma_l, s)

the seven of eq. (12) (``theta_i'`` the wheels' own rates) and the slip speeds of the
contacts: ``sigma_i = u -+ b w - r theta_i'`` (m/s; the velocity of the wheel's contact point
over the floor, forward: positive while the wheel skids, negative while it spins) and ``s``,
the lateral speed of ``P_o`` (``v_lat``). The chassis twist is then
``u = (r (theta_r' + theta_l') + sigma_r + sigma_l) / 2``,
``w = (r (theta_r' - theta_l') + sigma_r - sigma_l) / (2 b)``. With the three slips zero the
state is a rolling one, and a seven-entry state is taken as rolling.

Friction law and dynamics: :mod:`dpf_sim.contact`. Each of the three contact directions
(longitudinal right, left, lateral) sticks or slides:

* **stick** while its slip is zero and the force it needs stays within its capacity
  ``mu N``: the slip stays exactly zero, the force is the constraint force;
* **slide** otherwise, with the kinetic force ``-mu N sign(slip)``; a direction starting to
  slide from zero slip gets ``mu N`` in the direction of the force it needed.

The forces at an instant (:func:`solve_mode`) are those of the box-constrained problem
``sigma' = a_0 + W f``: the stuck directions' forces make their ``sigma' = 0``; one that would
need more than its capacity slides (the worst first), one held at its capacity whose slip
would accelerate along the friction force sticks again; ``W`` is positive definite, so the
answer is unique.

**Integration** (:func:`slide`, used by :class:`~dpf_sim.integrate.Plant` and
:class:`~dpf_sim.integrate.BatchPlant` per substep). A substep that starts rolling with all
three forces within their capacities is the RK4 of eq. (12) without slip, bit for bit.
Otherwise the substep is integrated by RK4 on the ten-entry state with the mode (which
directions stick, the kinetic forces) fixed, the stuck forces solved at every stage; when a sliding
direction's slip changes sign in the step, the step is redone to the crossing (linear in the
slip, a quadratic residual), that slip is set to exactly zero (a wheel's residual goes into its
rate, the chassis keeping its twist), and the rest of the substep starts from a new mode: the
direction sticks if the force it needs fits, else slides the other way. At most
:data:`MAX_EVENTS` crossings per substep; a stuck direction's force is checked at the start of
each substep and after each crossing.

Everything here is written once for plain floats (one robot, :data:`FLOAT`) and numpy arrays
(a batch, :data:`ARRAY`), with the same operations in the same order (numpy's and ``math``'s
sines may differ in the last bit).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from types import SimpleNamespace
from typing import Any, NamedTuple

import numpy as np

from dpf_sim.contact import SlipConstants

MAX_EVENTS = 8
"""Most slip reversals located in one substep (the rest of it is then one step)."""
MODE_ITERATIONS = 8
"""Most changes of the stick/slide set when solving the contact forces at one instant."""

Value = Any   # a float, or an array of them (one per robot)


def _where(cond: bool, a: Value, b: Value) -> Value:
    return a if cond else b


FLOAT = SimpleNamespace(where=_where, any=bool, not_=lambda c: not c, sin=math.sin,
                        cos=math.cos, tanh=math.tanh, minimum=min)
"""Operations on plain floats (one robot)."""
ARRAY = SimpleNamespace(where=np.where, any=np.any, not_=np.logical_not, sin=np.sin,
                        cos=np.cos, tanh=np.tanh, minimum=np.minimum)
"""Operations on numpy arrays (a batch)."""


class Free(NamedTuple):
    """The motion at a state without contact forces: chassis speeds ``u``, ``w``, the net
    wheel torques ``t_r``, ``t_l`` (motor and bearing friction) and the slip accelerations
    ``a_r``, ``a_l``, ``a_t`` (the ``a_0`` of :mod:`dpf_sim.contact`)."""

    u: Value
    w: Value
    t_r: Value
    t_l: Value
    a_r: Value
    a_l: Value
    a_t: Value


def free_motion(k: SlipConstants, state: Sequence[Value], tau_r: Value, tau_l: Value,
                ops: Any) -> Free:
    """:class:`Free` at ``state`` (ten entries) with the (saturated) torques held."""
    om_r, om_l, sg_r, sg_l, s = state[5], state[6], state[7], state[8], state[9]
    r = k.r
    u = (r * (om_r + om_l) + sg_r + sg_l) * 0.5
    w = (r * (om_r - om_l) + sg_r - sg_l) * k.inv_2b
    t_r = tau_r - k.fv * om_r
    t_l = tau_l - k.fv * om_l
    if k.has_coulomb:
        t_r = t_r - k.fc * ops.tanh(k.coul_k * om_r)
        t_l = t_l - k.fc * ops.tanh(k.coul_k * om_l)
    q1 = (k.m * s + k.s_x * w) * w
    q2 = (k.s_y * w - k.m * u) * w
    q3 = -(k.s_y * s + k.s_x * u) * w
    du = k.g00 * q1 + k.g01 * q2 + k.g02 * q3
    ds = k.g01 * q1 + k.g11 * q2 + k.g12 * q3
    dw = k.g02 * q1 + k.g12 * q2 + k.g22 * q3
    r_iw, bdw = r * k.inv_iw, k.b * dw
    return Free(u, w, t_r, t_l, du + bdw - r_iw * t_r, du - bdw - r_iw * t_l, ds)


def rolling_holds(k: SlipConstants, state: Sequence[Value], tau_r: Value, tau_l: Value,
                  ops: Any) -> Value:
    """Whether a rolling ``state`` keeps rolling: the forces that make all three slip
    accelerations zero, ``f = -W^-1 a_0``, are all within their capacities."""
    a = free_motion(k, state, tau_r, tau_l, ops)
    f_r = -(k.v_rr * a.a_r + k.v_rl * a.a_l + k.v_rt * a.a_t)
    f_l = -(k.v_rl * a.a_r + k.v_ll * a.a_l + k.v_lt * a.a_t)
    f_t = -(k.v_rt * a.a_r + k.v_lt * a.a_l + k.v_tt * a.a_t)
    return (abs(f_r) <= k.cap_r) & (abs(f_l) <= k.cap_l) & (abs(f_t) <= k.cap_t)


class Mode(NamedTuple):
    """Which directions stick (``stick_*``), the forces of the others (``fixed_*``), and the
    inverse ``inv`` (row-major, nine entries) of the matrix whose rows are those of ``W`` for
    the stuck directions and unit rows for the others: the forces at a state are
    ``inv (rhs)`` with ``rhs = -a_0`` (stuck) or the fixed force."""

    stick_r: Value
    stick_l: Value
    stick_t: Value
    fixed_r: Value
    fixed_l: Value
    fixed_t: Value
    inv: tuple[Value, ...]


def _inverse(k: SlipConstants, stick: Sequence[Value], ops: Any) -> tuple[Value, ...]:
    """Inverse of ``A``: rows of ``W`` where stuck (``stick``: right, left, transverse), of
    the unit matrix elsewhere (adjugate)."""
    wh = ops.where
    s_r, s_l, s_t = stick
    a00, a01, a02 = wh(s_r, k.w_rr, 1.0), wh(s_r, k.w_rl, 0.0), wh(s_r, k.w_rt, 0.0)
    a10, a11, a12 = wh(s_l, k.w_rl, 0.0), wh(s_l, k.w_ll, 1.0), wh(s_l, k.w_lt, 0.0)
    a20, a21, a22 = wh(s_t, k.w_rt, 0.0), wh(s_t, k.w_lt, 0.0), wh(s_t, k.w_tt, 1.0)
    c00, c01, c02 = a11 * a22 - a12 * a21, a02 * a21 - a01 * a22, a01 * a12 - a02 * a11
    c10, c11, c12 = a12 * a20 - a10 * a22, a00 * a22 - a02 * a20, a02 * a10 - a00 * a12
    c20, c21, c22 = a10 * a21 - a11 * a20, a01 * a20 - a00 * a21, a00 * a11 - a01 * a10
    inv_det = 1.0 / (a00 * c00 + a01 * c10 + a02 * c20)
    return (c00 * inv_det, c01 * inv_det, c02 * inv_det, c10 * inv_det, c11 * inv_det,
            c12 * inv_det, c20 * inv_det, c21 * inv_det, c22 * inv_det)


def _forces(mode: Mode, a: Free, ops: Any) -> tuple[Value, Value, Value]:
    """Contact forces ``(F_r, F_l, L)`` at the free motion ``a`` in ``mode``."""
    wh = ops.where
    b0 = wh(mode.stick_r, -a.a_r, mode.fixed_r)
    b1 = wh(mode.stick_l, -a.a_l, mode.fixed_l)
    b2 = wh(mode.stick_t, -a.a_t, mode.fixed_t)
    i = mode.inv
    return (i[0] * b0 + i[1] * b1 + i[2] * b2, i[3] * b0 + i[4] * b1 + i[5] * b2,
            i[6] * b0 + i[7] * b1 + i[8] * b2)


def _slip_rates(k: SlipConstants, a: Free, f: tuple[Value, Value, Value]
                ) -> tuple[Value, Value, Value]:
    """``sigma' = a_0 + W f``."""
    f_r, f_l, f_t = f
    return (a.a_r + k.w_rr * f_r + k.w_rl * f_l + k.w_rt * f_t,
            a.a_l + k.w_rl * f_r + k.w_ll * f_l + k.w_lt * f_t,
            a.a_t + k.w_rt * f_r + k.w_lt * f_l + k.w_tt * f_t)


def _first(candidates: Sequence[Value], extents: Iterable[Value], ops: Any
           ) -> tuple[Value, Value, Value]:
    """One-hot choice among the three ``candidates`` (right, left, transverse): the one with
    the largest of the ``extents``."""
    not_ = ops.not_
    c_r, c_l, c_t = candidates
    e_r, e_l, e_t = extents
    p_r = c_r & (e_r >= e_l) & (e_r >= e_t)
    p_l = c_l & not_(p_r) & (e_l >= e_t)
    return p_r, p_l, c_t & not_(p_r) & not_(p_l)


def solve_mode(k: SlipConstants, state: Sequence[Value], tau_r: Value, tau_l: Value,
               ops: Any) -> Mode:
    """The contact mode at ``state``: sliding directions (non-zero slip) carry their kinetic
    force; the others stick unless the force they need exceeds their capacity (module
    docstring)."""
    wh, not_ = ops.where, ops.not_
    a = free_motion(k, state, tau_r, tau_l, ops)
    slips = (state[7], state[8], state[9])
    caps = (k.cap_r, k.cap_l, k.cap_t)
    stick = [sl == 0.0 for sl in slips]
    kinetic = [wh(sl > 0.0, -cap, cap) for sl, cap in zip(slips, caps, strict=True)]
    held = [st & not_(st) for st in stick]      # none at a bound yet
    bound = [0.0 * sl for sl in slips]
    for it in range(MODE_ITERATIONS):
        fixed = [wh(h, bd, kin) for h, bd, kin in zip(held, bound, kinetic, strict=True)]
        mode = Mode(*stick, *fixed, _inverse(k, stick, ops))  # type: ignore[call-arg]  # 3 + 3 + 1
        f = _forces(mode, a, ops)
        if it == MODE_ITERATIONS - 1:
            break
        excess = [wh(st, abs(fk) - cap, -math.inf)
                  for st, fk, cap in zip(stick, f, caps, strict=True)]
        over = [e > 0.0 for e in excess]
        any_over = over[0] | over[1] | over[2]
        g = _slip_rates(k, a, f)
        wrong = [h & (gk * bd > 0.0) & not_(any_over)
                 for h, gk, bd in zip(held, g, bound, strict=True)]
        if not ops.any(any_over | wrong[0] | wrong[1] | wrong[2]):
            break
        pick = _first(over, excess, ops)
        for j in range(3):
            bound[j] = wh(pick[j], wh(f[j] > 0.0, caps[j], -caps[j]), bound[j])
            held[j] = held[j] | pick[j]
            stick[j] = stick[j] & not_(pick[j])
        back = _first(wrong, (abs(gk) for gk in g), ops)
        for j in range(3):
            held[j] = held[j] & not_(back[j])
            stick[j] = stick[j] | back[j]
    return mode


def contact_forces(k: SlipConstants, state: Sequence[Value], tau_r: Value, tau_l: Value,
                   ops: Any) -> tuple[Value, Value, Value]:
    """The contact forces ``(F_r, F_l, L)`` (N, on the robot, in base_link) at ``state``."""
    return _forces(solve_mode(k, state, tau_r, tau_l, ops),
                   free_motion(k, state, tau_r, tau_l, ops), ops)


def derivative(k: SlipConstants, mode: Mode, state: Sequence[Value], tau_r: Value,
               tau_l: Value, ops: Any) -> list[Value]:
    """``x'`` of the ten-entry state in ``mode`` (stuck slips have exactly zero rate)."""
    wh = ops.where
    a = free_motion(k, state, tau_r, tau_l, ops)
    f = _forces(mode, a, ops)
    d_r, d_l, d_t = _slip_rates(k, a, f)
    u, w, phi = a.u, a.w, state[2]
    cs, sn = ops.cos(phi), ops.sin(phi)
    lat = state[9] + k.d * w
    r_iw = k.r * k.inv_iw
    return [u * cs - lat * sn, u * sn + lat * cs, w, state[5], state[6],
            a.t_r * k.inv_iw - r_iw * f[0], a.t_l * k.inv_iw - r_iw * f[1],
            wh(mode.stick_r, 0.0, d_r), wh(mode.stick_l, 0.0, d_l), wh(mode.stick_t, 0.0, d_t)]


def rk4(k: SlipConstants, mode: Mode, state: Sequence[Value], tau_r: Value, tau_l: Value,
        h: Value, ops: Any) -> list[Value]:
    """One classical RK4 step of length ``h`` (a float or one per robot) in ``mode``."""
    hh = 0.5 * h
    k1 = derivative(k, mode, state, tau_r, tau_l, ops)
    k2 = derivative(k, mode, [y + hh * d for y, d in zip(state, k1, strict=True)],
                    tau_r, tau_l, ops)
    k3 = derivative(k, mode, [y + hh * d for y, d in zip(state, k2, strict=True)],
                    tau_r, tau_l, ops)
    k4 = derivative(k, mode, [y + h * d for y, d in zip(state, k3, strict=True)],
                    tau_r, tau_l, ops)
    h6 = h / 6.0
    return [y + h6 * (d1 + 2.0 * d2 + 2.0 * d3 + d4)
            for y, d1, d2, d3, d4 in zip(state, k1, k2, k3, k4, strict=True)]


def _event_step(k: SlipConstants, st: list[Value], tau_r: Value, tau_l: Value, left: Value,
                locate: bool, ops: Any) -> tuple[list[Value], Value]:
    """One step over the time ``left`` in the mode at ``st``; with ``locate``, cut at the
    first slip reversal, that slip set to zero. Returns the new state and the time used."""
    wh = ops.where
    mode = solve_mode(k, st, tau_r, tau_l, ops)
    new = rk4(k, mode, st, tau_r, tau_l, left, ops)
    if not locate:
        return new, left
    before, after = st[7:10], new[7:10]
    cross = [(s0 != 0.0) & (s0 * s1 <= 0.0) for s0, s1 in zip(before, after, strict=True)]
    crossed = cross[0] | cross[1] | cross[2]
    if not ops.any(crossed):
        return new, left
    theta = [wh(c, s0 / wh(c, s0 - s1, 1.0), 2.0)
             for c, s0, s1 in zip(cross, before, after, strict=True)]
    used = wh(crossed, ops.minimum(ops.minimum(theta[0], theta[1]), theta[2]) * left, left)
    redo = rk4(k, mode, st, tau_r, tau_l, used, ops)
    new = [wh(crossed, a, b) for a, b in zip(redo, new, strict=True)]
    first = _first(cross, (-t for t in theta), ops)
    inv_r = 1.0 / k.r
    new[5] = wh(first[0], new[5] + new[7] * inv_r, new[5])   # the residual into the wheel
    new[6] = wh(first[1], new[6] + new[8] * inv_r, new[6])
    for j in range(3):
        new[7 + j] = wh(first[j], 0.0, new[7 + j])
    return new, used


def slide(k: SlipConstants, state: Sequence[Value], tau_r: Value, tau_l: Value, h: float,
          ops: Any) -> list[Value]:
    """Advance the ten-entry ``state`` by one substep ``h`` with the torques held, locating
    the slip reversals (module docstring). Returns the new state. With arrays, each step
    works on the robots with time left only (the same operations for each robot)."""
    st = list(state)
    if ops is FLOAT:
        left = h
        for event in range(MAX_EVENTS):
            if not left > 0.0:
                break
            st, used = _event_step(k, st, tau_r, tau_l, left, event < MAX_EVENTS - 1, ops)
            left = left - used
        return st
    index = np.arange(len(st[0]))
    rest = np.full(len(index), h)
    for event in range(MAX_EVENTS):
        if event:
            keep = rest > 0.0
            index, rest = index[keep], rest[keep]
            if not len(index):
                break
        part = [a[index] for a in st]
        k_part = k.take(index) if event else k
        tau_part = (tau_r[index], tau_l[index]) if event else (tau_r, tau_l)
        new, used = _event_step(k_part, part, *tau_part, rest, event < MAX_EVENTS - 1, ops)
        for a, b in zip(st, new, strict=True):
            a[index] = b
        rest = rest - used
    return st
