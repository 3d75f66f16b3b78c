"""The hot loops of Nav2's MPPI (:mod:`dpf_control.core.peers.mppi`) compiled with numba.

One update of the optimizer spends its time on the ``(T, N, B)`` batch of sampled sequences
(``T`` steps, ``N`` robots, ``B`` samples): the motion model, the critics that look at every
step, the control cost. The numpy path does each of them as whole-array operations, a new
``(T, N, B)`` array each; the kernels here do them in three passes over the batch:

1. :func:`clamp_and_turn`: ``u + eps`` clamped by the accelerations into the velocity
   buffers, the yaw integrated into the heading buffer (rows of ``T + 1``: row 0 the robot's
   current speed and heading, as :func:`~dpf_control.core.peers.mppi.rollout` stores them).
2. numpy's ``cos`` and ``sin`` of the headings (its SIMD float32 functions: the same numbers as
   on the numpy path, which a compiled ``cosf`` would not give), then :func:`positions_and_terms`:
   the positions by Euler steps and, in the same pass, the per-trajectory sums of the
   Constraint, PreferForward, Twirling, Goal and GoalAngle critics, the control cost sums and
   the path point nearest each trajectory's end.
3. :func:`path_align`: PathAlignCritic, which needs the furthest path point reached over the
   whole batch (the maximum of the nearest points of pass 2), so it comes after.

and :func:`constrain`, Nav2's ``applyControlSequenceConstraints`` per robot (a recursion over
the steps, a Python loop on the numpy path).

Same results as the numpy path, bit for bit: float32 throughout (as Nav2 and the numpy path),
every operation the numpy path does in the same order with the same rounding (no fused
multiply-add, no reassociation: numba's default, not ``fastmath``), sums over the steps
sequential as numpy's reductions over the first axis are, means as numpy's (a float32 sum
divided by the count in float64, then rounded), ``max``/``min`` with numpy's ``maximum`` and
``minimum`` tie rules; :func:`constrain` in float64 as the Python loop's floats. What is cheap
and per robot or per trajectory (the softmax, the weighted mean of the samples, the gating and
weighting of the critics, the end-point critics PathFollow and PathAngle, the smoother) stays
numpy and is shared by both paths. ``test/test_mppi_kernels.py`` holds them equal.

Use: :data:`ENABLED` (numba importable, and ``DPF_NUMBA`` not ``0``/``false``/``no``/``off``)
decides for each new optimizer; the results do not depend on it. Compiled code is cached on
disk (numba's ``cache=True``: ``__pycache__`` beside this file, or numba's user-wide cache
directory or ``NUMBA_CACHE_DIR`` when that is read-only; without any writable place the
kernels compile in every process). Importing numba takes seconds, so :mod:`mppi` imports this
module only when a compiled optimizer is made.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from typing import Any

import numpy as np

_OFF = ('0', 'false', 'no', 'off')
numba: Any                               # the module, or None without it
if os.environ.get('DPF_NUMBA', '1').strip().lower() in _OFF:
    numba = None                         # disabled: not even imported (it takes seconds)
else:
    try:
        import numba
    except ImportError:                  # the numpy path runs instead
        numba = None
ENABLED = numba is not None
"""Whether new optimizers use these kernels (numba importable and not disabled)."""

F32 = np.float32
_PI = F32(math.pi)
_INV_2PI = F32(0.5 / math.pi)
_2PI = F32(2.0 * math.pi)
_ZERO = F32(0.0)


def _jit(fn: Callable[..., Any]) -> Callable[..., Any]:
    """``numba.njit`` with an on-disk cache where numba finds a writable place, without one
    otherwise; the plain function without numba."""
    if numba is None:
        return fn
    try:
        return numba.njit(cache=True, nogil=True)(fn)
    except RuntimeError:                 # "no locator available": nowhere to write the cache
        return numba.njit(nogil=True)(fn)


@_jit
def _maximum(a, b):                      # numpy's maximum for numbers: a on a tie
    return a if a >= b else b


@_jit
def _minimum(a, b):                      # numpy's minimum for numbers: a on a tie
    return a if a <= b else b


@_jit
def _positive(a):                        # mppi_critics.positive: a (a > 0)
    return a if a > _ZERO else _ZERO


@_jit
def clamp_and_turn(u_vx, u_wz, noise, vx, wz, heading, turned, dec, acc, dw, dt):
    """Pass 1: ``vx[t + 1] = clamp(u_vx[t] + noise[:, 0, t])`` around ``vx[t]`` (Nav2's
    acceleration clamp, :func:`~dpf_control.core.peers.mppi.clamp_by_accel`; the last sample is
    stored unclamped), ``wz`` likewise with ``+-dw``; ``heading[t + 1] = heading[0] + sum_{k<=t}
    wz[k] dt``. ``u_*`` ``(N, T)``, ``noise`` ``(N, 2, T, B)``, buffers ``(T + 1, N, B)`` with
    row 0 filled; ``turned`` ``(B,)`` scratch."""
    steps, robots, batch = vx.shape[0] - 1, vx.shape[1], vx.shape[2]
    for n in range(robots):
        for b in range(batch):
            turned[b] = _ZERO
        for t in range(steps):
            uv, uw = u_vx[n, t], u_wz[n, t]
            last_v, last_w, new_v, new_w = vx[t, n], wz[t, n], vx[t + 1, n], wz[t + 1, n]
            nv, nw = noise[n, 0, t], noise[n, 1, t]
            if t < steps - 1:
                for b in range(batch):
                    last = last_v[b]
                    sign = F32(1.0) if last > _ZERO else F32(-1.0)
                    step = (uv + nv[b] - last) * sign
                    new_v[b] = _minimum(_maximum(step, dec), acc) * sign + last
                    w = last_w[b]
                    new_w[b] = _minimum(_maximum(uw + nw[b], w - dw), w + dw)
            else:
                for b in range(batch):
                    new_v[b] = uv + nv[b]
                    new_w[b] = uw + nw[b]
            yaw0, old_w, out = heading[0, n], wz[t, n], heading[t + 1, n]
            for b in range(batch):
                turned[b] = old_w[b] * dt + turned[b] if t > 0 else old_w[b] * dt
                out[b] = turned[b] + yaw0[b]


@_jit
def positions_and_terms(vx, wz, heading, cos_h, sin_h, x, y, x0, y0, dt, u_vx, u_wz,
                        vx_max, vx_min, goal_x, goal_y, goal_yaw, path_x, path_y, goal_on,
                        goal_angle_on, twirling_on, constraint, prefer_forward, twirling, goal,
                        goal_angle, cost_vx, cost_wz, nearest):
    """Pass 2: ``x[t] = sum_{k<=t} vx[k] dt cos(heading[k]) + x0`` (and ``y``), ``(T, N, B)``;
    per trajectory ``(N, B)``: the sums of the Constraint and PreferForward critics (times
    ``dt``), the means of Twirling, Goal and GoalAngle (when ``*_on``), the control cost sums
    ``sum_t u_t (u_b,t - u_t)`` and the index of the path point nearest the end point (first
    of equals). ``cos_h``, ``sin_h``: of ``heading[:T]``."""
    steps, robots, batch = x.shape[0], x.shape[1], x.shape[2]
    points = path_x.shape[1]
    sum_x = np.empty(batch, dtype=F32)
    sum_y = np.empty(batch, dtype=F32)
    for n in range(robots):
        hi, lo, gx, gy, gyaw = vx_max[n], vx_min[n], goal_x[n], goal_y[n], goal_yaw[n]
        xn, yn = x0[n], y0[n]
        con, fwd, twl = constraint[n], prefer_forward[n], twirling[n]
        gd, ga, cv, cw = goal[n], goal_angle[n], cost_vx[n], cost_wz[n]
        for t in range(steps):
            v, c, s, xt, yt = vx[t, n], cos_h[t, n], sin_h[t, n], x[t, n], y[t, n]
            uv, uw, sv, sw = u_vx[n, t], u_wz[n, t], vx[t + 1, n], wz[t + 1, n]
            if t == 0:                   # numpy's sums start from the first row
                for b in range(batch):
                    step = v[b] * dt
                    sum_x[b] = step * c[b]
                    sum_y[b] = step * s[b]
                    xt[b] = sum_x[b] + xn
                    yt[b] = sum_y[b] + yn
                    con[b] = _positive(v[b] - hi) + _positive(lo - v[b])
                    fwd[b] = _positive(-v[b])
                    cv[b] = uv * (sv[b] - uv)
                    cw[b] = uw * (sw[b] - uw)
            else:
                for b in range(batch):
                    step = v[b] * dt
                    sum_x[b] = step * c[b] + sum_x[b]
                    sum_y[b] = step * s[b] + sum_y[b]
                    xt[b] = sum_x[b] + xn
                    yt[b] = sum_y[b] + yn
                    con[b] += _positive(v[b] - hi) + _positive(lo - v[b])
                    fwd[b] += _positive(-v[b])
                    cv[b] += uv * (sv[b] - uv)
                    cw[b] += uw * (sw[b] - uw)
            if twirling_on:
                w = wz[t, n]
                for b in range(batch):
                    twl[b] = abs(w[b]) if t == 0 else twl[b] + abs(w[b])
            if goal_on:
                for b in range(batch):
                    ex, ey = xt[b] - gx, yt[b] - gy
                    dist = np.sqrt(ex * ex + ey * ey)
                    gd[b] = dist if t == 0 else gd[b] + dist
            if goal_angle_on:
                h = heading[t + 1, n]
                for b in range(batch):
                    d = gyaw - h[b]
                    d = abs(d - np.floor((d + _PI) * _INV_2PI) * _2PI)
                    ga[b] = d if t == 0 else ga[b] + d
        for b in range(batch):
            con[b] *= dt
            fwd[b] *= dt
            if twirling_on:
                twl[b] = F32(np.float64(twl[b]) / steps)
            if goal_on:
                gd[b] = F32(np.float64(gd[b]) / steps)
            if goal_angle_on:
                ga[b] = F32(np.float64(ga[b]) / steps)
        end_x, end_y, px, py = x[steps - 1, n], y[steps - 1, n], path_x[n], path_y[n]
        for b in range(batch):
            best, where = np.inf, 0
            for j in range(points):
                dx, dy = px[j] - end_x[b], py[j] - end_y[b]
                d2 = dx * dx + dy * dy
                if d2 < best:
                    best, where = d2, j
            nearest[n, b] = where


@_jit
def path_align(x, y, step, s_path, path_x, path_y, size, out):
    """Pass 3, PathAlignCritic (:func:`~dpf_control.core.peers.mppi_critics.path_align_term`):
    per trajectory ``(N, B)`` the mean distance from every ``step``-th point after the first to
    the path point at the same arc length ``s_path`` ``(N, P)``, among the first ``size[n]``
    (0 without such points). The distance travelled only grows, so the search for it
    (numpy's ``searchsorted``, right) goes on from where it stopped for the point before."""
    steps, robots, batch = x.shape[0], x.shape[1], x.shape[2]
    points = s_path.shape[1]
    count = (steps + step - 1) // step
    travelled = np.empty(batch, dtype=F32)
    near_x = np.empty(batch, dtype=F32)
    near_y = np.empty(batch, dtype=F32)
    above = np.empty(batch, dtype=np.int64)
    for n in range(robots):
        s, px, py, last, total = s_path[n], path_x[n], path_y[n], size[n] - 1, out[n]
        above[:] = 0
        for m in range(1, count):
            xa, ya = x[m * step, n], y[m * step, n]
            xb, yb = x[(m - 1) * step, n], y[(m - 1) * step, n]
            for b in range(batch):
                dx, dy = xa[b] - xb[b], ya[b] - yb[b]
                length = np.sqrt(dx * dx + dy * dy)
                travelled[b] = length if m == 1 else length + travelled[b]
            for b in range(batch):
                gone = travelled[b]
                k = above[b]
                while k < points and s[k] <= gone:
                    k += 1
                above[b] = k
                k = min(max(k, 1), points - 1)
                s_lo, s_hi = s[k - 1], s[k]
                idx = k - 1 if gone - s_lo < s_hi - gone else k
                idx = last if k > last or s_hi <= gone else min(idx, last)
                near_x[b], near_y[b] = px[idx], py[idx]
            for b in range(batch):
                ex, ey = near_x[b] - xa[b], near_y[b] - ya[b]
                dist = np.sqrt(ex * ex + ey * ey)
                total[b] = dist if m == 1 else total[b] + dist
        for b in range(batch):          # no point after the first: 0, as in Nav2
            total[b] = F32(np.float64(total[b]) / (count - 1)) if count > 1 else _ZERO


@_jit
def constrain(vx, wz, lo, hi, wz_max, dec, acc, dw):
    """Nav2's ``applyControlSequenceConstraints`` on ``(N, T)`` float32 sequences in place
    (:func:`~dpf_control.core.peers.mppi.constrain_sequence`, in float64 as its Python floats,
    stored rounded): clip to ``[lo[n], hi[n]]`` and ``|wz| <= wz_max``, then limit each step's
    change by ``dec``, ``acc`` (mirrored below zero speed) and ``dw``."""
    robots, steps = vx.shape
    for n in range(robots):
        low, high = np.float64(lo[n]), np.float64(hi[n])
        v_last = _pymin(_pymax(np.float64(vx[n, 0]), low), high)
        w_last = _pymin(_pymax(np.float64(wz[n, 0]), -wz_max), wz_max)
        vx[n, 0], wz[n, 0] = v_last, w_last
        for j in range(1, steps):
            v = _pymin(_pymax(np.float64(vx[n, j]), low), high)
            if v_last > 0.0:
                v = _pymin(_pymax(v, v_last + dec), v_last + acc)
            else:
                v = _pymin(_pymax(v, v_last - acc), v_last - dec)
            w = _pymin(_pymax(np.float64(wz[n, j]), -wz_max), wz_max)
            w = _pymin(_pymax(w, w_last - dw), w_last + dw)
            vx[n, j], wz[n, j] = v, w
            v_last, w_last = v, w


@_jit
def _pymax(a, b):                        # Python's max(a, b): a unless b > a
    return b if b > a else a


@_jit
def _pymin(a, b):                        # Python's min(a, b): a unless b < a
    return b if b < a else a
