"""Fixed-step integration of the reduced dynamics (section 2.2, eq. 12).

``x' = [S(q) nu ; H^-1 (tau - C(nu) - f nu - F_c tanh(nu / eps))]`` with the torque ``tau``
held (zero-order hold) over a control period and integrated by classical RK4 in ``substeps``
equal steps. ``f`` is the optional viscous wheel friction, ``F_c`` the dry (Coulomb) friction
smoothed over ``|nu| < eps`` (:class:`~dpf_sim.params.PlantOptions`); ``tau`` is saturated to
the motor limit before it is held. With a payload, ``H`` and ``C`` are those of
:func:`dpf_sim.model.mass_properties` (``H`` no longer has equal diagonal entries when the
payload is off the axis of symmetry).

``Plant`` steps one robot in plain Python floats (fast for one robot); ``BatchPlant`` steps
``N`` robots at once on ``(N, 7)`` numpy arrays, each robot with its own parameters if wanted,
with the same results to rounding (``1e-12``). Its sines and cosines are numpy's (``make
bench`` rows ``core.sincos.*``: a hand-written vectorised kernel does not pay at the batch sizes
used).

With wheel slip (``PlantOptions.slip``) the state has ten entries (the slips of the contacts
after the seven above, :data:`dpf_sim.model.SLIP_STATE_NAMES`): a substep that starts rolling
with the contact forces within the friction capacities is the RK4 above, unchanged; the others
are :func:`dpf_sim.slip.slide` (one robot in floats, a batch in arrays: the same arithmetic).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple, cast

import numpy as np

from dpf_sim.contact import SlipConstants, slip_constants, stack_constants
from dpf_sim.model import (
    SLIP_STATE_SIZE,
    STATE_SIZE,
    bias_torques,
    mass_properties,
    reduced_inertia_matrix,
    slip_state,
)
from dpf_sim.params import PlantOptions, RobotParams
from dpf_sim.slip import ARRAY, FLOAT, contact_forces, rolling_holds, slide

State = tuple[float, float, float, float, float, float, float]


def _clip(value: float, limit: float) -> float:
    return -limit if value < -limit else limit if value > limit else value


class Plant:
    """One robot: state derivative and RK4 steps with the torque held."""

    def __init__(self, params: RobotParams, options: PlantOptions | None = None) -> None:
        self.params = params
        self.set_options(options or PlantOptions())

    def set_options(self, options: PlantOptions) -> None:
        """Change the plant effects (friction, limit, payload, slip) from the next step on.

        With ``options.slip``, options that tip the robot over are refused (``ValueError``,
        the plant unchanged; :func:`dpf_sim.contact.contact_loads`)."""
        params = self.params
        contacts = slip_constants(params, options) if options.slip else None
        self.options = options
        mp = mass_properties(params, options)
        h11, h12, h22 = reduced_inertia_matrix(mp, params)
        det = h11 * h22 - h12 * h12
        self._inv11 = h22 / det
        self._inv12 = -h12 / det
        self._inv22 = h11 / det
        self._half_r = 0.5 * params.r
        self._c = params.c
        self._d = params.d
        self._mcd = mp.s_x
        self._fv = options.wheel_friction
        self._fc = options.coulomb_friction
        self._inv_eps = 1.0 / options.coulomb_speed
        self._slip = contacts

    def saturate(self, tau_r: float, tau_l: float) -> tuple[float, float]:
        """Torque actually applied: clipped to ``+-torque_limit``."""
        limit = self.options.torque_limit
        return _clip(tau_r, limit), _clip(tau_l, limit)

    def friction_torque(self, nu_r: float, nu_l: float) -> tuple[float, float]:
        """Friction torques on the wheels, ``-f nu - F_c tanh(nu / eps)`` (N m)."""
        fr, fc, k = self.options.wheel_friction, self._fc, self._inv_eps
        return (-fr * nu_r - fc * math.tanh(k * nu_r), -fr * nu_l - fc * math.tanh(k * nu_l))

    def _rates(self, phi: float, nu_r: float, nu_l: float, tau_r: float, tau_l: float
               ) -> tuple[float, float, float, float, float]:
        """``(x_c', y_c', phi', theta_r'', theta_l'')``: the part of eq. (12) that depends on
        the state, which is through ``(phi, theta_r', theta_l')`` only."""
        hr, c = self._half_r, self._c
        v = hr * (nu_r + nu_l)
        w = c * (nu_r - nu_l)
        cs, sn = math.cos(phi), math.sin(phi)
        dw = self._d * w
        c_r, c_l = bias_torques(self._mcd, hr, c, v, w)
        fr = self._fv
        f_r = tau_r - fr * nu_r - c_r
        f_l = tau_l - fr * nu_l - c_l
        if self._fc:
            f_r -= self._fc * math.tanh(self._inv_eps * nu_r)
            f_l -= self._fc * math.tanh(self._inv_eps * nu_l)
        return (v * cs - dw * sn, v * sn + dw * cs, w,
                self._inv11 * f_r + self._inv12 * f_l, self._inv12 * f_r + self._inv22 * f_l)

    def derivative(self, x: Sequence[float], tau_r: float, tau_l: float) -> State:
        """``x'`` of eq. (12) for an already saturated torque."""
        dx, dy, dphi, acc_r, acc_l = self._rates(x[2], x[5], x[6], tau_r, tau_l)
        return (dx, dy, dphi, x[5], x[6], acc_r, acc_l)

    def step(self, x: Sequence[float], tau: Sequence[float], period: float, substeps: int = 1
             ) -> tuple[float, ...]:
        """Advance ``period`` s with ``tau = (tau_r, tau_l)`` held, in ``substeps`` RK4 steps.

        Classical RK4, ``y + h/6 (k1 + 2 k2 + 2 k3 + k4)``. The derivative depends on
        ``(phi, theta_r', theta_l')`` only, so each stage evaluates :meth:`_rates` at those three
        stage values (the same, bit for bit, as stepping all seven). A subclass that overrides
        :meth:`derivative` is stepped through it. With ``options.slip`` the state has ten
        entries (a seven-entry one is taken as rolling) and so has the result
        (:mod:`dpf_sim.slip`).
        """
        tau_r, tau_l = self.saturate(tau[0], tau[1])
        h = period / substeps
        if self._slip is not None:
            return self._step_slip(x, tau_r, tau_l, h, substeps)
        if type(self).derivative is not Plant.derivative:
            return self._step_generic(x, tau_r, tau_l, h, substeps)
        return self._rk4(x, tau_r, tau_l, h, substeps)

    def _rk4(self, x: Sequence[float], tau_r: float, tau_l: float, h: float, substeps: int
             ) -> State:
        """``substeps`` RK4 steps of eq. (12) of length ``h`` (the first seven entries of
        ``x``)."""
        hh, h6 = 0.5 * h, h / 6.0
        rates = self._rates
        x0, x1, x2, x3, x4, x5, x6 = x
        for _ in range(substeps):
            a0, a1, a2, a5, a6 = rates(x2, x5, x6, tau_r, tau_l)
            r1, l1 = x5 + hh * a5, x6 + hh * a6
            b0, b1, b2, b5, b6 = rates(x2 + hh * a2, r1, l1, tau_r, tau_l)
            r2, l2 = x5 + hh * b5, x6 + hh * b6
            c0, c1, c2, c5, c6 = rates(x2 + hh * b2, r2, l2, tau_r, tau_l)
            r3, l3 = x5 + h * c5, x6 + h * c6
            d0, d1, d2, d5, d6 = rates(x2 + h * c2, r3, l3, tau_r, tau_l)
            x0 = x0 + h6 * (a0 + 2.0 * b0 + 2.0 * c0 + d0)
            x1 = x1 + h6 * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
            x2 = x2 + h6 * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
            x3 = x3 + h6 * (x5 + 2.0 * r1 + 2.0 * r2 + r3)
            x4 = x4 + h6 * (x6 + 2.0 * l1 + 2.0 * l2 + l3)
            x5 = x5 + h6 * (a5 + 2.0 * b5 + 2.0 * c5 + d5)
            x6 = x6 + h6 * (a6 + 2.0 * b6 + 2.0 * c6 + d6)
        return (x0, x1, x2, x3, x4, x5, x6)

    def _step_slip(self, x: Sequence[float], tau_r: float, tau_l: float, h: float,
                   substeps: int) -> tuple[float, ...]:
        """Slip on: each substep that starts rolling and keeps its contact forces within the
        friction capacities is :meth:`_rk4` (eq. 12 as without slip); the others are
        :func:`dpf_sim.slip.slide`."""
        k = self._slip
        assert k is not None
        st = slip_state(x)
        for _ in range(substeps):
            if (st[7] == 0.0 and st[8] == 0.0 and st[9] == 0.0
                    and rolling_holds(k, st, tau_r, tau_l, FLOAT)):
                st = (*self._rk4(st[:7], tau_r, tau_l, h, 1), 0.0, 0.0, 0.0)
            else:
                st = tuple(slide(k, st, tau_r, tau_l, h, FLOAT))
        return st

    def contact_forces(self, x: Sequence[float], tau: Sequence[float]) -> tuple[float, float,
                                                                                float]:
        """With slip: the contact forces ``(F_r, F_l, L)`` (N, on the robot, in base_link:
        longitudinal at each wheel, lateral of the axle) at ``x`` under the torque ``tau``
        (saturated here), :func:`dpf_sim.slip.contact_forces`."""
        if self._slip is None:
            raise ValueError('contact forces need PlantOptions.slip')
        tau_r, tau_l = self.saturate(tau[0], tau[1])
        return contact_forces(self._slip, slip_state(x), tau_r, tau_l, FLOAT)

    def _step_generic(self, x: Sequence[float], tau_r: float, tau_l: float, h: float,
                      substeps: int) -> State:
        f = self.derivative
        y = tuple(x)
        for _ in range(substeps):
            k1 = f(y, tau_r, tau_l)
            k2 = f([a + 0.5 * h * b for a, b in zip(y, k1, strict=True)], tau_r, tau_l)
            k3 = f([a + 0.5 * h * b for a, b in zip(y, k2, strict=True)], tau_r, tau_l)
            k4 = f([a + h * b for a, b in zip(y, k3, strict=True)], tau_r, tau_l)
            y = tuple(
                a + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
                for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4, strict=True)
            )
        return y  # type: ignore[return-value]  # seven entries, as x


