"""Regulated Pure Pursuit (Macenski et al. 2023; Nav2's RPP controller plugin).

The law steers base_link ``P_o`` (the point whose velocity is along the heading). Per step:

1. Lookahead distance ``L_d = clamp(|v| t_la, L_min, L_max)`` (``t_la`` = ``lookahead_time``;
   ``lookahead_dist`` when not velocity scaled).
2. Carrot: from the foot of ``P_o`` on the path, the first path point at distance ``>= L_d``
   from ``P_o`` (the circle-path intersection; the foot itself if already farther, the path's
   end if none). Beyond the end the path is prolonged along its end tangent when the robot is
   not to stop there (``stop_at_end`` false).
3. Curvature of the arc through ``P_o`` and the carrot ``(x_c, y_c)`` (robot frame):
   ``kappa = 2 y_c / (x_c^2 + y_c^2)``.
4. Rotate to heading: if ``|atan2(y_c, x_c)| > rotate_to_heading_min_angle``, turn in place,
   ``w = sgn(angle) w_rot`` limited to ``w_meas +- alpha dt`` and to ``sqrt(2 alpha |angle|)``
   (stops without overshoot), ``v = 0``.
5. Otherwise the speed is regulated: ``v = v_d`` reduced by curvature when
   ``R = 1/|kappa| < R_min``: ``v (1 - |R - R_min| / R_min)``, not below ``v_min``; then on the
   approach to the end, when the path left is shorter than ``d_app``:
   ``v = min(v, max(v |P_o - end| / d_app, v_app,min))``; finally ``|v| <= v_d``.
   ``w = v kappa``.
6. Goal: once the carrot is the end and within ``goal_dist_tolerance``, rotate in place to the
   end heading (if ``use_rotate_to_heading``); finished when within ``goal_yaw_tolerance``
   and at rest (Nav2's goal checker), after which the command is zero.

Reversing as Nav2 allows it: with ``allow_reversing`` (which excludes rotate to heading) the
direction is that of the carrot (``sgn x_c``); a negative desired speed otherwise stops the
robot (as the dynamic controller treats a direction mismatch). The cost-regulated and
collision heuristics of Nav2 need a costmap and are not part of this benchmark.
"""

from __future__ import annotations

import math

from dpf_control.core.law.controller import ControllerConfig
from dpf_control.core.law.regime import Regime
from dpf_control.core.paths.geometry import wrap_angle
from dpf_control.core.peers.velocity import VelocityCommand, VelocityController

_SEARCH_STEP = 0.05
"""Arc-length step (m) of the carrot search before bisection."""
_STOP_SPEED = 0.01
"""Below this speed (m/s) and yaw rate (rad/s) the robot counts as at rest at the goal."""


