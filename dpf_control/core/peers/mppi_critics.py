"""The critics of Nav2's MPPI controller on a batch of rollouts (pure numpy, no ROS).

Each critic of ``nav2_mppi_controller/src/critics`` (Jazzy) is one function here that returns
the cost it adds to every sampled trajectory. Arrays carry the robots as their leading axis,
``N`` robots (one robot is ``N = 1``), with ``B`` sampled sequences (``batch_size``) and ``P``
points of the local path; rollouts are stored time first, ``(T, N, B)`` for ``T`` steps
(``time_steps``), so that each step is one contiguous ``(N, B)`` block; costs are ``(N, B)``.
A cost term ``c`` with weight ``w`` and power ``p`` enters as ``(w c)^p`` (Nav2 writes
``pow(c * weight, power)``). Obstacle and cost critics are left out: the benchmark has no
obstacles (and so every path point is valid, which makes PathAlign's occupancy check and
PathFollow's search for a valid point no-ops).

Rollouts (:class:`Rollouts`): ``x, y, yaw`` of base_link after each step and the velocities
``vx, wz`` of each step (step 0 the robot's current speed), as Nav2's ``CriticData``
(``trajectories``, ``state.vx``, ``state.wz``). The local path (:class:`LocalPath`) is the path
from the point nearest the robot onwards, ``count`` points long, padded with its last point
to ``P`` columns (a padded point repeats the last one, so no critic sees a difference).

Gating (:func:`score`), as in Nav2 with ``d`` the robot's distance to the goal: Goal acts when
``d < goal_threshold``, GoalAngle when ``d < goal_angle_threshold``; PreferForward, PathAlign,
PathFollow and PathAngle act when ``d >= `` their thresholds; Twirling when ``d >=`` the goal
checker's tolerance. Without a goal (a path not to stop at), the path critics always act and the
goal critics never.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dpf_control.core.peers.velocity_params import MppiParams

FORWARD_PREFERENCE = 0
"""PathAngleCritic mode 0: penalise the angle to the target point from the heading."""
NO_DIRECTIONAL_PREFERENCE = 1
"""PathAngleCritic mode 1: from the heading or its reverse, whichever is smaller."""


@dataclass(frozen=True)
class Rollouts:
    """Sampled trajectories, ``(T, N, B)`` each (module docstring); ``dt`` = ``model_dt``."""

    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    vx: np.ndarray
    wz: np.ndarray
    dt: float


@dataclass(frozen=True)
class LocalPath:
    """The path the critics see: ``(N, P)`` points, ``count`` ``(N,)`` of them real."""

    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    count: np.ndarray


@dataclass(frozen=True)
class Situation:
    """Per robot ``(N,)``: its pose, speed limits, the goal and how the critics are set."""

    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    vx_max: np.ndarray
    vx_min: np.ndarray
    goal_x: np.ndarray
    goal_y: np.ndarray
    goal_yaw: np.ndarray
    has_goal: np.ndarray
    prefer_forward: np.ndarray
    """PreferForward on and PathAngle in forward-preference mode (off: a reversing robot)."""

    @property
    def goal_distance(self) -> np.ndarray:
        """The robot's distance to the goal (``inf`` without one)."""
        d = np.hypot(self.goal_x - self.x, self.goal_y - self.y)
        return np.where(self.has_goal, d, np.inf)                   # (N,): small


def angle_distance(a: np.ndarray | float, b: np.ndarray | float) -> np.ndarray:
    """``|shortest_angular_distance(a, b)|`` in ``[0, pi]``: ``|d - 2 pi floor((d + pi) /
    2 pi)|``, ``d = b - a`` (``floor``, not numpy's ``remainder``, which is many times slower on
    float32 here)."""
    d = np.asarray(b) - a
    turns = np.floor((d + math.pi) * (0.5 / math.pi))
    d -= turns * (2.0 * math.pi)
    return np.abs(d)


def positive(a: np.ndarray) -> np.ndarray:
    """``max(a, 0)`` as ``a (a > 0)`` (numpy's ``maximum`` against a scalar is many times
    slower than arithmetic on these float32 arrays)."""
    a *= a > 0.0
    return a


