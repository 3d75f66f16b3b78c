"""The LABMATE model of sections 2.1-2.2: constraints, inertia, and the reduced dynamics.

Generalised coordinates ``q = (x_c, y_c, phi, theta_r, theta_l)``; wheel rates
``nu = (theta_r', theta_l')`` (right first, PAPER_NOTES slip 1); state
``x = (x_c, y_c, phi, theta_r, theta_l, theta_r', theta_l')``.

The matrix functions (``A``, ``S``, ``M``, ``V``, ``S_dot``) are the paper's, as numpy arrays, for
reference and tests. The simulator uses the closed forms below them, in plain floats: with
``v`` the forward speed of ``P_o`` and ``w`` the yaw rate,

    v = r/2 (nu_1 + nu_2),   w = c (nu_1 - nu_2),   c = r / (2 b)

the reduced dynamics ``S^T M S nu' + S^T M S' nu + S^T V = tau`` (PAPER_NOTES 9) become

    H nu' + C(nu) = tau,   H = P^T diag(m, I_o) P + I_w 1,   P = [[r/2, r/2], [c, -c]]
    C(nu) = P^T [-m_c d w^2, m_c d v w]            (bias_torques)

(``H = S^T M S`` is constant; ``C`` does no work: ``nu . C = 0``.)

A payload (:class:`~dpf_sim.params.PlantOptions`) is one more rigid body on the platform; see
:func:`mass_properties` for the general form the plant integrates.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from dpf_sim.params import PlantOptions, RobotParams

Value = Any
"""A float, or an array of them (one per robot). ``Any`` to the type checker: the arithmetic is
written once for both, and a ``float | ndarray`` union does not survive it (numpy's operators
on a float give ``float | ndarray``)."""

STATE_SIZE = 7
STATE_NAMES = ('x_c', 'y_c', 'phi', 'theta_r', 'theta_l', 'theta_r_dot', 'theta_l_dot')
SLIP_STATE_SIZE = 10
SLIP_STATE_NAMES = (*STATE_NAMES, 'sigma_r', 'sigma_l', 'v_lat')
"""The state with wheel slip (``PlantOptions.slip``, :mod:`dpf_sim.slip`): the seven above
(``theta_i'`` the wheels' own rates) and the slip speeds of the contacts, ``sigma_i`` (m/s,
the forward speed of wheel ``i``'s contact point over the floor) and ``v_lat`` (the lateral
speed of ``P_o``). All three zero: rolling."""


# --- the paper's matrices ----------------------------------------------------------------------

def A(q: np.ndarray, p: RobotParams) -> np.ndarray:
    """Constraint matrix of eq. (5): ``A(q) q' = 0`` (eqs. 1-3)."""
    s, co = math.sin(q[2]), math.cos(q[2])
    return np.array([
        [-s, co, -p.d, 0.0, 0.0],
        [-co, -s, -p.b, p.r, 0.0],
        [-co, -s, p.b, 0.0, p.r],
    ])


def S(q: np.ndarray, p: RobotParams) -> np.ndarray:
    """Null-space basis ``S(q)`` of section 2.2, ``A S = 0``, ``q' = S nu``."""
    s, co, c, b, d = math.sin(q[2]), math.cos(q[2]), p.c, p.b, p.d
    return np.array([
        [c * (b * co - d * s), c * (b * co + d * s)],
        [c * (b * s + d * co), c * (b * s - d * co)],
        [c, -c],
        [1.0, 0.0],
        [0.0, 1.0],
    ])


def S_dot(q: np.ndarray, nu: np.ndarray, p: RobotParams) -> np.ndarray:
    """Time derivative ``S' = dS/dphi * phi'`` with ``phi' = c (nu_1 - nu_2)``."""
    s, co, c, b, d = math.sin(q[2]), math.cos(q[2]), p.c, p.b, p.d
    phi_dot = c * (nu[0] - nu[1])
    dS = np.array([
        [c * (-b * s - d * co), c * (-b * s + d * co)],
        [c * (b * co - d * s), c * (b * co + d * s)],
        [0.0, 0.0],
        [0.0, 0.0],
        [0.0, 0.0],
    ])
    return dS * phi_dot


def M(q: np.ndarray, p: RobotParams) -> np.ndarray:
    """Inertia matrix ``M(q)`` of eq. (11)."""
    s, co, k = math.sin(q[2]), math.cos(q[2]), 2.0 * p.m_w * p.d
    return np.array([
        [p.m, 0.0, k * s, 0.0, 0.0],
        [0.0, p.m, -k * co, 0.0, 0.0],
        [k * s, -k * co, p.I, 0.0, 0.0],
        [0.0, 0.0, 0.0, p.I_w, 0.0],
        [0.0, 0.0, 0.0, 0.0, p.I_w],
    ])


def V(q: np.ndarray, q_dot: np.ndarray, p: RobotParams) -> np.ndarray:
    """Velocity-dependent forces ``V(q, q')`` of eq. (11)."""
    s, co, k = math.sin(q[2]), math.cos(q[2]), 2.0 * p.m_w * p.d * q_dot[2] ** 2
    return np.array([k * co, k * s, 0.0, 0.0, 0.0])


