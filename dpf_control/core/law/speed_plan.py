"""Speed that the motors can deliver: a torque-limited speed profile along the path.

The controller follows the path with the paper's Type IV law and a speed loop (eq. 33). Whether
the wheel torques that this takes stay below ``torque_limit`` depends on the speed: steady
turning, the change of yaw rate at a curvature jump and forward acceleration all cost torque.
This module computes, once per path (and controller configuration), the largest speed
``v_lim(s)`` along the arc length ``s`` of the path for which the torques that the nominal
motion needs stay within ``margin * torque_limit``; the controller then uses
``min(|v_d|, v_lim(s))`` as the speed reference at its current progress.

The nominal motion (``P_l`` on the path)
----------------------------------------
Write the travel direction ``X_t = sigma X`` (``sigma = +1`` forward, ``-1`` reverse with
``L < -d``), the travel speed ``v_t = sigma v > 0`` of ``P_o``, ``e_t = sigma (d + L) > 0`` and
``psi`` the angle from the path tangent to ``X_t``. With ``P_l = P_o + e_t X_t`` held on the
path (``h_1 = h_1' = 0``, what the distance loop does once converged), the normal velocity of
``P_l`` is zero, ``v_t sin(psi) + e_t w cos(psi) = 0``, so

    w = v_t Omega,            Omega = -tan(psi) / e_t
    s' = v_t / cos(psi)       (progress of P_l)
    dpsi/ds = -(sin(psi) + e_t k(s)) / e_t

a first-order relaxation *in distance*, independent of the speed: on an arc of curvature ``k``
the heading settles at ``sin(psi) = -e_t k`` (``w = v_t k / sqrt(1 - e_t^2 k^2)``), and after a
curvature jump it gets there over a distance of a few ``e_t`` (this is the distance loop's
transient as seen by the yaw rate: the yaw rate changes from about ``v k_1`` to ``v k_2`` while
``P_l`` travels ``~ 3 e_t``). Differentiating,

    w' = a_t Omega + v_t^2 Lambda,    Lambda = (sin(psi) + e_t k) / (e_t^2 cos^3(psi))

with ``a_t = v_t'``. At a jump from ``k_1`` to ``k_2`` the yaw acceleration jumps to
``v_t^2 (k_2 - k_1) / (e_t cos^3(psi_1))``: it grows with the square of the speed and with the
size of the jump, and is what limits the speed at the entry of a tight arc.

Torques (the reduced dynamics of :mod:`dpf_sim.model`)
------------------------------------------------------
``tau = H nu' + C(nu)``, ``nu = ((v + b w) / r, (v - b w) / r)``,
``C = P^T (-m_c d w^2, m_c d v w)``. With ``x = v_t^2`` and ``u = d(v_t^2 / 2)/ds`` (so
``a_t = u / cos(psi)``) every term is linear in ``x`` and ``u``:

    tau_i = alpha_i(s) x + beta_i(s) u + gamma_i(s) v_t + delta_i(s)

``alpha_i`` collects the centripetal/Coriolis terms ``C`` and the yaw acceleration
``v_t^2 Lambda`` of the transient, ``beta_i`` the inertia of forward and yaw acceleration,
``gamma_i = f_v (sigma +- b Omega) / r`` viscous and ``delta_i = f_c sgn(sigma +- b Omega)``
Coulomb wheel friction (zero unless given: the controller's model has no friction, so its
commanded torque has none either; ``margin`` leaves room for the feedback that makes up for it).
All of ``alpha, beta, gamma, delta`` depend on the geometry and ``psi(s)`` only.

* **Arc of curvature k** (steady, ``u = 0``): ``|alpha_i x + gamma_i v_t + delta_i| <= T`` with
  ``T = margin * torque_limit``; without friction ``v_t <= sqrt(T / max_i |alpha_i|)``
  (:func:`steady_speed_limit`).
* **Curvature jump k_1 -> k_2**: the same bound with ``alpha_i`` taken over the transient
  ``psi(s)`` after the jump, whose worst point is the jump itself
  (:func:`jump_speed_limit`).
* **Along the path**: the interval of ``u`` allowed at each point by ``|tau_i| <= T``
  bounds acceleration and deceleration. The profile is the classic time-optimal one on a
  grid: ``x <= x_mvc(s)`` (the largest ``x`` for which some ``u`` is allowed, capped at
  ``max_speed^2``), then a backward pass ``x_j <= x_{j+1} - 2 u_min ds`` (brake before the
  arc, not in it) and a forward pass ``x_{j+1} <= x_j + 2 u_max ds`` (speed back up after it,
  as fast as the torque allows). ``x`` is linear in ``s`` in each cell (constant ``u``).

Traction (``mu``)
-----------------
On a floor of friction coefficient ``mu`` a wheel transmits at most ``mu N_i`` along its
rolling direction and the axle at most ``mu (N_r + N_l)`` across it (the casters carry no
horizontal force; the normal loads ``N_i`` of the model's mass distribution,
:func:`dpf_sim.contact.contact_loads`, a square friction pyramid as the native plant's).
Each wheel's torque is then bounded by ``min(torque_limit, mu N_i r)`` (the budget
``T = margin min(torque_limit, mu N_i r)``), and the lateral force the nominal motion needs,

    L = m v w + s_x w' = (sigma m Omega + s_x Lambda) x + (s_x Omega / cos(psi)) u

(``s_x = m_c d``; on an arc ``L ~ m v^2 k``) by ``margin mu N_axle``: a third row of the
same form as the torques', scaled to the common budget. It bounds the speed on arcs
(``m v^2 k <= margin mu N_axle``), through jumps and, where the yaw acceleration costs
lateral force, braking and acceleration. ``mu = inf`` (the default of
:class:`TorqueModel`) leaves the torque limit alone.

Use in the controller
---------------------
The plan depends on the path, the model, ``L``, ``torque_limit``, ``margin`` and
``max_speed``; it is recomputed when the path or any of these changes, never when only the
desired speed changes: the profile for a cap ``v_d`` is ``min(v_d, v_lim(s))`` exactly
(the passes commute with the cap), so a speed change costs nothing. Per control step the
controller looks up ``v_lim`` at its progress (segment index and arc length on it: one cell of
a uniform per-segment table) and, where ``v_lim < |v_d|``, tracks it with the speed loop plus
the feedforward of the plan's own rate, ``h_2' = d/dt v_ref + k_v (v_ref - h_2)`` with
``d/dt v_ref = sigma (dv_lim/ds) s'``, so that the speed follows the braking ramp instead of
lagging it by ``a / k_v``. A robot faster than ``v_lim`` while ``v_d`` is below it (``v_d``
lowered while moving, a fast start) brakes at least as hard as that plan-tracking loop asks.
Where the plan does not bind the speed loop is the paper's, bit for bit.

No ROS here (the package's pure core).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dpf_control.core.paths.geometry import wrap_angle
from dpf_control.core.paths.path import GeometricPath
from dpf_sim.contact import contact_loads
from dpf_sim.model import bias_torques, reduced_inertia
from dpf_sim.params import RobotParams

__all__ = [
    'MAX_HEADING_ERROR',
    'MIN_SPEED',
    'SpeedPlan',
    'TorqueModel',
    'jump_speed_limit',
    'plan_speed',
    'steady_speed_limit',
]

MIN_SPEED = 0.05
"""Floor of the planned speed (m/s): where even this needs more torque, the plan still moves."""
MAX_HEADING_ERROR = 1.2
"""``|psi|`` is clamped to this (rad) in the nominal motion (corners, arcs tighter than ``e_t``:
the controller is in its align regime there)."""
_EPS = 1e-12


@dataclass(frozen=True)
class TorqueModel:
    """What the plan needs of the controller: model, reference point, direction, limits."""

    model: RobotParams
    e: float                   # d + L (signed)
    torque_limit: float
    margin: float = 0.7
    max_speed: float = 6.0
    viscous_friction: float = 0.0   # N m s / rad per wheel
    coulomb_friction: float = 0.0   # N m per wheel
    mu: float = math.inf            # the floor's friction coefficient (inf: no traction bound)

    def __post_init__(self) -> None:
        if not abs(self.e) >= 1e-3:
            raise ValueError(f'|d + L| must be at least 1e-3 m, got {self.e}')
        if not (math.isfinite(self.margin) and 0.0 < self.margin <= 1.0):
            raise ValueError(f'margin must be in (0, 1], got {self.margin}')
        if not self.torque_limit > 0.0:
            raise ValueError(f'torque_limit must be positive, got {self.torque_limit}')
        if not (math.isfinite(self.max_speed) and self.max_speed > 0.0):
            raise ValueError(f'max_speed must be positive, got {self.max_speed}')
        for name in ('viscous_friction', 'coulomb_friction'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} must be >= 0, got {value}')
        if not self.mu > 0.0:
            raise ValueError(f'mu must be positive (inf: no traction bound), got {self.mu}')

    @property
    def sigma(self) -> float:
        return 1.0 if self.e > 0.0 else -1.0

    @property
    def e_t(self) -> float:
        return abs(self.e)

    @property
    def traction_limit(self) -> float:
        """What a driving wheel's contact carries, ``mu N r`` (N m; inf without a traction
        bound): the smaller of the two wheels' (they are equal without a payload)."""
        if math.isinf(self.mu):
            return math.inf
        loads = contact_loads(self.model)
        return self.mu * min(loads.right, loads.left) * self.model.r

    @property
    def budget(self) -> float:
        """``T = margin * min(torque_limit, mu N r)`` (N m)."""
        return self.margin * min(self.torque_limit, self.traction_limit)

    @property
    def lateral_budget(self) -> float:
        """``margin mu N_axle`` (N; inf without a traction bound)."""
        if math.isinf(self.mu):
            return math.inf
        return self.margin * self.mu * contact_loads(self.model).axle

    def coefficients(self, psi: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, ...]:
        """``(alpha, beta, gamma, delta)``, each ``(2, n)`` (rows right, left wheel)."""
        p, sigma, e = self.model, self.sigma, self.e_t
        h11, h12 = reduced_inertia(p)
        psi = np.asarray(psi, dtype=float)
        k = np.asarray(k, dtype=float)
        cos = np.cos(psi)
        omega = -np.tan(psi) / e
        lam = (np.sin(psi) + e * k) / (e * e * cos**3)
        b, r = p.b, p.r
        plus, minus = sigma + b * omega, sigma - b * omega
        # C is quadratic in (v, w) = v_t (sigma, omega): C / x at (sigma, omega)
        c_r, c_l = bias_torques(p.m_c * p.d, 0.5 * r, p.c, sigma, omega)
        yaw = (h11 - h12) * b * lam / r
        alpha = np.stack([yaw + c_r, -yaw + c_l])
        beta = np.stack([(h11 * plus + h12 * minus) / (r * cos),
                         (h12 * plus + h11 * minus) / (r * cos)])
        gamma = self.viscous_friction * np.stack([plus, minus]) / r
        delta = self.coulomb_friction * np.sign(np.stack([plus, minus]))
        return alpha, beta, gamma, delta

    def lateral(self, psi: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(alpha_L, beta_L)`` of the axle's lateral force ``L = alpha_L x + beta_L u``
        (module docstring), each ``(n,)``."""
        p, sigma, e = self.model, self.sigma, self.e_t
        psi = np.asarray(psi, dtype=float)
        k = np.asarray(k, dtype=float)
        cos = np.cos(psi)
        omega = -np.tan(psi) / e
        lam = (np.sin(psi) + e * k) / (e * e * cos**3)
        s_x = p.m_c * p.d
        return sigma * p.m * omega + s_x * lam, s_x * omega / cos

    def rows(self, psi: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, ...]:
        """:meth:`coefficients` with, under a traction bound, the lateral force as a third
        row scaled to the common :attr:`budget` (``L budget / lateral_budget``)."""
        alpha, beta, gamma, delta = self.coefficients(psi, k)
        if math.isinf(self.mu):
            return alpha, beta, gamma, delta
        a_l, b_l = self.lateral(psi, k)
        scale = self.budget / self.lateral_budget
        zero = np.zeros((1, alpha.shape[1]))
        return (np.vstack([alpha, scale * a_l[None, :]]), np.vstack([beta, scale * b_l[None, :]]),
                np.vstack([gamma, zero]), np.vstack([delta, zero]))

    def torques(self, psi: np.ndarray, k: np.ndarray, speed: np.ndarray,
                u: np.ndarray) -> np.ndarray:
        """Predicted ``(tau_r, tau_l)`` (``(2, n)``) at travel speed ``speed``, ``u = v v_s``."""
        alpha, beta, gamma, delta = self.coefficients(psi, k)
        speed = np.asarray(speed, dtype=float)
        return alpha * speed * speed + beta * u + gamma * speed + delta


def _steady_psi(e: float, k: np.ndarray | float) -> np.ndarray:
    return np.clip(np.arcsin(np.clip(-e * np.asarray(k, dtype=float), -1.0, 1.0)),
                   -MAX_HEADING_ERROR, MAX_HEADING_ERROR)


def _relax(psi0: float, k: float, e: float, s: np.ndarray) -> np.ndarray:
    """``psi(s)`` from ``psi(0) = psi0`` under ``dpsi/ds = -(sin psi + c) / e``, ``c = e k``.

    In closed form with ``t = tan(psi / 2)``: ``ds = -2 e dt / (c t^2 + 2 t + c)``, so for a
    line ``t = t_0 exp(-s / e)``, and for ``|c| < 1``, with the roots ``t_+- = (-1 +- sqrt(1 -
    c^2)) / c`` (``t_+`` the steady heading ``sin psi = -c``), ``(t - t_+) / (t - t_-)`` decays
    as ``exp(-sqrt(1 - c^2) s / e)``. An arc tighter than ``e`` (``|c| >= 1``) has no steady
    heading: it is integrated (RK4) up to the clamp. Results are clamped to
    :data:`MAX_HEADING_ERROR`.
    """
    s = np.asarray(s, dtype=float)
    c = e * k
    t0 = math.tan(0.5 * psi0)
    if abs(c) < 1e-9:
        out = 2.0 * np.arctan(t0 * np.exp(-s / e))
    elif abs(c) < 1.0:
        root = math.sqrt(1.0 - c * c)
        t_plus, t_minus = (-1.0 + root) / c, (-1.0 - root) / c
        g = (t0 - t_plus) / (t0 - t_minus) * np.exp(-root * s / e)
        out = 2.0 * np.arctan((t_plus - g * t_minus) / (1.0 - g))
    else:
        out = np.empty(s.shape)
        psi, last = psi0, 0.0
        for i, si in enumerate(s.ravel()):
            steps = max(1, math.ceil((si - last) / (0.05 * e)))
            h = (si - last) / steps
            for _ in range(steps):
                f1 = -(math.sin(psi) + c) / e
                f2 = -(math.sin(psi + 0.5 * h * f1) + c) / e
                f3 = -(math.sin(psi + 0.5 * h * f2) + c) / e
                f4 = -(math.sin(psi + h * f3) + c) / e
                psi = max(-MAX_HEADING_ERROR, min(MAX_HEADING_ERROR,
                                                  psi + h / 6.0 * (f1 + 2 * f2 + 2 * f3 + f4)))
            out.flat[i] = psi
            last = si
    return np.clip(out, -MAX_HEADING_ERROR, MAX_HEADING_ERROR)


def _bias(alpha: np.ndarray, gamma: np.ndarray, delta: np.ndarray,
          x: np.ndarray) -> np.ndarray:
    return alpha * x + gamma * np.sqrt(x) + delta


def _feasible(alpha: np.ndarray, beta: np.ndarray, gamma: np.ndarray, delta: np.ndarray,
              x: np.ndarray, budget: float) -> np.ndarray:
    """Is some ``u`` allowed by ``|tau_i| <= budget`` at squared speed ``x`` (per column)?"""
    bias = _bias(alpha, gamma, delta, x)
    lo, hi = _u_bounds(bias, beta, budget)
    return (lo <= hi) & np.all((np.abs(beta) > _EPS) | (np.abs(bias) <= budget), axis=0)


def _u_bounds(bias: np.ndarray, beta: np.ndarray, budget: float
              ) -> tuple[np.ndarray, np.ndarray]:
    """The interval of ``u`` allowed by both wheels, ``bias`` and ``beta`` of shape ``(2, n)``."""
    with np.errstate(divide='ignore', invalid='ignore'):
        a = (-budget - bias) / beta
        b = (budget - bias) / beta
    small = np.abs(beta) <= _EPS
    lo = np.where(small, -math.inf, np.minimum(a, b))
    hi = np.where(small, math.inf, np.maximum(a, b))
    return lo.max(axis=0), hi.min(axis=0)


def _u_bounds_at(coef: tuple[tuple[list[float], ...], ...], j: int, x: float, budget: float
                 ) -> tuple[float, float]:
    """:func:`_u_bounds` for one node, in floats (the passes); ``coef``: per row, the lists
    ``(alpha, beta, gamma, delta)``."""
    v = math.sqrt(x)
    lo, hi = -math.inf, math.inf
    for ra, rb, rg, rd in coef:
        alpha, beta, gamma, delta = ra[j], rb[j], rg[j], rd[j]
        if abs(beta) <= _EPS:
            continue
        bias = alpha * x + gamma * v + delta
        a, b = (-budget - bias) / beta, (budget - bias) / beta
        lo, hi = max(lo, min(a, b)), min(hi, max(a, b))
    return lo, hi


@dataclass(frozen=True)
class SpeedPlan:
    """The planned squared travel speed on a per-segment uniform grid.

    Segment ``i`` has ``cells[i]`` cells of length ``ds[i]``; its nodes are the flat indices
    ``start[i] .. start[i] + cells[i]``. In the cell starting at node ``j``,
    ``v_lim^2(s) = x[j] + 2 u[j] (s - node_s[j])`` (``s`` the arc length on the segment).
    """

    start: tuple[int, ...]
    cells: tuple[int, ...]
    ds: tuple[float, ...]
    inv_ds: tuple[float, ...]
    node_s: tuple[float, ...]      # arc length on the node's segment
    x: tuple[float, ...]           # planned v_t^2 at the node
    u: tuple[float, ...]           # d(v_t^2 / 2)/ds in the cell starting at the node
    psi: tuple[float, ...]         # nominal heading error at the node
    curvature: tuple[float, ...]
    offsets: tuple[float, ...]     # global arc length at the start of each segment
    binds: bool                    # False: v_lim = max_speed everywhere

    def lookup(self, segment: int, s: float) -> tuple[float, float]:
        """``(v_lim, u)`` at arc length ``s`` on ``segment`` (clamped to the segment)."""
        n = self.cells[segment]
        s = min(max(s, 0.0), n * self.ds[segment])
        j = min(int(s * self.inv_ds[segment]), n - 1)
        i = self.start[segment] + j
        x = self.x[i] + 2.0 * self.u[i] * (s - self.node_s[i])
        return math.sqrt(x), self.u[i]

    def global_s(self) -> np.ndarray:
        """Global arc length of every node (repeated at the joints)."""
        out = np.empty(len(self.x))
        for i, first in enumerate(self.start):
            out[first:first + self.cells[i] + 1] = (
                self.offsets[i] + np.asarray(self.node_s[first:first + self.cells[i] + 1]))
        return out

    def speed(self) -> np.ndarray:
        """Planned travel speed ``v_lim`` at every node."""
        return np.sqrt(np.asarray(self.x))

    def at(self, s_global: float) -> float:
        """``v_lim`` at global arc length ``s_global`` (the later segment at a joint)."""
        i = max(0, int(np.searchsorted(self.offsets, s_global, side='right')) - 1)
        return self.lookup(i, s_global - self.offsets[i])[0]


def _grid(path: GeometricPath, e: float, resolution: float) -> tuple[list[int], list[int],
                                                             list[float], np.ndarray,
                                                             np.ndarray, np.ndarray]:
    """Per-segment uniform nodes (both ends of each segment); the nominal ``psi`` on them."""
    step = min(resolution, e / 4.0)
    start, cells, ds = [], [], []
    node_s, psi, curv = [], [], []
    segs = path.segments
    current = float(_steady_psi(e, segs[0].curvature))
    count = 0
    for i, seg in enumerate(segs):
        k = seg.curvature
        if i > 0:
            turn = wrap_angle(seg.start_heading - segs[i - 1].end_heading)
            current = max(-MAX_HEADING_ERROR, min(MAX_HEADING_ERROR, current - turn))
        n = max(1, math.ceil(seg.length / step - 1e-9))
        h = seg.length / n
        local = np.arange(n + 1) * h
        values = _relax(current, k, e, local)
        start.append(count)
        cells.append(n)
        ds.append(h)
        node_s.append(local)
        psi.append(values)
        curv.append(np.full(n + 1, k))
        current = float(values[-1])
        count += n + 1
    return (start, cells, ds, np.concatenate(node_s), np.concatenate(psi),
            np.concatenate(curv))


def plan_speed(path: GeometricPath, tm: TorqueModel, resolution: float = 0.05) -> SpeedPlan:
    """The torque-limited speed profile of ``path`` (see the module docstring)."""
    if not (math.isfinite(resolution) and resolution > 0.0):
        raise ValueError(f'resolution must be positive, got {resolution}')
    e, budget = tm.e_t, tm.budget
    start, cells, ds, node_s, psi, curv = _grid(path, e, resolution)
    alpha, beta, gamma, delta = tm.rows(psi, curv)
    cap = tm.max_speed**2
    n = len(node_s)
    full = np.full(n, cap)
    u = [0.0] * n
    plan_args = dict(start=tuple(start), cells=tuple(cells), ds=tuple(ds),
                     inv_ds=tuple(1.0 / h for h in ds), node_s=tuple(node_s.tolist()),
                     psi=tuple(psi.tolist()), curvature=tuple(curv.tolist()),
                     offsets=tuple(path.offsets))
    bias = _bias(alpha, gamma, delta, full)
    if bool(np.all(np.abs(bias) <= budget)):
        # cruising at max_speed needs no more than the budget anywhere: nothing binds
        return SpeedPlan(x=tuple(full.tolist()), u=tuple(u), binds=False, **plan_args)
    # the maximum-velocity curve, by bisection on the speed
    lo, hi = np.full(n, MIN_SPEED), np.full(n, tm.max_speed)
    ok = _feasible(alpha, beta, gamma, delta, full, budget)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        good = _feasible(alpha, beta, gamma, delta, mid * mid, budget)
        lo, hi = np.where(good, mid, lo), np.where(good, hi, mid)
    mvc = np.where(ok, cap, lo * lo).tolist()
    coef = tuple((alpha[i].tolist(), beta[i].tolist(), gamma[i].tolist(), delta[i].tolist())
                 for i in range(alpha.shape[0]))
    floor = MIN_SPEED**2
    step = [0.0] * n   # distance from node j to node j + 1 (0 at a joint)
    for i, first in enumerate(start):
        for j in range(first, first + cells[i]):
            step[j] = ds[i]
    x = list(mvc)
    # backward pass: decelerations allowed at both ends of each cell
    for j in range(n - 2, -1, -1):
        h = step[j]
        if h == 0.0:
            x[j] = min(x[j], x[j + 1])
            continue
        u_lo = _u_bounds_at(coef, j + 1, x[j + 1], budget)[0]
        cand = x[j + 1] - 2.0 * h * u_lo
        if cand < x[j]:
            x[j] = cand
        for _ in range(2):
            u_lo = _u_bounds_at(coef, j, x[j], budget)[0]
            cand = x[j + 1] - 2.0 * h * u_lo
            if cand < x[j]:
                x[j] = max(cand, floor)
        x[j] = max(x[j], floor)
    # forward pass: accelerations allowed at both ends of each cell
    for j in range(n - 1):
        h = step[j]
        if h == 0.0:
            x[j + 1] = min(x[j + 1], x[j])
            continue
        u_hi = _u_bounds_at(coef, j, x[j], budget)[1]
        cand = x[j] + 2.0 * h * u_hi
        if cand < x[j + 1]:
            x[j + 1] = cand
        for _ in range(2):
            u_hi = _u_bounds_at(coef, j + 1, x[j + 1], budget)[1]
            cand = x[j] + 2.0 * h * u_hi
            if cand < x[j + 1]:
                x[j + 1] = max(cand, floor)
        x[j + 1] = max(x[j + 1], floor)
    for j in range(n - 1):
        if step[j] > 0.0:
            u[j] = (x[j + 1] - x[j]) / (2.0 * step[j])
    return SpeedPlan(x=tuple(x), u=tuple(u), binds=True, **plan_args)


def steady_speed_limit(k: float, tm: TorqueModel) -> float:
    """Largest travel speed on an arc of curvature ``k`` in steady turning (no friction):
    ``sqrt(T / max_i |alpha_i|)`` at ``sin(psi) = -e_t k`` (the rows of :meth:`TorqueModel.rows`:
    the wheels and, with a traction bound, the lateral force), capped at ``max_speed``."""
    alpha = tm.rows(_steady_psi(tm.e_t, np.array([k])), np.array([k]))[0]
    worst = float(np.abs(alpha).max())
    return tm.max_speed if worst <= _EPS else min(tm.max_speed, math.sqrt(tm.budget / worst))


def jump_speed_limit(k1: float, k2: float, tm: TorqueModel, samples: int = 400) -> float:
    """Largest constant travel speed through a jump of curvature ``k1 -> k2`` (no friction):
    ``sqrt(T / max |alpha_i|)`` over the transient of ``psi`` after the jump."""
    e = tm.e_t
    values = _relax(float(_steady_psi(e, k1)), k2, e, np.linspace(0.0, 8.0 * e, samples + 1))
    alpha = tm.rows(values, np.full(len(values), k2))[0]
    worst = float(np.abs(alpha).max())
    return tm.max_speed if worst <= _EPS else min(tm.max_speed, math.sqrt(tm.budget / worst))

