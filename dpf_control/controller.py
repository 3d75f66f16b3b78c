"""Closed-loop controllers: dynamic path following (Type IV) and trajectory tracking (Type I).

Both are plain-float state machines: :meth:`step` takes the measured pose and twist of
base_link and returns wheel torques. No ROS here; the node only converts messages.

Outer loops (section 2.5, PAPER_NOTES): the distance subsystem ``h_1'' + k_d h_1' + k_p h_1 = 0``
and the speed subsystem ``h_2' = k_v (v_d - h_2)`` (eqs. 32-33); Type I places
``e'' + k_d e' + k_p e = 0`` on each axis of the tracking error.

Singular set and direction (the fallback)
-----------------------------------------
``det Phi = r c (d + L) cos(psi)`` with ``psi`` the angle between the heading (``X``, or ``-X``
when driving backwards) and the path tangent: Type IV is singular when the platform faces the
path normal, and ``h_1`` does not encode the direction of travel, so facing backwards it would
follow the path the wrong way. The follower therefore runs one of two regimes:

- ``follow``: the paper's Type IV law, used while ``cos(psi) >= cos(follow_exit_angle)``. To
  keep the approach off the singular set, the distance fed to the outer loop is limited to
  ``h_max = k_d |v_d| sin(approach_angle) / k_p``, which bounds the steady approach angle (it
  is inactive whenever ``|h_1| < h_max``, so the paper's linear response is unchanged there).
- ``align``: entered when the heading leaves that cone, left when
  ``cos(psi) >= cos(follow_enter_angle)`` (hysteresis). It decouples the non-singular outputs
  ``(phi, v)`` (``det = -2 c^2 b``, never zero) and steers the heading to the approach direction
  ``theta_path - approach_angle * tanh(h_1 / approach_distance)`` with
  ``phi'' + k_heading_d phi' + k_heading_p (phi - phi_d) = 0``, while the speed reference is
  scaled by ``max(cos psi, 0)`` (it turns in place when facing away).

Torques are scaled down together (direction kept) to ``torque_limit``; a non-finite result is
replaced by zero torque and reported.

End of path (``stop_at_end``): on the last segment the speed loop is replaced, when it asks
for less, by ``v' = k_stop s_rem - 2 sqrt(k_stop) v`` (``s_rem`` the arc length left), a
critically damped stop at the last point without overshoot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any, NamedTuple

from dpf_control.law import (
    ComputedTorque,
    Kinematics,
    SingularError,
    det2,
    kinematics,
    solve2,
    type_i,
    type_iv,
)
from dpf_control.paths import Path
from dpf_sim.params import RobotParams

MODES = ('path_following', 'trajectory_tracking')


@dataclass(frozen=True)
class Gains:
    """Outer-loop gains (defaults from PAPER_NOTES: poles -0.5 and -2, ``k_v = 1``)."""

    k_p: float = 1.0
    k_d: float = 2.5
    k_v: float = 1.0
    k_heading_p: float = 4.0
    k_heading_d: float = 4.0
    k_stop: float = 1.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = float(getattr(self, f.name))
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'gain {f.name} must be a positive finite number, got {value}')
            object.__setattr__(self, f.name, value)


@dataclass(frozen=True)
class ControllerConfig:
    """Everything the controller needs; validated on construction (``ValueError``)."""

    mode: str = 'path_following'
    gains: Gains = field(default_factory=Gains)
    L: float = 0.0
    model: RobotParams = field(default_factory=RobotParams)
    torque_limit: float = 200.0
    max_speed: float = 6.0
    stop_at_end: bool = True
    follow_enter_angle: float = math.radians(70.0)
    follow_exit_angle: float = math.radians(80.0)
    approach_angle: float = math.radians(45.0)
    approach_distance: float = 1.0

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f'mode must be one of {MODES}, got {self.mode!r}')
        for name in ('L', 'torque_limit', 'max_speed', 'follow_enter_angle',
                     'follow_exit_angle', 'approach_angle', 'approach_distance'):
            value = float(getattr(self, name))
            if math.isnan(value) or (name != 'torque_limit' and not math.isfinite(value)):
                raise ValueError(f'{name} must be a finite number, got {value}')
            object.__setattr__(self, name, value)
        if abs(self.model.d + self.L) < 1e-3:
            raise ValueError(
                f'L = {self.L} puts P_l on P_o (L = -d = {-self.model.d}): the decoupling '
                'matrix is singular there (paper section 2.3); choose L > -d (forward) '
                'or L < -d (reverse)')
        if self.torque_limit <= 0.0:
            raise ValueError(f'torque_limit must be positive, got {self.torque_limit}')
        if self.max_speed <= 0.0:
            raise ValueError(f'max_speed must be positive, got {self.max_speed}')
        if not 0.0 < self.follow_enter_angle < self.follow_exit_angle < math.pi / 2:
            raise ValueError('need 0 < follow_enter_angle < follow_exit_angle < pi/2 (rad)')
        if not 0.0 < self.approach_angle < self.follow_enter_angle:
            raise ValueError('need 0 < approach_angle < follow_enter_angle (rad)')
        if self.approach_distance <= 0.0:
            raise ValueError('approach_distance must be positive')

    @property
    def direction(self) -> int:
        """+1 when ``P_l`` leads (``L > -d``, forward motion), -1 for reverse (``L < -d``)."""
        return 1 if self.model.d + self.L > 0.0 else -1

    def with_values(self, **values: Any) -> ControllerConfig:
        return replace(self, **values)


class ControlOutput(NamedTuple):
    """One control step: torques and what a person or a tool wants to see of it."""

    tau_r: float
    tau_l: float
    segment: int
    h1: float             # signed distance of P_l (left positive) or tracking error norm
    h1_dot: float
    speed_error: float    # desired - actual forward speed
    det_phi: float        # determinant of the decoupling matrix in use
    regime: str           # follow | align | tracking | idle
    finished: bool        # at rest at the end of the path
    saturated: bool       # torques were scaled to the limit
    x_ref: float = math.nan   # Type I reference point (nan for path following)
    y_ref: float = math.nan


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class Controller:
    """Path follower (Type IV with the fallback above) or trajectory tracker (Type I)."""

    def __init__(self, config: ControllerConfig | None = None) -> None:
        self.config = config or ControllerConfig()
        self._inner = ComputedTorque(self.config.model)
        self.path: Path | None = None
        self.segment = 0
        self.regime = 'follow'
        self._s_ref = 0.0        # Type I reference arc length
        self._t_last: float | None = None

    # --- configuration -------------------------------------------------------------------------
    def configure(self, config: ControllerConfig) -> None:
        """Replace the configuration (validated already by ``ControllerConfig``)."""
        self.config = config
        self._inner = ComputedTorque(config.model)

    def set_path(self, path: Path, x_o: float, y_o: float, phi: float) -> None:
        """Take a new path; the current segment is where ``P_l`` takes it up (``acquire``).

        Trajectory tracking restarts its reference at the path's start (``t_0`` = now).
        """
        e = self.config.model.d + self.config.L
        index, _ = path.acquire(x_o + e * math.cos(phi), y_o + e * math.sin(phi))
        self.path = path
        self.segment = index
        self.regime = 'follow'
        self._s_ref = 0.0
        self._t_last = None

    # --- the control step ----------------------------------------------------------------------
    def step(self, t: float, x_o: float, y_o: float, phi: float, v: float, w: float,
             v_desired: float) -> ControlOutput:
        """Torques for the base_link pose ``(x_o, y_o, phi)``, speed ``v``, yaw rate ``w``.

        ``v_desired`` is clamped to ``+-max_speed``; its sign must match the direction set by
        ``L`` (a mismatch is treated as 0: the platform stops on the path).
        """
        cfg = self.config
        if self.path is None:
            return ControlOutput(0.0, 0.0, -1, 0.0, 0.0, 0.0, 0.0, 'idle', False, False)
        if not all(map(math.isfinite, (t, x_o, y_o, phi, v, w, v_desired))):
            return ControlOutput(0.0, 0.0, self.segment, math.nan, math.nan, math.nan,
                                 math.nan, 'invalid', False, False)
        v_d = max(-cfg.max_speed, min(cfg.max_speed, v_desired))
        if v_d * cfg.direction < 0.0:
            v_d = 0.0
        k = kinematics(x_o, y_o, phi, v, w, cfg.model, cfg.L)
        dt = 0.0 if self._t_last is None else max(0.0, t - self._t_last)
        self._t_last = t
        try:
            if cfg.mode == 'trajectory_tracking':
                return self._track(k, v_d, dt)
            return self._follow(k, v_d)
        except SingularError:
            # unreachable by design (see the module docstring); zero torque, never NaN
            return ControlOutput(0.0, 0.0, self.segment, math.nan, math.nan, math.nan, 0.0,
                                 'singular', False, True)

    def _finish(self, u: tuple[float, float], k: Kinematics, segment: int, h1: float,
                h1_dot: float, speed_error: float, det: float, finished: bool,
                x_ref: float = math.nan, y_ref: float = math.nan) -> ControlOutput:
        tau_r, tau_l = self._inner.torque(u, k.v, k.w)
        limit = self.config.torque_limit
        peak = max(abs(tau_r), abs(tau_l))
        saturated = False
        if not (math.isfinite(tau_r) and math.isfinite(tau_l)):
            tau_r = tau_l = 0.0
            saturated = True
        elif peak > limit:
            scale = limit / peak
            tau_r, tau_l = tau_r * scale, tau_l * scale
            saturated = True
        return ControlOutput(tau_r, tau_l, segment, h1, h1_dot, speed_error, det, self.regime,
                             finished, saturated, x_ref, y_ref)

    def _speed_command(self, v_ref: float, v: float, remaining: float | None) -> float:
        """``v'`` demanded: the first-order speed loop, or the critically damped end stop."""
        g = self.config.gains
        accel = g.k_v * (v_ref - v)
        if remaining is not None:
            sign = self.config.direction
            stop = sign * g.k_stop * remaining - 2.0 * math.sqrt(g.k_stop) * v
            accel = sign * min(sign * accel, sign * stop)
        return accel

    def _follow(self, k: Kinematics, v_d: float) -> ControlOutput:
        cfg, g, p = self.config, self.config.gains, self.config.model
        path = self.path
        assert path is not None
        self.segment, proj = path.locate(k.x_l, k.y_l, self.segment)
        sign = cfg.direction
        tx, ty = proj.tangent
        align = sign * (tx * k.cos_phi + ty * k.sin_phi)  # cos(psi)
        h = proj.distance
        kappa = proj.curvature
        near_centre = abs(1.0 - kappa * h) < 0.2
        if self.regime == 'follow':
            if align < math.cos(cfg.follow_exit_angle) or near_centre:
                self.regime = 'align'
        elif align >= math.cos(cfg.follow_enter_angle) and not near_centre:
            self.regime = 'follow'

        last = self.segment == len(path.segments) - 1
        remaining = None
        if cfg.stop_at_end and last:
            remaining = path.segments[-1].length - proj.s
        nx, ny = proj.normal
        h_dot = nx * k.vx_l + ny * k.vy_l
        if self.regime == 'follow':
            q = -kappa / (1.0 - kappa * h)
            hess = ((q * tx * tx, q * tx * ty), (q * tx * ty, q * ty * ty))
            phi_m, b, h_dot = type_iv(k, p, (nx, ny), hess)
            h_max = g.k_d * max(abs(v_d), 0.2) * math.sin(cfg.approach_angle) / g.k_p
            h_lim = max(-h_max, min(h_max, h))
            w1 = -g.k_d * h_dot - g.k_p * h_lim
            w2 = self._speed_command(v_d, k.v, remaining)
            u = solve2(phi_m, (w1 - b[0], w2 - b[1]))
        else:
            theta = math.atan2(sign * ty, sign * tx)
            phi_d = theta - cfg.approach_angle * math.tanh(h / cfg.approach_distance)
            err = _wrap(k.phi - phi_d)
            w_phi = -g.k_heading_d * k.w - g.k_heading_p * err
            w2 = self._speed_command(v_d * max(align, 0.0), k.v, remaining)
            hr, c = 0.5 * p.r, p.c
            phi_m = ((hr, hr), (c, -c))
            u = solve2(phi_m, (w2, w_phi))
        finished = remaining is not None and abs(remaining) < 0.01 and abs(k.v) < 0.01
        return self._finish(u, k, self.segment, h, h_dot, v_d - k.v, det2(phi_m), finished)

    def _track(self, k: Kinematics, v_d: float, dt: float) -> ControlOutput:
        """Type I: ``P_l`` tracks the point at arc length ``s_ref`` (``s_ref' = v_d``)."""
        g, path = self.config.gains, self.path
        assert path is not None
        self._s_ref = min(path.length, max(0.0, self._s_ref + v_d * dt))
        s = self._s_ref
        xd, yd = path.point_at(s)
        moving = 0.0 < s < path.length
        tx, ty = path.tangent_at(s)
        vx_d, vy_d = (v_d * tx, v_d * ty) if moving else (0.0, 0.0)
        index, proj = path.locate(xd, yd, self.segment)
        self.segment = index
        kappa = proj.curvature if moving else 0.0
        ax_d, ay_d = -kappa * v_d * v_d * ty, kappa * v_d * v_d * tx
        ex, ey = xd - k.x_l, yd - k.y_l
        evx, evy = vx_d - k.vx_l, vy_d - k.vy_l
        w1 = ax_d + g.k_d * evx + g.k_p * ex
        w2 = ay_d + g.k_d * evy + g.k_p * ey
        phi_m, b = type_i(k)
        u = solve2(phi_m, (w1 - b[0], w2 - b[1]))
        self.regime = 'tracking'
        err = math.hypot(ex, ey)
        finished = s >= path.length and err < 0.01 and abs(k.v) < 0.01
        speed_err = (v_d if moving else 0.0) - k.v
        return self._finish(u, k, index, err, 0.0, speed_err, det2(phi_m), finished, xd, yd)