E = np.vstack([np.zeros((3, 2)), np.eye(2)])
"""Input matrix ``E`` of eq. (11)."""


# --- closed forms used by the simulator and the controller -------------------------------------

def reduced_inertia(p: RobotParams) -> tuple[float, float]:
    """``H = S^T M S`` (constant, symmetric, equal diagonal): returns ``(H_11, H_12)``."""
    k = p.m * p.r**2 / 4.0
    j = p.I_o * p.c**2
    return k + j + p.I_w, k - j


def bias_torques(s_x: Value, half_r: Value, c: Value, v: Value, w: Value
                 ) -> tuple[Value, Value]:
    """The velocity terms of the reduced dynamics as wheel torques, ``(C_r, C_l)``:

        C(nu) = S^T M S' nu + S^T V = P^T (-s_x w^2, s_x v w),   P = [[r/2, r/2], [c, -c]]

    the part of eq. (12) without ``nu'`` (there ``f_2 = -(S^T M S)^-1 C(nu)``; PAPER_NOTES 9
    for the reduced form), with ``s_x = m_c d`` (:func:`mass_properties` with a payload),
    ``half_r = r/2``, ``v``, ``w`` the forward speed of ``P_o`` and the yaw rate: a centripetal
    force ``-s_x w^2`` along ``X`` and a Coriolis moment ``s_x v w``. ``C`` does no work
    (``nu . C = 0``). Floats or numpy arrays (one value per robot): the one formula the plant,
    the computed torque, the adaptive law and the speed plan use.
    """
    force = -s_x * w * w
    moment = s_x * v * w
    hf, cm = half_r * force, c * moment
    return hf + cm, hf - cm


def reduced_bias(nu_r: float, nu_l: float, p: RobotParams) -> tuple[float, float]:
    """``C(nu) = S^T M S' nu + S^T V`` at the wheel rates ``nu`` (:func:`bias_torques`)."""
    return bias_torques(p.m_c * p.d, 0.5 * p.r, p.c, forward_speed(nu_r, nu_l, p),
                        yaw_rate(nu_r, nu_l, p))


def forward_speed(nu_r: float, nu_l: float, p: RobotParams) -> float:
    """Forward speed of ``P_o``, ``h_2 = r/2 (nu_1 + nu_2)`` (eq. 28)."""
    return 0.5 * p.r * (nu_r + nu_l)


def yaw_rate(nu_r: float, nu_l: float, p: RobotParams) -> float:
    """``phi' = c (nu_1 - nu_2)``."""
    return p.c * (nu_r - nu_l)


def wheel_rates(v: float, w: float, p: RobotParams) -> tuple[float, float]:
    """Wheel rates ``(theta_r', theta_l')`` for a forward speed ``v`` of ``P_o`` and yaw rate."""
    return (v + p.b * w) / p.r, (v - p.b * w) / p.r


def state_from_pose(
    x_o: float, y_o: float, yaw: float, p: RobotParams, speed: float = 0.0, yaw_rate: float = 0.0
) -> tuple[float, ...]:
    """State for base_link ``P_o`` at ``(x_o, y_o, yaw)`` moving at ``speed`` and ``yaw_rate``."""
    nu_r, nu_l = wheel_rates(speed, yaw_rate, p)
    return (x_o + p.d * math.cos(yaw), y_o + p.d * math.sin(yaw), yaw, 0.0, 0.0, nu_r, nu_l)


def slip_state(x: Sequence[float] | np.ndarray) -> tuple[float, ...]:
    """A state in the layout of :data:`SLIP_STATE_NAMES`: a seven-entry one rolls (zero
    slips), a ten-entry one is returned as floats."""
    if len(x) == STATE_SIZE:
        return (*map(float, x), 0.0, 0.0, 0.0)
    if len(x) == SLIP_STATE_SIZE:
        return tuple(map(float, x))
    raise ValueError(f'a plant state has {STATE_SIZE} or {SLIP_STATE_SIZE} entries, '
                     f'got {len(x)}')


def chassis_twist(x: tuple[float, ...] | np.ndarray, p: RobotParams
                  ) -> tuple[float, float, float]:
    """Twist of base_link ``(v, v_lat, w)`` (forward, lateral speed of ``P_o``, yaw rate):
    from the wheel rates for a seven-entry state (rolling), with the slips for a ten-entry one,
    ``v = (r (nu_1 + nu_2) + sigma_r + sigma_l) / 2``,
    ``w = (r (nu_1 - nu_2) + sigma_r - sigma_l) / (2 b)``."""
    if len(x) == STATE_SIZE:
        return forward_speed(x[5], x[6], p), 0.0, yaw_rate(x[5], x[6], p)
    v = (p.r * (x[5] + x[6]) + x[7] + x[8]) * 0.5
    w = (p.r * (x[5] - x[6]) + x[7] - x[8]) * (1.0 / (2.0 * p.b))
    return v, x[9], w