_WORK_ROWS = 28
_TRIG_REFRESH = 32   # BatchPlant.step: full sine and cosine at least every this many steps


class _Work(NamedTuple):
    """The preallocated work rows of :meth:`BatchPlant.advance` (each ``(N,)``): blocks of six
    rows ``(v, w, v', w', body-frame velocity of P_c x, y)`` for the first stage, the current
    stage and the RK4 sum, and single rows."""

    first: np.ndarray
    stage: np.ndarray
    acc: np.ndarray
    drive_v: np.ndarray
    drive_w: np.ndarray
    cs_own: np.ndarray
    sn_own: np.ndarray
    cd: np.ndarray
    sd: np.ndarray
    delta: np.ndarray
    z: np.ndarray
    coul: np.ndarray           # (2, N): the dry-friction torques


class BatchPlant:
    """``N`` robots at once: states ``(N, 7)``, torques ``(N, 2)``.

    ``params`` is one ``RobotParams`` for all robots or a sequence of ``N`` of them (for
    sweeps over parameters or mass errors).

    The same RK4 as :class:`Plant`, evaluated in the coordinates ``(v, w)`` (forward speed and
    yaw rate) instead of ``(theta_r', theta_l')``. In them eq. (12) reads, with the torque
    held and ``P = r/2 (H^-1_11 + H^-1_12)``, ``Q = c (H^-1_11 - H^-1_12)``,

        v' = P (tau_r + tau_l) + 2 P (r/2) m_c d w^2 - (2 P f / r) v
        w' = Q (tau_r - tau_l) - 2 Q c m_c d v w - (Q f / c) w
        (x_c, y_c)' = R(phi) (v, d w),   phi' = w,   theta_{r,l}' = (v +- b w) / r

    (the ``w^2`` and ``v w`` terms are ``-H^-1 C(nu)``, the bias of
    :func:`~dpf_sim.model.bias_torques`, folded into per-robot coefficients with a payload's
    ``s_x`` for ``m_c d``; ``test_batch`` checks them against :class:`Plant`, which calls it).
    RK4 commutes with this linear change of variables, so the result is the one of
    :class:`Plant` up to rounding (``1e-15``-ish). Each stage ``k`` evaluates ``R(phi_k)`` as
    ``R(phi) R(delta_k)`` with the small stage angle ``delta_k`` (``phi_k = phi + delta_k``),
    so ``R(phi)`` is carried from step to step (below) and each stage turns it by
    ``R(delta_k)``. States are worked on as ``(7, N)``
    rows in place with preallocated work rows (:meth:`advance`); :meth:`step` returns a new
    ``(N, 7)`` array, a transposed view of such rows (Fortran order). When the state passed to
    :meth:`step` is the array it returned last, with ``phi`` unchanged, ``R(phi)`` is that
    step's end rotation (the start one turned by the exact change of ``phi``), recomputed in
    full at least every 32 steps.
    """

    def __init__(
        self,
        params: RobotParams | Sequence[RobotParams],
        options: PlantOptions | Sequence[PlantOptions] | None = None,
    ) -> None:
        plist = [params] if isinstance(params, RobotParams) else list(params)
        if not plist:
            raise ValueError('BatchPlant needs at least one RobotParams')
        self._plist = plist
        self.size = None if len(plist) == 1 else len(plist)
        self._work: _Work | None = None
        self._carried: tuple[np.ndarray, np.ndarray] | None = None
        self._carry: tuple[np.ndarray, np.ndarray, int] | None = None
        self.set_options(options or PlantOptions())

    def set_options(self, options: PlantOptions | Sequence[PlantOptions]) -> None:
        """Plant effects for all robots (one ``PlantOptions``) or for each (a sequence of the
        batch's size); they apply from the next step on (e.g. a payload put on while moving).

        With ``f_r = tau_r + phi_r - C_r`` (``phi`` the friction torques), ``nu' = H^-1 f`` and
        ``(v', w') = P nu'``: ``v' = a_r f_r + a_l f_l``, ``w' = b_r f_r + b_l f_l`` with
        ``a = r/2 (H^-1_11 + H^-1_12, H^-1_12 + H^-1_22)``, ``b = c (H^-1_11 - H^-1_12,
        H^-1_12 - H^-1_22)`` (``a_r = a_l``, ``b_r = -b_l`` unless a payload is off the axis).

        With slip for any robot, options that tip one over are refused (``ValueError``, the
        plant unchanged).
        """
        plist = self._plist
        if isinstance(options, PlantOptions):
            olist = [options] * len(plist)
        else:
            olist = list(options)
            if len(olist) != len(plist) or len(plist) == 1:
                raise ValueError(f'expected one PlantOptions or {len(plist)} of them, '
                                 f'got {len(olist)}')
        self._slip = self._slip_constants(plist, olist)
        if isinstance(options, PlantOptions):
            self.options: PlantOptions | None = options
        else:
            self.options = olist[0] if all(o == olist[0] for o in olist) else None
        self.option_list = olist
        n_col = len(plist)

        def col(values: list[float]) -> np.ndarray | float:
            arr = np.asarray(values, dtype=float)
            return float(arr[0]) if n_col == 1 else arr

        pairs = list(zip(plist, olist, strict=True))
        ar, al, br, bl, sx = [], [], [], [], []
        for p, o in pairs:
            mp = mass_properties(p, o)
            h11, h12, h22 = reduced_inertia_matrix(mp, p)
            det = h11 * h22 - h12 * h12
            i11, i12, i22 = h22 / det, -h12 / det, h11 / det
            ar.append(0.5 * p.r * (i11 + i12))
            al.append(0.5 * p.r * (i12 + i22))
            br.append(p.c * (i11 - i12))
            bl.append(p.c * (i12 - i22))
            sx.append(mp.s_x)
        fv = [o.wheel_friction for o in olist]
        fc = [o.coulomb_friction for o in olist]
        self._limit = col([o.torque_limit for o in olist])
        self._any_limit = any(math.isfinite(o.torque_limit) for o in olist)
        self._half_r = col([0.5 * p.r for p in plist])
        self._c = col([p.c for p in plist])
        self._d = col([p.d for p in plist])
        self._b = col([p.b for p in plist])
        self._inv_r = col([1.0 / p.r for p in plist])
        self._gain_vr, self._gain_vl = col(ar), col(al)
        self._gain_wr, self._gain_wl = col(br), col(bl)
        hr = [0.5 * p.r for p in plist]
        self._coef_ww = col([(a + b) * h * s for a, b, h, s in zip(ar, al, hr, sx, strict=True)])
        self._coef_vw = col([-(a - b) * p.c * s
                             for a, b, p, s in zip(br, bl, plist, sx, strict=True)])
        self._cross_v = col([-(a - b) * p.c * s
                             for a, b, p, s in zip(ar, al, plist, sx, strict=True)])
        self._cross_w = col([(a + b) * h * s for a, b, h, s in zip(br, bl, hr, sx, strict=True)])
        self._fric_v = col([-f * (a + b) / p.r for f, a, b, p in zip(fv, ar, al, plist,
                                                                       strict=True)])
        self._fric_w = col([-f * (a - b) * p.b / p.r for f, a, b, p in zip(fv, br, bl, plist,
                                                                             strict=True)])
        self._fric_vw = col([-f * (a - b) * p.b / p.r for f, a, b, p in zip(fv, ar, al, plist,
                                                                              strict=True)])
        self._fric_wv = col([-f * (a + b) / p.r for f, a, b, p in zip(fv, br, bl, plist,
                                                                        strict=True)])
        self._coul = col(fc)
        self._coul_k = col([1.0 / o.coulomb_speed for o in olist])
        self._any_viscous = any(f != 0.0 for f in fv)
        self._any_coulomb = any(f != 0.0 for f in fc)
        self._coupled = any(o.payload_mass * o.payload_y != 0.0 for o in olist)

    @staticmethod
    def _slip_constants(plist: list[RobotParams], olist: list[PlantOptions]
                        ) -> SlipConstants | None:
        """The contact constants if any robot slips (the others grip: infinite capacity)."""
        if not any(o.slip for o in olist):
            return None
        return stack_constants([slip_constants(p, o, gripping=not o.slip)
                                for p, o in zip(plist, olist, strict=True)])

    def derivative(self, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """``x'`` of eq. (12) for every row of ``x`` (torques already saturated)."""
        phi, nu_r, nu_l = x[:, 2], x[:, 5], x[:, 6]
        hr, c = self._half_r, self._c
        v = hr * (nu_r + nu_l)
        w = c * (nu_r - nu_l)
        cs, sn = np.cos(phi), np.sin(phi)
        dw = self._d * w
        coul, k = self._coul, self._coul_k
        frictions = np.asarray([o.wheel_friction for o in self.option_list])
        visc = float(frictions[0]) if self.size is None else frictions
        f_r = tau[:, 0] - visc * nu_r - coul * np.tanh(k * nu_r)
        f_l = tau[:, 1] - visc * nu_l - coul * np.tanh(k * nu_l)
        out = np.empty_like(x)
        out[:, 0] = v * cs - dw * sn
        out[:, 1] = v * sn + dw * cs
        out[:, 2] = w
        out[:, 3] = nu_r
        out[:, 4] = nu_l
        dv = (self._gain_vr * f_r + self._gain_vl * f_l + self._coef_ww * w * w
              + self._cross_v * v * w)
        dwd = (self._gain_wr * f_r + self._gain_wl * f_l + self._coef_vw * v * w
               + self._cross_w * w * w)
        out[:, 5] = (dv + self._b * dwd) * self._inv_r
        out[:, 6] = (dv - self._b * dwd) * self._inv_r
        return out

    def saturate(self, tau_r: np.ndarray, tau_l: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Torques actually applied: clipped to ``+-torque_limit`` (new arrays if clipped)."""
        if self._any_limit:
            limit = self._limit
            return np.clip(tau_r, -limit, limit), np.clip(tau_l, -limit, limit)
        return tau_r, tau_l

    def step(self, x: np.ndarray, tau: np.ndarray, period: float, substeps: int = 1
             ) -> np.ndarray:
        """Advance every robot ``period`` seconds with its torque held; returns new states.

        ``x`` is not modified. The result has shape ``(N, 7)`` in Fortran order (the transpose
        of the ``(7, N)`` rows :meth:`advance` works on); with slip, ``(N, 10)``
        (:data:`dpf_sim.model.SLIP_STATE_NAMES`; ``(N, 7)`` states are taken as rolling).
        """
        x = np.asarray(x, dtype=float)
        size = SLIP_STATE_SIZE if self._slip is not None else STATE_SIZE
        if x.ndim != 2 or x.shape[1] not in (STATE_SIZE, size):
            raise ValueError(f'states must have shape (N, {size}), got {x.shape}')
        n = x.shape[0]
        if self.size is not None and n != self.size:
            raise ValueError(f'expected {self.size} states, got {n}')
        tau = np.asarray(tau, dtype=float)
        if tau.shape[-1:] != (2,):
            raise ValueError(f'torques must have shape (N, 2) or (2,), got {tau.shape}')
        tau_r = np.broadcast_to(tau[..., 0], (n,))
        tau_l = np.broadcast_to(tau[..., 1], (n,))
        if self._slip is not None:
            rows = np.zeros((size, n))
            rows[:x.shape[1]] = x.T
            self.advance(rows, tau_r, tau_l, period, substeps)
            return rows.T
        rows = np.empty((7, n))
        np.copyto(rows, x.T)
        # R(phi) of a state this method returned, if it is passed back unchanged
        carry, trig = self._carry, None
        if (carry is not None and x is carry[0] and carry[2] < _TRIG_REFRESH
                and np.array_equal(rows[2], carry[1][0])):
            trig = (carry[1][1], carry[1][2])
        buffer = self._carry_buffers(n)[0 if carry is None or carry[1] is not
                                        self._carry_buffers(n)[0] else 1]
        self.advance(rows, tau_r, tau_l, period, substeps, trig=trig,
                     trig_out=(buffer[1], buffer[2]))
        np.copyto(buffer[0], rows[2])
        out = rows.T
        self._carry = (out, buffer, 0 if trig is None else carry[2] + 1)  # type: ignore[index]  # carry set with trig
        return out

    def _carry_buffers(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Two sets of ``(phi, cos phi, sin phi)`` rows, used in turn by :meth:`step`."""
        if self._carried is None or self._carried[0].shape[1] != n:
            self._carried = (np.empty((3, n)), np.empty((3, n)))
            self._carry = None
        return self._carried

    def _scratch(self, n: int) -> _Work:
        if self._work is None or self._work.first.shape[1] != n:
            rows = np.empty((_WORK_ROWS, n))
            self._work = _Work(rows[0:6], rows[6:12], rows[12:18],  # type: ignore[call-arg]  # 3 + 8 + 1
                               *rows[18:26], rows[26:28])          # 3 blocks, 8 rows, 1 block
        return self._work

    def advance(self, rows: np.ndarray, tau_r: np.ndarray, tau_l: np.ndarray, period: float,
                substeps: int = 1, trig: tuple[np.ndarray, np.ndarray] | None = None,
                trig_out: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        """Advance the states ``rows`` (shape ``(7, N)``, one state per column; ``(10, N)``
        with slip) in place.

        ``tau_r``, ``tau_l``: ``(N,)`` torques, saturated here. ``trig``: ``(cos phi, sin phi)``
        of ``rows[2]`` if the caller has them already (they are not modified). ``trig_out``:
        arrays to receive ``(cos phi, sin phi)`` of the new ``phi``, by rotating those of the
        old one by the exact change of ``phi`` (to a few ulp).
        """
        n = rows.shape[1]
        if self.size is not None and n != self.size:
            raise ValueError(f'expected {self.size} states, got {n}')
        if substeps < 1:
            raise ValueError(f'substeps must be >= 1, got {substeps}')
        tau_r, tau_l = self.saturate(tau_r, tau_l)
        if self._slip is not None:
            self._advance_slip(rows, tau_r, tau_l, period / substeps, substeps, trig_out)
        else:
            self._advance_rolling(rows, tau_r, tau_l, period / substeps, substeps, trig,
                                  trig_out)

    def _advance_slip(self, rows: np.ndarray, tau_r: np.ndarray, tau_l: np.ndarray, h: float,
                      substeps: int, trig_out: tuple[np.ndarray, np.ndarray] | None) -> None:
        """With slip: per substep, the robots that start rolling and keep their contact forces
        within the capacities take :meth:`_advance_rolling` (eq. 12 as without slip), the
        others :func:`dpf_sim.slip.slide` (as :class:`Plant`)."""
        if rows.shape[0] != SLIP_STATE_SIZE:
            raise ValueError(f'with slip the states have {SLIP_STATE_SIZE} rows, '
                             f'got {rows.shape[0]}')
        k = self._slip
        assert k is not None
        for _ in range(substeps):
            rolling = ((rows[7] == 0.0) & (rows[8] == 0.0) & (rows[9] == 0.0)
                       & rolling_holds(k, cast(Sequence[Any], rows), tau_r, tau_l, ARRAY))
            if rolling.all():
                self._advance_rolling(rows[0:7], tau_r, tau_l, h, 1, None, None)
                continue
            index = np.flatnonzero(~rolling)
            sliding = list(rows[:, index])
            if rolling.any():
                part = rows[0:7].copy()
                self._advance_rolling(part, tau_r, tau_l, h, 1, None, None)
                rows[0:7, rolling] = part[:, rolling]
            rows[:, index] = slide(k.take(index), sliding, tau_r[index], tau_l[index], h,
                                        ARRAY)
        if trig_out is not None:
            np.cos(rows[2], out=trig_out[0])
            np.sin(rows[2], out=trig_out[1])

    def _advance_rolling(self, rows: np.ndarray, tau_r: np.ndarray, tau_l: np.ndarray,
                         h: float, substeps: int, trig: tuple[np.ndarray, np.ndarray] | None,
                         trig_out: tuple[np.ndarray, np.ndarray] | None) -> None:
        """``substeps`` RK4 steps of length ``h`` of eq. (12) in ``(v, w)`` (class docstring)
        on the rolling states ``rows[0:7]``, in place."""
        mul, add, sub = np.multiply, np.add, np.subtract
        wk = self._scratch(rows.shape[1])
        v, w = wk.first[0], wk.first[1]
        phi, nu_r, nu_l = rows[2], rows[5], rows[6]
        self._drive(tau_r, tau_l, wk)
        add(nu_r, nu_l, v)
        mul(v, self._half_r, v)
        sub(nu_r, nu_l, w)
        mul(w, self._c, w)
        if trig is None:
            np.sin(phi, out=wk.sn_own)
            np.cos(phi, out=wk.cs_own)
            cs, sn = wk.cs_own, wk.sn_own
        else:
            cs, sn = trig
        for sub_index in range(substeps):
            last = sub_index + 1 == substeps
            self._stages(wk, h)
            self._update(rows, wk, h, cs, sn, exact_phi=not last or trig_out is not None)
            if not last or trig_out is not None:            # R(phi) of the next substep
                new_cs, new_sn = trig_out if last and trig_out is not None else (wk.cs_own,
                                                                                 wk.sn_own)
                self._turn(cs, sn, wk, new_cs, new_sn)
                cs, sn = new_cs, new_sn
        mul(w, self._b, wk.z)
        add(v, wk.z, nu_r)
        sub(v, wk.z, nu_l)
        mul(rows[5:7], self._inv_r, rows[5:7])

    def _drive(self, tau_r: np.ndarray, tau_l: np.ndarray, wk: _Work) -> None:
        """The torques' part of ``(v', w')``, into ``wk.drive_v``, ``wk.drive_w``."""
        mul, add, sub = np.multiply, np.add, np.subtract
        drive_v, drive_w, z = wk.drive_v, wk.drive_w, wk.z
        if self._coupled:
            mul(tau_r, self._gain_vr, drive_v)
            mul(tau_l, self._gain_vl, z)
            add(drive_v, z, drive_v)
            mul(tau_r, self._gain_wr, drive_w)
            mul(tau_l, self._gain_wl, z)
            add(drive_w, z, drive_w)
        else:
            add(tau_r, tau_l, drive_v)
            mul(drive_v, self._gain_vr, drive_v)
            sub(tau_r, tau_l, drive_w)
            mul(drive_w, self._gain_wr, drive_w)

    def _accel(self, block: np.ndarray, wk: _Work) -> None:
        """``block[2:4] = (v', w')`` at the speeds ``block[0:2]``: the class docstring's
        equations, with the torques' part from :meth:`_drive`."""
        mul, add, sub = np.multiply, np.add, np.subtract
        vs, ws, dv, dw = block[0], block[1], block[2], block[3]
        z = wk.z
        mul(ws, self._coef_ww, dv)
        mul(dv, ws, dv)
        add(dv, wk.drive_v, dv)
        mul(vs, self._coef_vw, dw)
        mul(dw, ws, dw)
        add(dw, wk.drive_w, dw)
        coupled = self._coupled
        if self._any_viscous:
            mul(vs, self._fric_v, z)
            add(dv, z, dv)
            mul(ws, self._fric_w, z)
            add(dw, z, dw)
            if coupled:
                mul(ws, self._fric_vw, z)
                add(dv, z, dv)
                mul(vs, self._fric_wv, z)
                add(dw, z, dw)
        if coupled:
            mul(vs, self._cross_v, z)
            mul(z, ws, z)
            add(dv, z, dv)
            mul(ws, self._cross_w, z)
            mul(z, ws, z)
            add(dw, z, dw)
        if self._any_coulomb:
            # friction torques -F_c tanh(nu / eps) at nu = (v +- b w) / r
            coul_rows = wk.coul
            t_r, t_l = coul_rows[0], coul_rows[1]
            mul(ws, self._b, z)
            add(vs, z, t_r)
            sub(vs, z, t_l)
            mul(coul_rows, self._inv_r, coul_rows)
            mul(coul_rows, self._coul_k, coul_rows)
            np.tanh(coul_rows, out=coul_rows)
            mul(coul_rows, self._coul, coul_rows)
            mul(t_r, self._gain_vr, z)
            sub(dv, z, dv)
            mul(t_l, self._gain_vl, z)
            sub(dv, z, dv)
            mul(t_r, self._gain_wr, z)
            sub(dw, z, dw)
            mul(t_l, self._gain_wl, z)
            sub(dw, z, dw)

    def _stages(self, wk: _Work, h: float) -> None:
        """The four RK4 stages of one step of length ``h`` from the speeds ``wk.first[0:2]``:
        ``wk.acc = k1 + 2 k2 + 2 k3 + k4`` of ``(v, w)`` and of the body-frame velocity of
        ``P_c``, each stage's ``R(delta_k)`` applied."""
        mul, add, sub = np.multiply, np.add, np.subtract
        first, stage, acc = wk.first, wk.stage, wk.acc
        delta, cd, sd, z = wk.delta, wk.cd, wk.sd, wk.z
        d = self._d
        # stage 1 (delta_1 = 0): the body-frame velocity of P_c is (v, d w)
        self._accel(first, wk)
        np.copyto(first[4], first[0])
        mul(first[1], d, first[5])
        # stages 2-4 at y + a * (the previous stage's derivative), a = h/2, h/2, h; a stage
        # block is doubled in place once added to acc (2 k2, 2 k3), and then stepped with
        # a / 2: multiplying by powers of two is exact
        prev, scale = first, 0.5 * h
        for k in range(3):
            mul(prev[1], scale, delta)                  # delta_k, as phi' = w
            mul(prev[2:4], scale, stage[0:2])
            add(first[0:2], stage[0:2], stage[0:2])
            np.sin(delta, out=sd)
            np.cos(delta, out=cd)
            self._accel(stage, wk)
            mul(stage[1], d, z)                         # R(delta_k) (v_k, d w_k)
            mul(stage[0], cd, stage[4])
            mul(z, sd, delta)
            sub(stage[4], delta, stage[4])
            mul(stage[0], sd, stage[5])
            mul(z, cd, delta)
            add(stage[5], delta, stage[5])
            if k == 2:                                  # acc = k1 + 2 k2 + 2 k3 + k4
                add(acc, stage, acc)
            else:
                mul(stage, 2.0, stage)
                add(acc if k else first, stage, acc)
            prev, scale = stage, (0.25 * h if k == 0 else 0.5 * h)

    def _update(self, rows: np.ndarray, wk: _Work, h: float, cs: np.ndarray, sn: np.ndarray,
                exact_phi: bool) -> None:
        """``y += h/6 acc`` (:meth:`_stages`): ``(v, w)`` in ``wk.first``, ``phi``, the wheel
        angles and ``(x_c, y_c)`` (the body-frame sum turned by ``R(phi)``) in ``rows``;
        ``wk.delta`` receives the change of ``phi``, exactly the one made if ``exact_phi``."""
        mul, add, sub = np.multiply, np.add, np.subtract
        first, acc, tmp = wk.first, wk.acc, wk.stage
        delta, z, phi = wk.delta, wk.z, rows[2]
        h6 = h / 6.0
        mul(acc[2:4], h6, tmp[0:2])
        add(first[0:2], tmp[0:2], first[0:2])          # v, w
        mul(acc[1], h6, delta)                          # the change of phi
        if not exact_phi:
            add(phi, delta, phi)
        else:                                           # exactly the change made
            add(phi, delta, z)
            sub(z, phi, delta)
            np.copyto(phi, z)
        mul(acc[1], self._b, z)                         # theta_{r,l}' = (v +- b w) / r
        add(acc[0], z, tmp[2])
        sub(acc[0], z, tmp[3])
        mul(tmp[2:4], h6 * self._inv_r, tmp[2:4])
        add(rows[3:5], tmp[2:4], rows[3:5])
        mul(cs, acc[4], tmp[0])                         # R(phi) times the body-frame sum
        mul(sn, acc[5], z)
        sub(tmp[0], z, tmp[0])
        mul(sn, acc[4], tmp[1])
        mul(cs, acc[5], z)
        add(tmp[1], z, tmp[1])
        mul(tmp[0:2], h6, tmp[0:2])
        add(rows[0:2], tmp[0:2], rows[0:2])

    @staticmethod
    def _turn(cs: np.ndarray, sn: np.ndarray, wk: _Work, new_cs: np.ndarray,
              new_sn: np.ndarray) -> None:
        """``(new_cs, new_sn)`` = ``R(phi)`` turned by the change ``wk.delta``."""
        mul, add, sub = np.multiply, np.add, np.subtract
        tmp, z, cd, sd = wk.stage, wk.z, wk.cd, wk.sd
        np.sin(wk.delta, out=sd)
        np.cos(wk.delta, out=cd)
        mul(cs, cd, tmp[0])
        mul(sn, sd, z)
        sub(tmp[0], z, tmp[0])
        mul(sn, cd, tmp[1])
        mul(cs, sd, z)
        add(tmp[1], z, new_sn)
        np.copyto(new_cs, tmp[0])