class RegulatedPurePursuit(VelocityController):
    """Nav2's Regulated Pure Pursuit on the path (module docstring), then the wheel PI."""

    @staticmethod
    def lead_for(config: ControllerConfig) -> float:
        """Pure pursuit steers base_link itself."""
        return 0.0

    def reset(self) -> None:
        self._goal_xy = False
        self._done = False

    def lookahead(self, v: float) -> float:
        """``L_d``: velocity scaled and clamped, or the fixed ``lookahead_dist``."""
        p = self.config.velocity.rpp
        if not p.use_velocity_scaled_lookahead_dist:
            return p.lookahead_dist
        return min(p.max_lookahead_dist, max(p.min_lookahead_dist, abs(v) * p.lookahead_time))

    def _point(self, s: float) -> tuple[float, float]:
        path = self.path
        assert path is not None
        if s <= path.length:
            return path.point_at(max(0.0, s))
        ex, ey = path.end
        h = path.end_heading
        return ex + (s - path.length) * math.cos(h), ey + (s - path.length) * math.sin(h)

    def carrot(self, x: float, y: float, s0: float, ld: float) -> tuple[float, float, bool]:
        """The carrot ``(x, y, is_end)``: the first point from arc length ``s0`` at ``>= ld``.

        The march starts at ``s0 + ld - |P_o - p(s0)|``: before it every path point is closer
        than ``ld`` (a chord is never longer than its arc), so the first crossing is not missed.
        """
        path = self.path
        assert path is not None
        prolong = not self.config.stop_at_end
        px, py = self._point(s0)
        dist0 = math.hypot(px - x, py - y)
        if dist0 >= ld:
            return px, py, False
        s_stop = math.inf if prolong else path.length
        s = min(s0 + (ld - dist0), s_stop)
        px, py = self._point(s)
        if math.hypot(px - x, py - y) >= ld:
            return px, py, False
        limit = s + 4.0 * ld + max(path.length - s, 0.0)
        s_prev = s
        while s < min(s_stop, limit):
            s = min(s + _SEARCH_STEP, s_stop)
            px, py = self._point(s)
            if math.hypot(px - x, py - y) >= ld:
                lo, hi = s_prev, s
                for _ in range(12):
                    mid = 0.5 * (lo + hi)
                    mx, my = self._point(mid)
                    if math.hypot(mx - x, my - y) >= ld:
                        hi = mid
                    else:
                        lo = mid
                px, py = self._point(hi)
                return px, py, False
            s_prev = s
        return px, py, not prolong

    def _rotate(self, angle: float, w: float, dt: float) -> float:
        """Nav2's ``rotateToHeading``: the in-place yaw rate towards ``angle`` (rad)."""
        p = self.config.velocity.rpp
        sign = 1.0 if angle > 0.0 else -1.0
        rate = sign * p.rotate_to_heading_angular_vel
        rate = min(w + p.max_angular_accel * dt, max(w - p.max_angular_accel * dt, rate))
        stop = math.sqrt(2.0 * p.max_angular_accel * abs(angle))
        if abs(rate) > stop:
            rate = sign * stop
        return rate

    def command(self, x_o: float, y_o: float, phi: float, v: float, w: float, v_d: float,
                dt: float) -> VelocityCommand:
        cfg, p, path = self.config, self.config.velocity.rpp, self.path
        assert path is not None
        self.segment, proj = path.locate(x_o, y_o, self.segment)
        h = proj.distance
        if self._done:
            return VelocityCommand(0.0, 0.0, h, Regime.FINISHED, True)
        s0 = path.global_s(self.segment, proj)
        cx, cy, is_end = self.carrot(x_o, y_o, s0, self.lookahead(v))
        cos_p, sin_p = math.cos(phi), math.sin(phi)
        dx, dy = cx - x_o, cy - y_o
        xc, yc = cos_p * dx + sin_p * dy, -sin_p * dx + cos_p * dy
        d2 = xc * xc + yc * yc
        kappa = 2.0 * yc / d2 if d2 > 0.001 else 0.0
        speed = abs(v_d) if (v_d >= 0.0 or p.allow_reversing) else 0.0
        sign = (1.0 if xc >= 0.0 else -1.0) if p.allow_reversing else 1.0

        if cfg.stop_at_end and is_end and (
                self._goal_xy or math.sqrt(d2) < p.goal_dist_tolerance):
            self._goal_xy = True
            err = wrap_angle(path.end_heading - phi)
            if abs(err) < p.goal_yaw_tolerance or not p.use_rotate_to_heading:
                at_rest = abs(v) < _STOP_SPEED and abs(w) < _STOP_SPEED
                self._done = at_rest
                return VelocityCommand(0.0, 0.0, h, Regime.GOAL, at_rest, cx, cy)
            return VelocityCommand(0.0, self._rotate(err, w, dt), h, Regime.GOAL, False, cx, cy)
        angle = math.atan2(yc, xc)
        if sign < 0.0:
            angle = wrap_angle(angle + math.pi)
        if p.use_rotate_to_heading and abs(angle) > p.rotate_to_heading_min_angle:
            return VelocityCommand(0.0, self._rotate(angle, w, dt), h, Regime.ROTATE, False,
                                   cx, cy)

        lin = speed
        if p.use_regulated_linear_velocity_scaling and kappa != 0.0:
            radius = abs(1.0 / kappa)
            r_min = p.regulated_linear_scaling_min_radius
            if radius < r_min:
                lin *= 1.0 - abs(radius - r_min) / r_min
        lin = max(lin, p.regulated_linear_scaling_min_speed)
        if cfg.stop_at_end and path.length - s0 < p.approach_velocity_scaling_dist:
            ex, ey = path.end
            scale = math.hypot(ex - x_o, ey - y_o) / p.approach_velocity_scaling_dist
            lin = min(lin, max(lin * scale, p.min_approach_linear_velocity))
        lin = sign * min(abs(lin), speed)
        return VelocityCommand(lin, lin * kappa, h, Regime.PURSUIT, False, cx, cy)
