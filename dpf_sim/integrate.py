"""Fixed-step integration of the reduced dynamics (section 2.2, eq. 12).

``x' = [S(q) nu ; H^-1 (tau - C(nu) - f nu)]`` with the torque ``tau`` held (zero-order hold)
over a control period and integrated by classical RK4 in ``substeps`` equal steps. ``f`` is the
optional viscous wheel friction; ``tau`` is saturated to the motor limit before it is held.

``Plant`` steps one robot in plain Python floats (fast for one robot); ``BatchPlant`` steps
``N`` robots at once on ``(N, 7)`` numpy arrays, each robot with its own parameters if wanted.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from dpf_sim.model import reduced_inertia
from dpf_sim.params import PlantOptions, RobotParams

State = tuple[float, float, float, float, float, float, float]


def _clip(value: float, limit: float) -> float:
    return -limit if value < -limit else limit if value > limit else value


class Plant:
    """One robot: state derivative and RK4 steps with the torque held."""

    def __init__(self, params: RobotParams, options: PlantOptions | None = None) -> None:
        self.params = params
        self.options = options or PlantOptions()
        h11, h12 = reduced_inertia(params)
        det = h11 * h11 - h12 * h12
        self._inv11 = h11 / det
        self._inv12 = -h12 / det
        self._half_r = 0.5 * params.r
        self._c = params.c
        self._d = params.d
        self._mcd = params.m_c * params.d

    def saturate(self, tau_r: float, tau_l: float) -> tuple[float, float]:
        """Torque actually applied: clipped to ``+-torque_limit``."""
        limit = self.options.torque_limit
        return _clip(tau_r, limit), _clip(tau_l, limit)

    def derivative(self, x: Sequence[float], tau_r: float, tau_l: float) -> State:
        """``x'`` of eq. (12) for an already saturated torque."""
        phi, nu_r, nu_l = x[2], x[5], x[6]
        hr, c, fr = self._half_r, self._c, self.options.wheel_friction
        v = hr * (nu_r + nu_l)
        w = c * (nu_r - nu_l)
        cs, sn = math.cos(phi), math.sin(phi)
        dw = self._d * w
        force = -self._mcd * w * w
        moment = self._mcd * v * w
        f_r = tau_r - fr * nu_r - (hr * force + c * moment)
        f_l = tau_l - fr * nu_l - (hr * force - c * moment)
        return (
            v * cs - dw * sn,
            v * sn + dw * cs,
            w,
            nu_r,
            nu_l,
            self._inv11 * f_r + self._inv12 * f_l,
            self._inv12 * f_r + self._inv11 * f_l,
        )

    def step(self, x: Sequence[float], tau: Sequence[float], period: float, substeps: int = 1
             ) -> State:
        """Advance ``period`` s with ``tau = (tau_r, tau_l)`` held, in ``substeps`` RK4 steps."""
        tau_r, tau_l = self.saturate(tau[0], tau[1])
        h = period / substeps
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
        return y  # type: ignore[return-value]


class BatchPlant:
    """``N`` robots at once: states ``(N, 7)``, torques ``(N, 2)``.

    ``params`` is one ``RobotParams`` for all robots or a sequence of ``N`` of them (for
    sweeps over parameters or mass errors).
    """

    def __init__(
        self,
        params: RobotParams | Sequence[RobotParams],
        options: PlantOptions | None = None,
    ) -> None:
        plist = [params] if isinstance(params, RobotParams) else list(params)
        if not plist:
            raise ValueError('BatchPlant needs at least one RobotParams')
        self.options = options or PlantOptions()

        def col(values: list[float]) -> np.ndarray | float:
            arr = np.asarray(values, dtype=float)
            return float(arr[0]) if len(plist) == 1 else arr

        inertia = [reduced_inertia(p) for p in plist]
        det = [h11 * h11 - h12 * h12 for h11, h12 in inertia]
        self._inv11 = col([h11 / dt for (h11, _), dt in zip(inertia, det, strict=True)])
        self._inv12 = col([-h12 / dt for (_, h12), dt in zip(inertia, det, strict=True)])
        self._half_r = col([0.5 * p.r for p in plist])
        self._c = col([p.c for p in plist])
        self._d = col([p.d for p in plist])
        self._mcd = col([p.m_c * p.d for p in plist])
        self.size = None if len(plist) == 1 else len(plist)

    def derivative(self, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """``x'`` of eq. (12) for every row of ``x`` (torques already saturated)."""
        phi, nu_r, nu_l = x[:, 2], x[:, 5], x[:, 6]
        hr, c, fr = self._half_r, self._c, self.options.wheel_friction
        v = hr * (nu_r + nu_l)
        w = c * (nu_r - nu_l)
        cs, sn = np.cos(phi), np.sin(phi)
        dw = self._d * w
        force = -self._mcd * w * w
        moment = self._mcd * v * w
        f_r = tau[:, 0] - fr * nu_r - (hr * force + c * moment)
        f_l = tau[:, 1] - fr * nu_l - (hr * force - c * moment)
        out = np.empty_like(x)
        out[:, 0] = v * cs - dw * sn
        out[:, 1] = v * sn + dw * cs
        out[:, 2] = w
        out[:, 3] = nu_r
        out[:, 4] = nu_l
        out[:, 5] = self._inv11 * f_r + self._inv12 * f_l
        out[:, 6] = self._inv12 * f_r + self._inv11 * f_l
        return out

    def step(self, x: np.ndarray, tau: np.ndarray, period: float, substeps: int = 1
             ) -> np.ndarray:
        """Advance every robot ``period`` seconds with its torque held; returns new states."""
        x = np.asarray(x, dtype=float)
        if x.ndim != 2 or x.shape[1] != 7:
            raise ValueError(f'states must have shape (N, 7), got {x.shape}')
        if self.size is not None and x.shape[0] != self.size:
            raise ValueError(f'expected {self.size} states, got {x.shape[0]}')
        tau = np.broadcast_to(np.asarray(tau, dtype=float), (x.shape[0], 2))
        limit = self.options.torque_limit
        if math.isfinite(limit):
            tau = np.clip(tau, -limit, limit)
        h = period / substeps
        f = self.derivative
        y = x.copy()
        for _ in range(substeps):
            k1 = f(y, tau)
            k2 = f(y + 0.5 * h * k1, tau)
            k3 = f(y + 0.5 * h * k2, tau)
            k4 = f(y + h * k3, tau)
            y += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return y