def distance(dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
    """``sqrt(dx^2 + dy^2)`` (numpy's ``hypot`` is many times slower on float32 here)."""
    return np.sqrt(dx * dx + dy * dy)


def weighted(term: np.ndarray, weight: float, power: int) -> np.ndarray:
    """``(weight term)^power`` (Nav2's ``pow(term * weight, power)``; power 1: ``weight term``)."""
    out = term * weight
    return out if power == 1 else out ** power


# --- the critics (each the term before weight and power) -----------------------------------

def constraint_term(r: Rollouts, vx_max: np.ndarray, vx_min: np.ndarray) -> np.ndarray:
    """ConstraintCritic (differential drive): ``sum_t (max(vx - vx_max, 0) + max(vx_min - vx,
    0)) dt``, the speed outside ``[vx_min, vx_max]`` integrated over the horizon."""
    over = positive(r.vx - vx_max[:, None])
    over += positive(vx_min[:, None] - r.vx)
    return over.sum(axis=0) * r.dt


def goal_term(r: Rollouts, goal_x: np.ndarray, goal_y: np.ndarray) -> np.ndarray:
    """GoalCritic: ``mean_t |p_t - goal|``."""
    return distance(r.x - goal_x[:, None], r.y - goal_y[:, None]).mean(axis=0)


def goal_angle_term(r: Rollouts, goal_yaw: np.ndarray) -> np.ndarray:
    """GoalAngleCritic: ``mean_t |yaw_t - goal_yaw|`` (shortest angular distance). Nav2 takes
    the goal yaw from the last point of the local path: the goal itself within the critic's
    threshold, where it acts."""
    return angle_distance(r.yaw, goal_yaw[:, None]).mean(axis=0)


def prefer_forward_term(r: Rollouts) -> np.ndarray:
    """PreferForwardCritic: ``sum_t max(-vx, 0) dt``, the distance driven backwards."""
    return positive(-r.vx).sum(axis=0) * r.dt


def twirling_term(r: Rollouts) -> np.ndarray:
    """TwirlingCritic: ``mean_t |wz|``."""
    return np.abs(r.wz).mean(axis=0)


def nearest_point(end_x: np.ndarray, end_y: np.ndarray, path: LocalPath) -> np.ndarray:
    """The index of the path point nearest each trajectory's end ``(N, B)`` (the first of
    equals)."""
    dx = path.x[:, None, :] - end_x[:, :, None]
    dy = path.y[:, None, :] - end_y[:, :, None]
    return np.argmin(dx * dx + dy * dy, axis=-1)


def furthest_reached(r: Rollouts, path: LocalPath) -> np.ndarray:
    """Nav2's ``findPathFurthestReachedPoint``: per robot ``(N,)``, the largest over the
    trajectories of the index of the path point nearest to the trajectory's end.

    Nav2 (Jazzy) searches each trajectory's nearest point from the index found so far on
    (trajectories taken in order); that is this maximum whenever the distance from an end point
    along the local path has one minimum, as on a local path of lines and arcs a few metres long
    (a distance rising again after the running index could otherwise move it on). Ties go to the
    first point, as in Nav2.
    """
    return nearest_point(r.x[-1], r.y[-1], path).max(axis=-1)


def _take(values: np.ndarray, index: np.ndarray) -> np.ndarray:
    """``values[n, index[n]]`` for every robot."""
    return values[np.arange(len(index)), index]


def path_follow_term(end_x: np.ndarray, end_y: np.ndarray, path: LocalPath,
                     furthest: np.ndarray, offset: int) -> np.ndarray:
    """PathFollowCritic: ``|p_T - q_k|``, the distance from the trajectory's end ``p_T``
    (``end_x``, ``end_y`` ``(N, B)``) to the path point ``k = min(furthest + offset,
    count - 1)``."""
    k = np.minimum(furthest + offset, path.count - 1)
    qx, qy = _take(path.x, k), _take(path.y, k)
    return distance(end_x - qx[:, None], end_y - qy[:, None])


def path_angle_target(path: LocalPath, furthest: np.ndarray,
                      offset: int) -> tuple[np.ndarray, np.ndarray]:
    """The point PathAngleCritic aims at: ``q_k``, ``k = min(furthest + offset, count - 1)``."""
    k = np.minimum(furthest + offset, path.count - 1)
    return _take(path.x, k), _take(path.y, k)


def path_angle_term(end_x: np.ndarray, end_y: np.ndarray, end_yaw: np.ndarray,
                    target_x: np.ndarray, target_y: np.ndarray,
                    forward: np.ndarray) -> np.ndarray:
    """PathAngleCritic: the angle between the trajectory's final heading and the direction from
    its end to the target point; for a robot without forward preference (mode 1) the smaller of
    that and its supplement (the heading reversed). The end pose ``(N, B)`` each."""
    bearing = np.arctan2(target_y[:, None] - end_y, target_x[:, None] - end_x)
    angle = angle_distance(end_yaw, bearing)
    return np.where(forward[:, None], angle, np.minimum(angle, math.pi - angle))


def path_angle_active(s: Situation, target_x: np.ndarray, target_y: np.ndarray,
                      max_angle: float) -> np.ndarray:
    """PathAngleCritic acts when the target is at least ``max_angle`` off the robot's heading
    (Nav2's ``posePointAngle``; without forward preference, off the heading or its reverse)."""
    angle = angle_distance(np.arctan2(target_y - s.y, target_x - s.x), s.yaw)
    angle = np.where(s.prefer_forward, angle, np.minimum(angle, math.pi - angle))
    return angle >= max_angle


def arc_lengths(path: LocalPath) -> np.ndarray:
    """``s_j``, the distance along each local path to its point ``j`` ``(N, P)``."""
    s_path = np.zeros(path.x.shape, dtype=path.x.dtype)
    s_path[:, 1:] = np.cumsum(np.hypot(np.diff(path.x, axis=1), np.diff(path.y, axis=1)),
                              axis=1)
    return s_path


def path_align_term(r: Rollouts, path: LocalPath, furthest: np.ndarray,
                    step: int) -> np.ndarray:
    """PathAlignCritic: the mean distance from every ``step``-th trajectory point (after the
    first) to the path point at the same distance along the path.

    The path used is its first ``furthest`` points (``f`` = ``furthest``), with arc lengths
    ``s_j`` (:func:`arc_lengths`); trajectory point ``m`` has travelled ``l_m`` (the sum of the
    distances between the sampled points). Nav2's ``findClosestPathPt`` takes the point ``j``
    whose ``s_j`` is nearest to ``l_m`` (of the two around it, the lower on a tie; ``f - 1``
    beyond the last), searching from the point found for ``m - 1``; ``l_m`` only grows, so that
    is the nearest point. Without points after the first (``step >= T``) the term is 0, as
    in Nav2.
    """
    xs, ys = r.x[::step], r.y[::step]                              # (M, N, B)
    if len(xs) < 2:
        return np.zeros(xs.shape[1:], dtype=xs.dtype)
    travelled = distance(np.diff(xs, axis=0), np.diff(ys, axis=0))
    for m in range(1, len(travelled)):
        travelled[m] += travelled[m - 1]                            # (M - 1, N, B)
    n, points = path.x.shape
    s_path = arc_lengths(path)
    size = np.maximum(furthest, 1)[:, None]                         # points in use
    # one sorted array for all robots: robot i's arc lengths shifted by i * span
    span = float(s_path[:, -1].max() + travelled.max(initial=0.0) + 1.0)
    shift = (np.arange(n) * span)[:, None]
    base = (np.arange(n) * points)[:, None]
    above = np.searchsorted((s_path + shift).ravel(), travelled + shift, side='right') - base
    above = np.clip(above, 1, points - 1)     # first index with s_j > l (>= 1: s_0 = 0)
    flat = s_path.ravel()
    s_lo, s_hi = flat[above - 1 + base], flat[above + base]
    idx = np.where(travelled - s_lo < s_hi - travelled, above - 1, above)
    beyond = (above >= size) | (s_hi <= travelled)                  # no s_j > l in use
    idx = np.where(beyond, size - 1, np.minimum(idx, size - 1))
    idx += base
    dist = distance(path.x.ravel()[idx] - xs[1:], path.y.ravel()[idx] - ys[1:])
    return dist.mean(axis=0)


# --- all of them -------------------------------------------------------------------------------

@dataclass(frozen=True)
class Needs:
    """Which terms an update needs: the critics enabled and, for the goal critics and
    PreferForward, acting for some robot (the gating of :func:`combine`)."""

    constraint: bool
    goal: bool
    goal_angle: bool
    prefer_forward: bool
    twirling: bool
    furthest: bool
    """The furthest point reached (PathAlign, PathFollow, PathAngle)."""


def needs(p: MppiParams, s: Situation) -> Needs:
    """The terms :func:`combine` will use for this situation."""
    d = s.goal_distance
    return Needs(
        constraint=p.constraint_weight > 0.0,
        goal=p.goal_weight > 0.0 and bool((d < p.goal_threshold).any()),
        goal_angle=p.goal_angle_weight > 0.0 and bool((d < p.goal_angle_threshold).any()),
        prefer_forward=p.prefer_forward_weight > 0.0 and bool(
            ((d >= p.prefer_forward_threshold) & s.prefer_forward).any()),
        twirling=p.twirling_enabled and p.twirling_weight > 0.0 and bool(
            (d >= p.goal_dist_tolerance).any()),
        furthest=p.path_align_weight > 0.0 or p.path_follow_weight > 0.0 or (
            p.path_angle_weight > 0.0))


@dataclass(frozen=True)
class Terms:
    """The critics' terms of every trajectory, ``(N, B)`` each (``None``: not needed), and
    what the end-point critics need: however they were computed (numpy here, the compiled
    kernels of :mod:`~dpf_control.core.peers.mppi_kernels`), :func:`combine` weighs them."""

    end_x: np.ndarray
    end_y: np.ndarray
    end_yaw: np.ndarray
    constraint: np.ndarray | None
    goal: np.ndarray | None
    goal_angle: np.ndarray | None
    prefer_forward: np.ndarray | None
    twirling: np.ndarray | None
    nearest: np.ndarray | None
    """The path point nearest each trajectory's end (:func:`nearest_point`)."""
    path_align: Callable[[np.ndarray, int], np.ndarray]
    """``(furthest, point_step) ->`` PathAlignCritic's term (:func:`path_align_term`)."""


def rollout_terms(r: Rollouts, path: LocalPath, s: Situation, p: MppiParams,
                  need: Needs) -> Terms:
    """The terms ``need`` asks for, from whole rollouts (the numpy path)."""
    return Terms(
        r.x[-1], r.y[-1], r.yaw[-1],
        constraint_term(r, s.vx_max, s.vx_min) if need.constraint else None,
        goal_term(r, s.goal_x, s.goal_y) if need.goal else None,
        goal_angle_term(r, s.goal_yaw) if need.goal_angle else None,
        prefer_forward_term(r) if need.prefer_forward else None,
        twirling_term(r) if need.twirling else None,
        nearest_point(r.x[-1], r.y[-1], path) if need.furthest else None,
        lambda furthest, step: path_align_term(r, path, furthest, step))


def combine(t: Terms, path: LocalPath, s: Situation, p: MppiParams) -> np.ndarray:
    """The total cost ``(N, B)`` of the enabled critics, each gated as in Nav2 (module
    docstring) and added in a fixed order; a weight of 0 skips a critic."""
    n, b = t.end_x.shape
    costs = np.zeros((n, b), dtype=t.end_x.dtype)
    d = s.goal_distance
    has_path = path.count >= 2

    def add(term: np.ndarray | None, weight: float, power: int, active: np.ndarray) -> None:
        if term is None or not active.any():
            return
        if active.all():
            np.add(costs, weighted(term, weight, power), out=costs)
        else:
            costs[active] += weighted(term, weight, power)[active]

    if p.constraint_weight > 0.0:
        add(t.constraint, p.constraint_weight, p.constraint_power, np.ones(n, dtype=bool))
    if p.goal_weight > 0.0:
        add(t.goal, p.goal_weight, p.goal_power, d < p.goal_threshold)
    if p.goal_angle_weight > 0.0:
        add(t.goal_angle, p.goal_angle_weight, p.goal_angle_power, d < p.goal_angle_threshold)
    if p.prefer_forward_weight > 0.0:
        add(t.prefer_forward, p.prefer_forward_weight, p.prefer_forward_power,
            (d >= p.prefer_forward_threshold) & s.prefer_forward)
    furthest = t.nearest.max(axis=-1) if t.nearest is not None else np.zeros(n, dtype=int)
    if p.path_align_weight > 0.0:
        active = (d >= p.path_align_threshold) & (furthest >= p.path_align_offset) & has_path
        if active.any():
            add(t.path_align(furthest, p.path_align_point_step), p.path_align_weight,
                p.path_align_power, active)
    if p.path_follow_weight > 0.0:
        add(path_follow_term(t.end_x, t.end_y, path, furthest, p.path_follow_offset),
            p.path_follow_weight, p.path_follow_power, (d >= p.path_follow_threshold) & has_path)
    if p.path_angle_weight > 0.0:
        tx, ty = path_angle_target(path, furthest, p.path_angle_offset)
        active = (d >= p.path_angle_threshold) & path_angle_active(s, tx, ty,
                                                                   p.path_angle_max_angle)
        if active.any():
            add(path_angle_term(t.end_x, t.end_y, t.end_yaw, tx, ty, s.prefer_forward),
                p.path_angle_weight, p.path_angle_power, active)
    if p.twirling_enabled and p.twirling_weight > 0.0:
        add(t.twirling, p.twirling_weight, p.twirling_power, d >= p.goal_dist_tolerance)
    return costs


def score(r: Rollouts, path: LocalPath, s: Situation, p: MppiParams) -> np.ndarray:
    """The total cost ``(N, B)`` of the enabled critics on whole rollouts (:func:`combine` of
    :func:`rollout_terms`)."""
    return combine(rollout_terms(r, path, s, p, needs(p, s)), path, s, p)