def base_pose(x: tuple[float, ...] | np.ndarray, p: RobotParams) -> tuple[float, float, float]:
    """Pose ``(x_o, y_o, yaw)`` of base_link ``P_o = P_c - d (cos phi, sin phi)``."""
    return x[0] - p.d * math.cos(x[2]), x[1] - p.d * math.sin(x[2]), x[2]


def kinetic_energy(x: tuple[float, ...] | np.ndarray, p: RobotParams,
                   options: PlantOptions | None = None) -> float:
    """``T = 1/2 q'^T M q' = 1/2 nu^T H nu`` (with the payload of ``options`` if any).

    For a state with slip (ten entries), with the chassis twist ``(u, s, w)``
    (:func:`chassis_twist`) and the wheels' own rates ``omega_i``:
    ``T = 1/2 m (u^2 + s^2) + s_x w s - s_y w u + 1/2 i_o w^2 + 1/2 i_w (omega_r^2 +
    omega_l^2)`` (:func:`mass_properties`).
    """
    mp = mass_properties(p, options)
    if len(x) == SLIP_STATE_SIZE:
        u, s, w = chassis_twist(x, p)
        return (0.5 * mp.m * (u * u + s * s) + mp.s_x * w * s - mp.s_y * w * u
                + 0.5 * mp.i_o * w * w + 0.5 * mp.i_w * (x[5] ** 2 + x[6] ** 2))
    h11, h12, h22 = reduced_inertia_matrix(mp, p)
    nu_r, nu_l = x[5], x[6]
    return 0.5 * (h11 * nu_r**2 + h22 * nu_l**2 + 2.0 * h12 * nu_r * nu_l)


# --- a payload on the platform ------------------------------------------------------------------

class MassProperties(NamedTuple):
    """Mass properties of everything that moves with the platform, in the frame of ``P_o``.

    ``m`` the total mass, ``s_x``/``s_y`` its first moments ``sum m_i x_i``/``sum m_i y_i``
    (``x`` forward, ``y`` left), ``i_o`` the inertia about the vertical through ``P_o``,
    ``i_w`` a wheel's spin inertia.
    """

    m: float
    s_x: float
    s_y: float
    i_o: float
    i_w: float


def mass_properties(p: RobotParams, options: PlantOptions | None = None) -> MassProperties:
    """The platform (``m_c`` at ``(d, 0)``), the two wheels (``m_w`` at ``(0, +-b)``) and the
    payload ``m_p`` at ``(x_p, y_p)`` with its own inertia ``I_p``:

        m = m_c + 2 m_w + m_p,   s_x = m_c d + m_p x_p,   s_y = m_p y_p
        i_o = I_c + m_c d^2 + 2 (I_m + m_w b^2) + I_p + m_p (x_p^2 + y_p^2)

    Without a payload ``(m, s_x, 0, I_o)`` are the paper's ``m``, ``m_c d`` and ``I_o``.
    """
    m_p = x_p = y_p = i_p = 0.0
    if options is not None and options.has_payload:
        m_p, x_p, y_p = options.payload_mass, options.payload_x, options.payload_y
        i_p = options.payload_inertia
    return MassProperties(
        m=p.m + m_p, s_x=p.m_c * p.d + m_p * x_p, s_y=m_p * y_p,
        i_o=p.I_o + i_p + m_p * (x_p * x_p + y_p * y_p), i_w=p.I_w)


def reduced_inertia_matrix(mp: MassProperties, p: RobotParams) -> tuple[float, float, float]:
    """``H = P^T [[m, -s_y], [-s_y, i_o]] P + i_w 1`` as ``(H_11, H_12, H_22)``.

    Newton-Euler for each body ``i`` at ``(x_i, y_i)`` with ``P_o`` moving at ``v X`` and
    turning at ``w``: its acceleration is ``(v' - y_i w' - x_i w^2) X + (v w + x_i w' - y_i
    w^2) Y``; summing the forces along ``X`` and the moments about ``P_o`` gives

        m v' - s_y w' - s_x w^2 = F,    i_o w' - s_y v' + s_x v w = M

    with ``tau = P^T (F, M) + i_w nu'``. A lateral offset ``s_y`` makes ``H_11 != H_22``.
    """
    k = mp.m * p.r**2 / 4.0
    j = mp.i_o * p.c**2
    cross = p.r * p.c * mp.s_y
    return k + j + mp.i_w - cross, k - j, k + j + mp.i_w + cross


def reduced_bias_general(nu_r: float, nu_l: float, mp: MassProperties, p: RobotParams
                         ) -> tuple[float, float]:
    """``C(nu) = P^T (-s_x w^2, s_x v w)`` with a payload (:func:`bias_torques`)."""
    return bias_torques(mp.s_x, 0.5 * p.r, p.c, forward_speed(nu_r, nu_l, p),
                        yaw_rate(nu_r, nu_l, p))
