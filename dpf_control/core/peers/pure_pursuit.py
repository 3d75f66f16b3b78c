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

The arithmetic of a step (:func:`lookahead_distance`, :func:`carrot_point`,
:func:`rotate_rate`, :func:`rpp_command`) is written once, for one robot (floats and
:data:`~dpf_control.core.law.ops.FLOAT_OPS`: :class:`RegulatedPurePursuit`) and for a batch
(arrays of one value per robot and :data:`~dpf_control.core.law.ops.ARRAY_OPS`:
:class:`~dpf_control.core.peers.batch.BatchVelocityController`); the classes keep the path
lookups (``point``: the path's point at an arc length) and the state between steps.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from dpf_control.core.law.controller import ControllerConfig
from dpf_control.core.law.ops import FLOAT_OPS
from dpf_control.core.law.regime import Regime
from dpf_control.core.paths.geometry import wrap_angle
from dpf_control.core.peers.velocity import VelocityCommand, VelocityController

Value = Any
"""A float (one robot) or a numpy array (one value per robot)."""
Mask = Any
"""A bool (one robot, or the same for all) or a numpy bool array."""

_SEARCH_STEP = 0.05
"""Arc-length step (m) of the carrot search before bisection."""
_BISECTIONS = 12
"""Halvings of the carrot search's last step (to 0.05 m / 4096)."""
_STOP_SPEED = 0.01
"""Below this speed (m/s) and yaw rate (rad/s) the robot counts as at rest at the goal."""
PURSUIT, ROTATE, GOAL = int(Regime.PURSUIT), int(Regime.ROTATE), int(Regime.GOAL)
"""The regimes of :func:`rpp_command`: codes of :class:`~dpf_control.core.law.regime.Regime`."""


def lookahead_distance(p: Any, ops: Any, v: Value) -> Value:
    """``L_d``: ``clamp(|v| t_la, L_min, L_max)``, or ``lookahead_dist`` when not velocity
    scaled."""
    scaled = ops.minimum(p.max_lookahead_dist,
                         ops.maximum(p.min_lookahead_dist, abs(v) * p.lookahead_time))
    return ops.where(p.use_velocity_scaled_lookahead_dist, scaled, p.lookahead_dist)


def carrot_point(ops: Any, point: Callable[[Value], tuple[Value, Value]], x: Value, y: Value,
                 s0: Value, ld: Value, stop_at_end: Mask, length: Value
                 ) -> tuple[Value, Value, Mask]:
    """The carrot ``(x, y, is_end)``: the first path point from arc length ``s0`` at ``>= ld``
    from ``(x, y)``.

    ``point(s)``: the path's point at arc length ``s`` (prolonged along the end tangent beyond
    the end). The march starts at ``s0 + ld - |P_o - p(s0)|``: before it every path point is
    closer than ``ld`` (a chord is never longer than its arc), so the first crossing is not
    missed. It goes on in steps of :data:`_SEARCH_STEP` to the end (``stop_at_end``; the
    carrot is then the end, ``is_end``) or to ``4 ld`` beyond it, and the step that crosses is
    halved :data:`_BISECTIONS` times (the carrot is its far end).
    """
    px, py = point(s0)
    dist0 = ops.hypot(px - x, py - y)
    search = dist0 < ld                      # the foot is closer than ld
    if not ops.any(search):
        return px, py, False
    s_stop = ops.where(stop_at_end, length, math.inf)
    s = ops.minimum(s0 + (ld - dist0), s_stop)
    qx, qy = point(s)
    px, py = ops.where(search, qx, px), ops.where(search, qy, py)
    march = search & (ops.hypot(qx - x, qy - y) < ld)
    if not ops.any(march):
        return px, py, False
    bound = ops.minimum(s_stop, s + 4.0 * ld + ops.maximum(length - s, 0.0))
    going = march & (s < bound)
    s_prev = lo = hi = s
    hit: Mask = False
    while ops.any(going):
        s_next = ops.where(going, ops.minimum(s + _SEARCH_STEP, s_stop), s)
        qx, qy = point(s_next)
        px, py = ops.where(going, qx, px), ops.where(going, qy, py)
        reached = going & (ops.hypot(qx - x, qy - y) >= ld)
        lo, hi = ops.where(reached, s_prev, lo), ops.where(reached, s_next, hi)
        hit = hit | reached
        s_prev = s = s_next
        going = going & (reached ^ True) & (s < bound)
    if ops.any(hit):
        for _ in range(_BISECTIONS):
            mid = 0.5 * (lo + hi)
            mx, my = point(mid)
            far = ops.hypot(mx - x, my - y) >= ld
            hi, lo = ops.where(far, mid, hi), ops.where(far, lo, mid)
        bx, by = point(hi)
        px, py = ops.where(hit, bx, px), ops.where(hit, by, py)
    return px, py, march & (hit ^ True) & stop_at_end


def rotate_rate(p: Any, ops: Any, angle: Value, w: Value, dt: Value) -> Value:
    """Nav2's ``rotateToHeading``: the in-place yaw rate towards ``angle`` (rad),
    ``sgn(angle) w_rot`` within ``w +- alpha dt`` and at most ``sqrt(2 alpha |angle|)``."""
    sign = ops.where(angle > 0.0, 1.0, -1.0)
    accel = p.max_angular_accel
    rate = sign * p.rotate_to_heading_angular_vel
    rate = ops.minimum(w + accel * dt, ops.maximum(w - accel * dt, rate))
    stop = ops.sqrt(2.0 * accel * abs(angle))
    return ops.where(abs(rate) > stop, sign * stop, rate)


def rpp_command(p: Any, ops: Any, stop_at_end: Mask, x_o: Value, y_o: Value, cos_p: Value,
                sin_p: Value, phi: Value, v: Value, w: Value, v_d: Value, dt: Value,
                carrot: tuple[Value, Value, Mask], s0: Value, length: Value,
                end: tuple[Value, Value], end_heading: Value, goal_xy: Mask
                ) -> tuple[Value, Value, Value, Mask, Mask]:
    """``(v, w, regime, goal_xy, at_rest)``: steps 3-6 of the module docstring for the carrot
    ``(x_c, y_c, is_end)`` (:func:`carrot_point`), ``regime`` a code of
    :class:`~dpf_control.core.law.regime.Regime` (``PURSUIT``, ``ROTATE`` or ``GOAL``).

    ``goal_xy``: the goal position was reached before (kept from then on: only the end
    heading is left); ``at_rest``: at the goal, at the end heading and at rest (the motion is
    over). ``s0``: arc length of the foot of ``P_o``; ``length``, ``end``, ``end_heading``: the
    path's.
    """
    cx, cy, is_end = carrot
    dx, dy = cx - x_o, cy - y_o
    xc, yc = cos_p * dx + sin_p * dy, -sin_p * dx + cos_p * dy
    d2 = xc * xc + yc * yc
    curved = d2 > 0.001
    kappa = ops.where(curved, 2.0 * yc / ops.where(curved, d2, 1.0), 0.0)
    reversing = p.allow_reversing
    speed = ops.where((v_d >= 0.0) | reversing, abs(v_d), 0.0)
    sign = ops.where(reversing, ops.where(xc >= 0.0, 1.0, -1.0), 1.0)
    goal = stop_at_end & is_end & (goal_xy | (ops.sqrt(d2) < p.goal_dist_tolerance))
    # goal: rotate in place to the end heading, then stop
    err = wrap_angle(end_heading - phi)
    settled = goal & ((abs(err) < p.goal_yaw_tolerance) | (p.use_rotate_to_heading ^ True))
    at_rest = settled & (abs(v) < _STOP_SPEED) & (abs(w) < _STOP_SPEED)
    # rotate to heading: the carrot too far off the direction of travel
    angle = ops.arctan2(yc, xc)
    angle = ops.where(sign < 0.0, wrap_angle(angle + math.pi), angle)
    rotating = (goal ^ True) & p.use_rotate_to_heading & (
        abs(angle) > p.rotate_to_heading_min_angle)
    turn = (goal & (settled ^ True)) | rotating
    # pursuit: the speed regulated by curvature and on the approach to the end
    lin = speed
    scaled = p.use_regulated_linear_velocity_scaling & (kappa != 0.0)
    radius = abs(1.0 / ops.where(kappa != 0.0, kappa, 1.0))
    r_min = p.regulated_linear_scaling_min_radius
    lin = ops.where(scaled & (radius < r_min), lin * (1.0 - abs(radius - r_min) / r_min), lin)
    lin = ops.maximum(lin, p.regulated_linear_scaling_min_speed)
    approach = stop_at_end & (length - s0 < p.approach_velocity_scaling_dist)
    if ops.any(approach):
        scale = ops.hypot(end[0] - x_o, end[1] - y_o) / p.approach_velocity_scaling_dist
        lin = ops.where(approach,
                        ops.minimum(lin, ops.maximum(lin * scale, p.min_approach_linear_velocity)),
                        lin)
    lin = sign * ops.minimum(abs(lin), speed)
    pursue = (goal | rotating) ^ True
    w_cmd = lin * kappa
    if ops.any(turn):
        w_cmd = ops.where(turn, rotate_rate(p, ops, ops.where(goal, err, angle), w, dt), w_cmd)
    v_cmd = ops.where(pursue, lin, 0.0)
    w_cmd = ops.where(pursue | turn, w_cmd, 0.0)
    regime = ops.where(goal, GOAL, ops.where(rotating, ROTATE, PURSUIT))
    return v_cmd, w_cmd, regime, goal_xy | goal, at_rest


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
        return lookahead_distance(self.config.velocity.rpp, FLOAT_OPS, v)

    def _point(self, s: float) -> tuple[float, float]:
        path = self.path
        assert path is not None
        if s <= path.length:
            return path.point_at(max(0.0, s))
        ex, ey = path.end
        h = path.end_heading
        return ex + (s - path.length) * math.cos(h), ey + (s - path.length) * math.sin(h)

    def carrot(self, x: float, y: float, s0: float, ld: float) -> tuple[float, float, bool]:
        """The carrot ``(x, y, is_end)``: the first point from arc length ``s0`` at ``>= ld``
        (:func:`carrot_point`)."""
        path = self.path
        assert path is not None
        return carrot_point(FLOAT_OPS, self._point, x, y, s0, ld, self.config.stop_at_end,
                            path.length)

    def _rotate(self, angle: float, w: float, dt: float) -> float:
        """Nav2's ``rotateToHeading``: the in-place yaw rate towards ``angle`` (rad)."""
        return rotate_rate(self.config.velocity.rpp, FLOAT_OPS, angle, w, dt)

    def command(self, x_o: float, y_o: float, phi: float, v: float, w: float, v_d: float,
                dt: float) -> VelocityCommand:
        cfg, path = self.config, self.path
        assert path is not None
        self.segment, proj = path.locate(x_o, y_o, self.segment)
        h = proj.distance
        if self._done:
            return VelocityCommand(0.0, 0.0, h, Regime.FINISHED, True)
        s0 = path.global_s(self.segment, proj)
        carrot = self.carrot(x_o, y_o, s0, self.lookahead(v))
        v_cmd, w_cmd, regime, self._goal_xy, at_rest = rpp_command(
            cfg.velocity.rpp, FLOAT_OPS, cfg.stop_at_end, x_o, y_o, math.cos(phi),
            math.sin(phi), phi, v, w, v_d, dt, carrot, s0, path.length, path.end,
            path.end_heading, self._goal_xy)
        self._done = at_rest
        return VelocityCommand(v_cmd, w_cmd, h, Regime(regime), at_rest, carrot[0], carrot[1])
