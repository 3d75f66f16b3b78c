"""The wheel-ground contacts of the slip model (``PlantOptions.slip``): normal loads and the
constants of the contact dynamics.

**Normal loads** (:func:`contact_loads`). The platform stands on its two driving wheels (at
``(0, -b)`` right and ``(0, +b)`` left in base_link) and four passive casters at its corners,
``(+-a/2, +-b)``, which are frictionless (they carry normal load only). The loads are static
(no load transfer: the height of the centre of mass is not given). With the weight
``m g`` and the first moments ``s_x``, ``s_y`` of everything on the platform
(:func:`dpf_sim.model.mass_properties`), the moment about the axle puts

    N_casters = g |s_x| / (a/2)

on the casters on the side of the centre of mass (the front pair when ``s_x > 0``, the other
pair carrying nothing), the axle the rest, ``N_axle = m g - N_casters``; and as every contact is
at ``y = +-b``, the moment about the X axis splits every pair between left and right in the
same ratio:

    N_left = N_axle (1 + s_y / (m b)) / 2,    N_right = N_axle (1 - s_y / (m b)) / 2

(about 113 N per driving wheel for the LABMATE: ``m_c`` 30 kg at ``d = 0.3`` m, wheels 1 kg,
``a = 2`` m). A centre of mass beyond the caster line (``|s_x| > m a/2``) or outside the track
(``|s_y| > m b``) tips the robot over: refused. A wheel transmits at most ``mu N_i r`` of
torque to the floor (the traction limit).

**Friction** (:mod:`dpf_sim.slip`): Coulomb, static = kinetic ``mu``, in three directions: the
longitudinal force ``F_i`` of each driving wheel, ``|F_i| <= mu N_i``, and the lateral force
``L`` of the axle, ``|L| <= mu (N_r + N_l)``, shared by the two wheels in proportion to their
normal loads (``L_i = L N_i / (N_r + N_l)``, so ``|L_i| <= mu N_i``; only the sum enters the
dynamics). Each direction saturates on its own: a square friction pyramid around Coulomb's
circular cone (``|F_i|`` and ``|L_i|`` each up to ``mu N_i``), which gives a wheel asked for
both at once up to ``sqrt(2)`` times the grip of the circle.

**Dynamics.** With the chassis twist ``(u, s, w)`` (forward and lateral speed of ``P_o`` in
base_link, yaw rate) and the wheels' own rates ``omega_i``, Newton-Euler for every body on the
platform (wheels' translation and ``I_m`` included, as in
:func:`dpf_sim.model.reduced_inertia_matrix`) and for the wheels' spin read

    m (u' - w s) - s_y w' - s_x w^2 = F_r + F_l
    m (s' + w u) + s_x w' - s_y w^2 = L
    s_x (s' + w u) - s_y (u' - w s) + i_o w' = b (F_r - F_l)
    I_w omega_i' = tau_i - f omega_i - F_c tanh(omega_i / eps) - r F_i

and the contacts slide at ``sigma_r = u + b w - r omega_r``, ``sigma_l = u - b w - r omega_l``
(longitudinal) and ``s`` (lateral). Rolling (all three zero) gives back eq. (12) exactly. The
slip accelerations are affine in the contact forces ``f = (F_r, F_l, L)``:
``sigma' = a_0 + W f`` with ``W = J M^-1 J^T`` (constant, symmetric positive definite),
``J`` the rows of the slips in ``(u, s, w, omega_r, omega_l)`` and ``M`` the mass matrix
``[[m, 0, -s_y], [0, m, s_x], [-s_y, s_x, i_o]]`` (chassis) with ``I_w`` (each wheel).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, NamedTuple

import numpy as np

from dpf_sim.model import mass_properties
from dpf_sim.params import PlantOptions, RobotParams

GRAVITY = 9.81
"""Gravitational acceleration (m/s^2)."""


class ContactLoads(NamedTuple):
    """Static normal loads (N): ``right``, ``left`` driving wheel; ``casters``, all casters
    (the pair on the side of the centre of mass; split left/right as the wheels are)."""

    right: float
    left: float
    casters: float

    @property
    def axle(self) -> float:
        """Load on the driving axle, ``N_r + N_l``."""
        return self.right + self.left


def contact_loads(params: RobotParams, options: PlantOptions | None = None,
                  gravity: float = GRAVITY) -> ContactLoads:
    """Normal loads of the platform (with the payload of ``options``) at rest on a level floor:

        N_casters = g |s_x| / (a/2),   N_axle = m g - N_casters
        N_r, N_l = N_axle (1 -+ s_y / (m b)) / 2

    Raises ``ValueError`` if the centre of mass is beyond the casters (``|s_x| > m a/2``) or
    outside the track (``|s_y| > m b``): the robot would tip over. The controller's traction
    limit of wheel ``i`` is ``mu N_i r``.
    """
    mp = mass_properties(params, options)
    half_a = 0.5 * params.a
    if abs(mp.s_x) > mp.m * half_a:
        raise ValueError(
            f'the centre of mass is {mp.s_x / mp.m:.4g} m ahead of the driving axle, beyond the '
            f'casters at +-{half_a:g} m (a/2): the robot tips over (payload '
            f'{_payload(options)})')
    if abs(mp.s_y) > mp.m * params.b:
        raise ValueError(
            f'the centre of mass is {mp.s_y / mp.m:.4g} m left of the axis of symmetry, '
            f'outside the track at +-{params.b:g} m (b): the robot tips over (payload '
            f'{_payload(options)})')
    casters = gravity * abs(mp.s_x) / half_a
    axle = mp.m * gravity - casters
    left = 0.5 * axle * (1.0 + mp.s_y / (mp.m * params.b))
    return ContactLoads(right=axle - left, left=left, casters=casters)


def _payload(options: PlantOptions | None) -> str:
    if options is None or not options.has_payload:
        return 'none'
    return f'{options.payload_mass:g} kg at ({options.payload_x:g}, {options.payload_y:g}) m'


Value = Any
"""A float, or an array of them (one per robot). ``Any`` to the type checker: the arithmetic is
written once for both, and a ``float | ndarray`` union does not survive it (numpy's operators
on a float give ``float | ndarray``)."""


@dataclass(frozen=True)
class SlipConstants:
    """Everything the slip dynamics of :mod:`dpf_sim.slip` needs of one robot (floats), or of a
    batch (each field a float when equal for all robots, else an ``(N,)`` array).

    ``G`` (``g00 .. g22``) is the inverse of the chassis mass matrix, ``W`` (``w_rr .. w_tt``,
    directions ``r``, ``l``, ``t`` for the lateral) and ``W^-1`` (``v_rr .. v_tt``) of the
    contact dynamics (module docstring), ``cap_*`` the friction capacities ``mu N``,
    ``has_coulomb`` whether any robot has dry wheel friction.
    """

    r: Value
    b: Value
    d: Value
    inv_2b: Value
    m: Value
    s_x: Value
    s_y: Value
    inv_iw: Value
    fv: Value
    fc: Value
    coul_k: Value
    g00: Value
    g01: Value
    g02: Value
    g11: Value
    g12: Value
    g22: Value
    w_rr: Value
    w_rl: Value
    w_rt: Value
    w_ll: Value
    w_lt: Value
    w_tt: Value
    v_rr: Value
    v_rl: Value
    v_rt: Value
    v_ll: Value
    v_lt: Value
    v_tt: Value
    cap_r: Value
    cap_l: Value
    cap_t: Value
    has_coulomb: bool

    def take(self, index: np.ndarray) -> SlipConstants:
        """The constants of the robots ``index`` of a batch."""
        return SlipConstants(**{f.name: (v[index] if isinstance(v, np.ndarray) else v)
                                for f in fields(self) for v in (getattr(self, f.name),)})


def slip_constants(params: RobotParams, options: PlantOptions,
                   gripping: bool = False) -> SlipConstants:
    """The constants of one robot; ``gripping``: infinite capacities (a robot without slip in
    a batch with slip). Raises ``ValueError`` for a robot that tips over
    (:func:`contact_loads`)."""
    mp = mass_properties(params, options)
    chassis = np.array([[mp.m, 0.0, -mp.s_y], [0.0, mp.m, mp.s_x], [-mp.s_y, mp.s_x, mp.i_o]])
    g = np.linalg.inv(chassis)
    g = 0.5 * (g + g.T)
    r, b = params.r, params.b
    jac = np.array([[1.0, 0.0, b, -r, 0.0], [1.0, 0.0, -b, 0.0, -r], [0.0, 1.0, 0.0, 0.0, 0.0]])
    m_inv = np.zeros((5, 5))
    m_inv[:3, :3] = g
    m_inv[3, 3] = m_inv[4, 4] = 1.0 / mp.i_w
    w = jac @ m_inv @ jac.T
    w = 0.5 * (w + w.T)
    v = np.linalg.inv(w)
    v = 0.5 * (v + v.T)
    if gripping:
        cap = (math.inf, math.inf, math.inf)
    else:
        loads = contact_loads(params, options)
        cap = (options.mu * loads.right, options.mu * loads.left, options.mu * loads.axle)
    return SlipConstants(
        r=r, b=b, d=params.d, inv_2b=1.0 / (2.0 * b), m=mp.m, s_x=mp.s_x, s_y=mp.s_y,
        inv_iw=1.0 / mp.i_w, fv=options.wheel_friction, fc=options.coulomb_friction,
        coul_k=1.0 / options.coulomb_speed,
        g00=float(g[0, 0]), g01=float(g[0, 1]), g02=float(g[0, 2]), g11=float(g[1, 1]),
        g12=float(g[1, 2]), g22=float(g[2, 2]),
        w_rr=float(w[0, 0]), w_rl=float(w[0, 1]), w_rt=float(w[0, 2]), w_ll=float(w[1, 1]),
        w_lt=float(w[1, 2]), w_tt=float(w[2, 2]),
        v_rr=float(v[0, 0]), v_rl=float(v[0, 1]), v_rt=float(v[0, 2]), v_ll=float(v[1, 1]),
        v_lt=float(v[1, 2]), v_tt=float(v[2, 2]),
        cap_r=cap[0], cap_l=cap[1], cap_t=cap[2],
        has_coulomb=options.coulomb_friction != 0.0)


def stack_constants(each: list[SlipConstants]) -> SlipConstants:
    """One :class:`SlipConstants` for a batch: a float where all robots agree, else an array."""
    out: dict[str, Any] = {}
    for f in fields(SlipConstants):
        values = [getattr(k, f.name) for k in each]
        if f.name == 'has_coulomb':
            out[f.name] = any(values)
        else:
            same = all(v == values[0] for v in values)
            out[f.name] = values[0] if same else np.asarray(values)
    return SlipConstants(**out)
