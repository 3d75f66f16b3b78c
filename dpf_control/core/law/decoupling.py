"""Input-output linearisation and decoupling (paper sections 2.2-2.4), for floats and arrays.

Notation (paper, PAPER_NOTES): base_link ``P_o``, centre of mass ``P_c = P_o + d X``, reference
point ``P_l = P_c + L X = P_o + e X`` with ``e = d + L`` (eqs. 14-15), heading ``phi``,
``X = (cos phi, sin phi)``, ``Y = (-sin phi, cos phi)``. Wheel rates ``nu = (nu_r, nu_l)``,
forward speed of ``P_o`` ``v = r/2 (nu_r + nu_l)`` (eq. 28), yaw rate ``w = c (nu_r - nu_l)``.

After the computed-torque feedback ``tau = S^T M S (u - f_2)`` (section 2.2; with the closed
forms of :mod:`dpf_sim.model`, ``tau = H u + C(nu)``) the wheel accelerations are ``nu' = u``,
and the reference point accelerates as

    P_l'' = Ju u + a0,   Ju = [r/2 X + e c Y,  r/2 X - e c Y],   a0 = v w Y - e w^2 X

For an output ``y`` with ``y'' = Phi u + b`` (or ``y' = Phi u + b`` for a speed), the decoupling
feedback of eq. (23), ``u = Phi^-1 (v - Phi' nu)``, is ``u = Phi^-1 (w - b)``: the drift
``b = Phi' nu`` collects every term that does not contain ``u``.

- Type I ``(x_l, y_l)``: ``Phi = Ju`` (eqs. 18-22), ``b = a0``; ``det Phi = -r^2 (d + L) / (2 b)``.
- Type II ``(x_l, phi)``: rows ``Ju[0]`` and ``(c, -c)`` (eq. 26); ``det = -2 c^2 b cos phi``.
- Type III ``(y_l, phi)``: rows ``Ju[1]`` and ``(c, -c)``; ``det = -2 c^2 b sin phi``.
- Type IV ``(h_1, h_2)``: ``h_1 = h(P_l)`` a signed distance (eqs. 27, 30) or an implicit path
  function (eq. 31) with gradient ``g`` and Hessian ``G``;
  ``h_1'' = g.Ju u + g.a0 + P_l'^T G P_l'`` and ``h_2' = r/2 (u_1 + u_2)`` (eqs. 29, 32-33);
  ``det Phi = r c (d + L) (g.Y)``.

The arithmetic (:func:`reference_point`, :func:`type_iv_rows`, :func:`signed_distance_rows`,
:func:`solve2_terms`, :func:`computed_torque`) works on floats and on numpy arrays (one value per
robot): :class:`~dpf_control.core.law.controller.Controller` and
:class:`~dpf_control.core.law.batch_controller.BatchController` share it. The tuple forms
(:class:`Kinematics`,
:func:`type_iv`, :func:`solve2`) are for one robot.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

from dpf_sim.model import bias_torques, reduced_inertia
from dpf_sim.params import RobotParams

Matrix2 = tuple[tuple[float, float], tuple[float, float]]
Vector2 = tuple[float, float]
Value = Any
"""A float, or an array of them (one per robot). ``Any`` to the type checker: the arithmetic is
written once for both, and a ``float | ndarray`` union does not survive it (numpy's operators
on a float give ``float | ndarray``)."""


SOLVE_TOL = 1e-12
"""``|det Phi|`` below this is singular (:func:`solve2`)."""


class SingularError(ArithmeticError):
    """The decoupling matrix is singular (``|det Phi|`` below the tolerance)."""


class Kinematics(NamedTuple):
    """Kinematic quantities of the platform needed by every output type."""

    phi: float
    cos_phi: float
    sin_phi: float
    v: float            # forward speed of P_o (m/s)
    w: float            # yaw rate (rad/s)
    e: float            # d + L: distance from P_o to P_l along X
    x_l: float          # P_l
    y_l: float
    vx_l: float         # P_l'
    vy_l: float
    ju: Matrix2         # P_l'' = ju u + a0 (ju rows: x, y)
    a0: Vector2


def reference_point(x_o: Value, y_o: Value, cs: Value, sn: Value, v: Value, w: Value,
                    e: Value, half_r: Value, ec: Value
                    ) -> tuple[Value, Value, Value, Value, tuple[Value, Value, Value, Value],
                               tuple[Value, Value]]:
    """``P_l = P_o + e X`` (eqs. 14-15), ``P_l'`` and ``P_l'' = Ju u + a0`` for the heading's
    ``cs = cos phi``, ``sn = sin phi``, ``e = d + L``, ``half_r = r/2``, ``ec = e c``:

        P_l' = v X + e w Y,   Ju = [r/2 X + e c Y,  r/2 X - e c Y],   a0 = v w Y - e w^2 X

    Returns ``(x_l, y_l, vx_l, vy_l, (Ju_00, Ju_01, Ju_10, Ju_11), (a0_x, a0_y))``.
    """
    ew = e * w
    eww = ew * w
    ju = (half_r * cs - ec * sn, half_r * cs + ec * sn, half_r * sn + ec * cs,
          half_r * sn - ec * cs)
    return (x_o + e * cs, y_o + e * sn, v * cs - ew * sn, v * sn + ew * cs, ju,
            (-v * w * sn - eww * cs, v * w * cs - eww * sn))


def kinematics(x_o: float, y_o: float, phi: float, v: float, w: float,
               p: RobotParams, L: float) -> Kinematics:
    """Reference point ``P_l`` (eqs. 14-15), its velocity, and its acceleration map."""
    cs, sn = math.cos(phi), math.sin(phi)
    e = p.d + L
    x_l, y_l, vx, vy, (j00, j01, j10, j11), a0 = reference_point(
        x_o, y_o, cs, sn, v, w, e, 0.5 * p.r, e * p.c)
    return Kinematics(phi, cs, sn, v, w, e, x_l, y_l, vx, vy, ((j00, j01), (j10, j11)), a0)


def solve2_terms(a: Value, b: Value, c: Value, d: Value, r0: Value, r1: Value,
                 det_tol: float | None = SOLVE_TOL) -> tuple[Value, Value, Value]:
    """``(u_0, u_1, det)`` with ``u = Phi^-1 r`` for ``Phi = [[a, b], [c, d]]`` (Cramer's rule).

    Raises :class:`SingularError` if ``|det| < det_tol`` (a float ``det``); ``det_tol=None``
    does not check (a batch: its caller flags the robots whose ``det`` is singular).
    """
    det = a * d - b * c
    if det_tol is not None and not abs(det) >= det_tol:  # also catches NaN
        raise SingularError(f'decoupling matrix is singular (det = {det:.3g})')
    return (d * r0 - b * r1) / det, (a * r1 - c * r0) / det, det


def solve2(phi: Matrix2, rhs: Vector2, det_tol: float = SOLVE_TOL) -> Vector2:
    """``Phi^-1 rhs`` for a 2x2 ``Phi``; raises :class:`SingularError` if ``|det| < det_tol``."""
    (a, b), (c, d) = phi
    u0, u1, _ = solve2_terms(a, b, c, d, rhs[0], rhs[1], det_tol)
    return u0, u1


def det2(phi: Matrix2) -> float:
    return phi[0][0] * phi[1][1] - phi[0][1] * phi[1][0]


class ComputedTorque:
    """Inner loop ``tau = S^T M S (u - f_2) = H u + C(nu)`` (section 2.2) from a *model*.

    The model parameters may differ from the plant's (modelling-error study, section 3.3.2).
    """

    def __init__(self, model: RobotParams) -> None:
        self.model = model
        self.h11, self.h12 = reduced_inertia(model)
        self._hr, self._c, self._mcd = 0.5 * model.r, model.c, model.m_c * model.d

    def torque(self, u: Vector2, v: float, w: float) -> Vector2:
        """Wheel torques ``(tau_r, tau_l)`` that give ``nu' = u`` in the model."""
        return computed_torque(self.h11, self.h12, self._mcd, self._hr, self._c, u[0], u[1],
                               v, w)


def computed_torque(h11: Value, h12: Value, mcd: Value, half_r: Value, c: Value, u0: Value,
                    u1: Value, v: Value, w: Value) -> tuple[Value, Value]:
    """``tau = H u + C(nu)`` (section 2.2) with ``H = [[h11, h12], [h12, h11]]`` and the bias
    :func:`~dpf_sim.model.bias_torques` (``mcd = m_c d``); floats or arrays."""
    c_r, c_l = bias_torques(mcd, half_r, c, v, w)
    return h11 * u0 + h12 * u1 + c_r, h12 * u0 + h11 * u1 + c_l


# --- output types ------------------------------------------------------------------------------

def type_i(k: Kinematics) -> tuple[Matrix2, Vector2]:
    """Type I ``y = (x_l, y_l)``: ``y'' = Phi u + b`` (eqs. 18-23)."""
    return k.ju, k.a0


def type_ii(k: Kinematics, p: RobotParams) -> tuple[Matrix2, Vector2]:
    """Type II ``y = (x_l, phi)`` (eq. 26)."""
    return (k.ju[0], (p.c, -p.c)), (k.a0[0], 0.0)


def type_iii(k: Kinematics, p: RobotParams) -> tuple[Matrix2, Vector2]:
    """Type III ``y = (y_l, phi)``."""
    return (k.ju[1], (p.c, -p.c)), (k.a0[1], 0.0)


def type_iv(k: Kinematics, p: RobotParams, grad: Vector2, hess: Matrix2
            ) -> tuple[Matrix2, Vector2, float]:
    """Type IV ``y = (h_1(P_l), h_2 = v)`` (eqs. 27-33) for a distance-like ``h_1``.

    ``grad`` and ``hess`` are the gradient and Hessian of ``h_1`` at ``P_l``. Returns
    ``(Phi, b, h_1')`` with ``h_1'' = Phi[0] u + b[0]``, ``h_2' = Phi[1] u``.
    """
    (ju00, ju01), (ju10, ju11) = k.ju
    (g00, g01), (g10, g11) = hess
    row0, row1, b1, h_dot = type_iv_rows(grad[0], grad[1], g00, g01, g10, g11,
                                         (ju00, ju01, ju10, ju11), k.a0, k.vx_l, k.vy_l)
    hr = 0.5 * p.r
    return ((row0, row1), (hr, hr)), (b1, 0.0), h_dot


def type_iv_rows(gx: Value, gy: Value, g00: Value, g01: Value, g10: Value, g11: Value,
                 ju: tuple[Value, Value, Value, Value], a0: tuple[Value, Value], vx: Value,
                 vy: Value) -> tuple[Value, Value, Value, Value]:
    """Type IV's first row (eqs. 29-31) for ``h_1`` with gradient ``g`` and Hessian
    ``G = [[g00, g01], [g10, g11]]`` at ``P_l``: ``h_1'' = Phi_0 u + b_1`` with

        Phi_0 = g^T Ju,   b_1 = g.a0 + P_l'^T G P_l',   h_1' = g.P_l'

    Returns ``(Phi_00, Phi_01, b_1, h_1')``; the second row is ``(r/2, r/2)``, drift 0.
    """
    ju00, ju01, ju10, ju11 = ju
    curv = vx * (g00 * vx + g01 * vy) + vy * (g10 * vx + g11 * vy)
    return (gx * ju00 + gy * ju10, gx * ju01 + gy * ju11, gx * a0[0] + gy * a0[1] + curv,
            gx * vx + gy * vy)


def signed_distance_rows(nx: Value, ny: Value, tx: Value, ty: Value, kappa: Value, h: Value,
                         ju: tuple[Value, Value, Value, Value], a0: tuple[Value, Value],
                         vx: Value, vy: Value) -> tuple[Value, Value, Value, Value]:
    """:func:`type_iv_rows` for ``h_1`` the signed distance (eq. 30): gradient the left normal
    ``n``, Hessian ``-k / (1 - k h) t t^T``
    (:func:`~dpf_control.core.paths.geometry.distance_hessian`)."""
    q = -kappa / (1.0 - kappa * h)
    qtx, qty = q * tx, q * ty
    return type_iv_rows(nx, ny, qtx * tx, qtx * ty, qtx * ty, qty * ty, ju, a0, vx, vy)


def type_iv_implicit(k: Kinematics, p: RobotParams,
                     f: Callable[[float, float], float],
                     grad: Callable[[float, float], Vector2],
                     hess: Callable[[float, float], Matrix2]
                     ) -> tuple[Matrix2, Vector2, float, float]:
    """Eq. (31): ``h_1 = f(x_l, y_l)`` for a path given implicitly by ``f(x, y) = 0``.

    ``f`` is a measure of closeness, not the distance; with its gradient and Hessian the
    decoupling is that of :func:`type_iv`. Returns ``(Phi, b, h_1, h_1')``.
    """
    phi_m, b, h_dot = type_iv(k, p, grad(k.x_l, k.y_l), hess(k.x_l, k.y_l))
    return phi_m, b, f(k.x_l, k.y_l), h_dot


def det_type_i(phi: float, p: RobotParams, L: float) -> float:
    """``det Phi = -r^2 (d + L) / (2 b)`` (PAPER_NOTES 5)."""
    del phi
    return -p.r**2 * (p.d + L) / (2.0 * p.b)


def det_type_ii(phi: float, p: RobotParams) -> float:
    """``det Phi_II = -2 c^2 b cos phi`` (section 2.3)."""
    return -2.0 * p.c**2 * p.b * math.cos(phi)


def det_type_iii(phi: float, p: RobotParams) -> float:
    """``det Phi_III = -2 c^2 b sin phi``: singular iff ``sin phi = 0``."""
    return -2.0 * p.c**2 * p.b * math.sin(phi)


def det_type_iv_line(phi: float, p: RobotParams, L: float, A: float, B: float) -> float:
    """``det Phi = r c (d + L) (B cos phi - A sin phi) / sqrt(A^2 + B^2)`` (line ``Ax+By+C=0``)."""
    return p.r * p.c * (p.d + L) * (B * math.cos(phi) - A * math.sin(phi)) / math.hypot(A, B)


def det_type_iv_circle(x_c: float, y_c: float, phi: float, p: RobotParams, L: float,
                       x_f: float, y_f: float) -> float:
    """``det Phi = r c (d + L) ((y_c - y_f) cos phi - (x_c - x_f) sin phi) / d_c`` (circle)."""
    x_l, y_l = x_c + L * math.cos(phi), y_c + L * math.sin(phi)
    d_c = math.hypot(x_l - x_f, y_l - y_f)
    return (p.r * p.c * (p.d + L) / d_c
            * ((y_c - y_f) * math.cos(phi) - (x_c - x_f) * math.sin(phi)))
