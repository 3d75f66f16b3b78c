"""Paths as parameter tables for many robots at once: :class:`PathTables`.

The batch core (:class:`~dpf_control.core.law.batch_controller.BatchController`,
:class:`~dpf_control.core.peers.batch.BatchVelocityController`, the metrics of many runs) looks up
the path of every robot in numpy: projection onto a segment, segment switching, the point and
tangent at an arc length. The formulas are :meth:`Line.project`, :meth:`Arc.project`,
:meth:`GeometricPath.locate`, :meth:`GeometricPath.point_at` and ``tangent_at`` term by term,
so a robot's numbers are the scalar ones up to the ulp where numpy's ``hypot``, ``arctan2``,
``sin`` or ``cos`` differ from libm's.

Robots may follow different paths: the segments of all the paths are one table, and a robot's
segment is a row of it (its path's first segment ``base`` plus the index on its path). Arc
lengths (``offsets``, ``s``) stay those of each robot's own path.

No ROS here (the package's pure core).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from dpf_control.core.paths.geometry import Arc, Line, wrap_angle
from dpf_control.core.paths.path import LOCATE_WINDOW, GeometricPath

__all__ = ['PathTables', 'Projection', 'distinct_paths']

Array = Any
"""An array of one value per robot (or a sequence the method converts); ``Any`` to the type
checker, as the arithmetic written once for floats and arrays (a union does not survive numpy's
operators)."""
Column = Any
"""One value for every robot (a float) or one per robot (an array)."""


class Projection(NamedTuple):
    """:class:`~dpf_control.core.paths.geometry.Projection` for many points (arrays or floats)."""

    distance: Column
    s: Column
    tx: Column
    ty: Column
    nx: Column
    ny: Column
    curvature: Column


def distinct_paths(paths: GeometricPath | Sequence[GeometricPath], n: int
                   ) -> tuple[list[GeometricPath], np.ndarray | None]:
    """The distinct paths of ``n`` robots (one for all, or one each) and, if more than one,
    each robot's index into them."""
    if isinstance(paths, GeometricPath):
        return [paths], None
    plist = list(paths)
    if len(plist) != n:
        raise ValueError(f'expected {n} paths, got {len(plist)}')
    unique: dict[GeometricPath, int] = {}
    index = [unique.setdefault(p, len(unique)) for p in plist]
    distinct = list(unique)
    return distinct, (None if len(distinct) == 1 else np.asarray(index, dtype=np.intp))


PADDED_ROWS = 64
"""Robots on different paths of at most this many segments look up the segment at an arc length
by comparing with all their path's offsets at once (longer paths: a bisection per robot)."""


class PathTables:
    """The segments of the paths of ``size`` robots as parameter tables.

    ``paths``: one :class:`GeometricPath` for all robots, or one per robot. Per-robot values
    (``base``, ``last``, ``total``, ``last_length``, the end point and heading) are floats or
    ints when every robot has the same path, else arrays.
    """

    def __init__(self, paths: GeometricPath | Sequence[GeometricPath], size: int) -> None:
        distinct, index = distinct_paths(paths, size)
        self.paths = distinct
        self.index = index
        self.size = size
        segs = [s for p in distinct for s in p.segments]
        self.rows = len(segs)
        starts = np.cumsum([0] + [len(p.segments) for p in distinct])
        self.is_arc = np.array([isinstance(s, Arc) for s in segs])
        self.any_line = not bool(self.is_arc.all())
        self.any_arc = bool(self.is_arc.any())

        def table(values: list[float]) -> np.ndarray:
            return np.asarray(values, dtype=float)

        lines = [s if isinstance(s, Line) else None for s in segs]
        arcs = [s if isinstance(s, Arc) else None for s in segs]
        self.sx = table([s.start[0] if s else 0.0 for s in lines])
        self.sy = table([s.start[1] if s else 0.0 for s in lines])
        self.tx = table([s.tangent_at(0.0)[0] if s else 0.0 for s in lines])
        self.ty = table([s.tangent_at(0.0)[1] if s else 0.0 for s in lines])
        self.cx = table([a.center[0] if a else 0.0 for a in arcs])
        self.cy = table([a.center[1] if a else 0.0 for a in arcs])
        self.radius = table([a.radius if a else 1.0 for a in arcs])
        self.sigma = table([(1.0 if a.ccw else -1.0) if a else 1.0 for a in arcs])
        self.mid = table([a.mid_angle if a else 0.0 for a in arcs])
        self.half = table([0.5 * abs(a.sweep) if a else 0.0 for a in arcs])
        self.start_angle = table([a.start_angle if a else 0.0 for a in arcs])
        self.cos_mid = table([math.cos(a.mid_angle) if a else 1.0 for a in arcs])
        self.sin_mid = table([math.sin(a.mid_angle) if a else 0.0 for a in arcs])
        self.kappa = table([a.curvature if a else 0.0 for a in arcs])
        self.length = table([s.length for s in segs])
        self.offsets = table([o for p in distinct for o in p.offsets])
        """Arc length at the start of each segment on its own path."""

        def per_robot(values: Sequence[float] | np.ndarray, dtype: type = float) -> Column:
            if index is None:
                return dtype(values[0])
            return np.asarray(values, dtype=dtype).take(index)

        self.base = per_robot(starts[:-1], int)
        """Each robot's first segment (row)."""
        self.last = per_robot(starts[1:] - 1, int)
        """Each robot's last segment (row)."""
        self.total = per_robot([p.length for p in distinct])
        self.last_length = per_robot([p.segments[-1].length for p in distinct])
        self.end_x = per_robot([p.end[0] for p in distinct])
        self.end_y = per_robot([p.end[1] for p in distinct])
        self.end_heading = per_robot([p.end_heading for p in distinct])
        self.single = self.rows == 1
        """One segment in all: :meth:`project` needs no segment index."""
        self._max_rows = max(len(p.segments) for p in distinct)
        # what a projection needs, one column per row (one take for all)
        self._project_table = np.vstack([
            self.sx, self.sy, self.tx, self.ty, self.cx, self.cy, self.radius, self.sigma,
            self.mid, self.half, self.cos_mid, self.sin_mid, self.kappa,
            self.is_arc.astype(float)])
        self._project_single = tuple(float(v) for v in self._project_table[:, 0])
        # what a point at an arc length needs, one column per row (one take for all)
        self._point_table = np.vstack([
            self.offsets, self.length, self.sx, self.sy, self.tx, self.ty, self.start_angle,
            self.sigma, self.radius, self.cx, self.cy, self.is_arc.astype(float)])
        self._padded: np.ndarray | None = None
        if index is not None and self._max_rows <= PADDED_ROWS:
            # each robot's offsets, padded with inf: bisect_right is a count of those <= s
            pad = np.full((len(distinct), self._max_rows), math.inf)
            for j, p in enumerate(distinct):
                pad[j, :len(p.segments)] = p.offsets
            self._padded = pad[index]

    def path_of(self, robot: int) -> GeometricPath:
        """The path of robot ``robot``."""
        return self.paths[0 if self.index is None else int(self.index[robot])]

    def row(self, robot: int, segment: int) -> int:
        """The table row of segment ``segment`` of robot ``robot``'s path."""
        base = self.base if self.index is None else self.base[robot]
        return int(base) + segment

    def _param(self, values: np.ndarray, seg: np.ndarray | None) -> Column:
        return float(values[0]) if seg is None else values.take(seg)

    def project(self, x: Array, y: Array, seg: np.ndarray | None) -> Projection:
        """Projection of the points ``(x, y)`` onto the segments (rows) ``seg`` (None: the only
        one)."""
        (sx, sy, tx, ty, cx, cy, radius, sigma, mid, half, cos_mid, sin_mid, kappa,
         pick) = self._project_single if seg is None else self._project_table.take(seg, axis=1)
        if self.any_line:
            rx, ry = x - sx, y - sy
            distance, s = tx * ry - ty * rx, rx * tx + ry * ty
            if not self.any_arc:
                return Projection(distance, s, tx, ty, -ty, tx, 0.0)
        dx, dy = x - cx, y - cy
        rho = np.hypot(dx, dy)
        inside = rho > 0.0
        theta = np.where(inside, np.arctan2(dy, dx), mid)
        u = wrap_angle(sigma * (theta - mid), low=True)
        arc_s = radius * (u + half)
        c = np.where(inside, dx / rho, cos_mid)
        sn = np.where(inside, dy / rho, sin_mid)
        arc_tx, arc_ty = -sigma * sn, sigma * c
        arc_distance = sigma * (radius - rho)
        if self.any_line:
            arc = pick != 0.0
            distance, s = np.where(arc, arc_distance, distance), np.where(arc, arc_s, s)
            tx, ty = np.where(arc, arc_tx, tx), np.where(arc, arc_ty, ty)
        else:
            distance, s, tx, ty = arc_distance, arc_s, arc_tx, arc_ty
        return Projection(distance, s, tx, ty, -ty, tx, kappa)

    def locate(self, x: Array, y: Array, seg: np.ndarray) -> tuple[np.ndarray, Projection]:
        """:meth:`GeometricPath.locate` for every robot: advance while ``s >= length`` and the
        next segment of its path starts within ``LOCATE_WINDOW`` of the progress (never back).
        ``seg``: rows."""
        if self.single:
            return seg, self.project(x, y, None)
        proj = self.project(x, y, seg)
        last = self.last
        reach = (self.offsets.take(seg) + np.clip(proj.s, 0.0, self.length.take(seg))
                 + LOCATE_WINDOW)
        while True:
            following = self.offsets.take(np.minimum(seg + 1, last))
            move = np.flatnonzero((seg < last) & (proj.s >= self.length.take(seg))
                                  & (following <= reach))
            if move.size == 0:
                return seg, proj
            seg = seg.copy()
            seg[move] += 1
            proj = self.project(x, y, seg)   # the robots that stay: the same numbers again

    def segment_at(self, s: Array) -> np.ndarray:
        """The row holding arc length ``s`` (in ``[0, total]``) on each robot's path:
        :meth:`GeometricPath.segment_index` (at a joint the later segment)."""
        if self.index is None:
            return np.maximum(np.searchsorted(self.offsets, s, side='right') - 1, 0)
        if self._padded is not None:
            count = np.count_nonzero(self._padded <= np.reshape(s, (-1, 1)), axis=1)
            return self.base + np.maximum(count, 1) - 1
        # bisect_right on each robot's own rows (the comparisons of the scalar search)
        lo = np.array(np.broadcast_to(self.base, np.shape(s)), dtype=np.intp)
        hi = np.array(np.broadcast_to(self.last + 1, np.shape(s)), dtype=np.intp)
        for _ in range(max(1, math.ceil(math.log2(self._max_rows)))):
            active = hi - lo > 1
            mid = (lo + hi) // 2
            go = self.offsets.take(mid) <= s
            lo = np.where(active & go, mid, lo)
            hi = np.where(active & ~go, mid, hi)
        return lo

    def point_and_tangent(self, s_global: Array) -> tuple[Array, Array, Array, Array]:
        """``GeometricPath.point_at`` and ``tangent_at`` (clamped to ``[0, length]``)."""
        return self._evaluate(s_global, True)

    def point_at(self, s_global: Array) -> tuple[Array, Array]:
        """``GeometricPath.point_at`` (clamped to ``[0, length]``)."""
        return self._evaluate(s_global, False)

    def _evaluate(self, s_global: Array, tangent: bool) -> tuple[Array, ...]:
        s = np.minimum(np.maximum(s_global, 0.0), self.total)
        (offset, length, sx, sy, tx, ty, start_angle, sigma, radius, cx, cy,
         pick) = self._point_table.take(self.segment_at(s), axis=1)
        local = np.minimum(s - offset, length)
        if not self.any_arc:
            px, py = sx + local * tx, sy + local * ty
            return (px, py, tx, ty) if tangent else (px, py)
        angle = start_angle + sigma * local / radius
        ca, sa = np.cos(angle), np.sin(angle)
        arc = pick != 0.0
        px = np.where(arc, cx + radius * ca, sx + local * tx)
        py = np.where(arc, cy + radius * sa, sy + local * ty)
        if not tangent:
            return px, py
        return px, py, np.where(arc, -sigma * sa, tx), np.where(arc, sigma * ca, ty)

    def foot(self, seg: np.ndarray | None, proj: Projection) -> tuple[Any, Any]:
        """The foot point of a projection on the segments (rows) ``seg``:
        ``Projection.foot`` of :meth:`Line.project` (``start + s t``) and :meth:`Arc.project`
        (``center + R (c, s)``, the radial direction read back from the tangent)."""
        p = self._param
        fx = fy = None
        if self.any_line:
            fx = p(self.sx, seg) + proj.s * proj.tx
            fy = p(self.sy, seg) + proj.s * proj.ty
        if self.any_arc:
            sigma, radius = p(self.sigma, seg), p(self.radius, seg)
            ax = p(self.cx, seg) + radius * (sigma * proj.ty)
            ay = p(self.cy, seg) + radius * (-sigma * proj.tx)
            if fx is None or fy is None:          # set together
                return ax, ay
            pick = self.is_arc[0] if seg is None else self.is_arc.take(seg)
            fx, fy = np.where(pick, ax, fx), np.where(pick, ay, fy)
        assert fx is not None and fy is not None
        return fx, fy

    def acquire(self, x: Any, y: Any, heading: Array | None = None,
                direction: Column = 1) -> np.ndarray:
        """:meth:`GeometricPath.acquire` for every robot (rows); ``heading`` None: without one."""
        n = self.size
        xs, ys = (np.broadcast_to(np.asarray(a, dtype=float), (n,)) for a in (x, y))
        dirs = np.broadcast_to(np.asarray(direction), (n,))
        out = np.empty(n, dtype=np.intp)
        for i in range(n):
            path = self.path_of(i)
            if len(path.segments) == 1:
                out[i] = self.row(i, 0)
                continue
            hd = None if heading is None else float(np.broadcast_to(heading, (n,))[i])
            out[i] = self.row(i, path.acquire(float(xs[i]), float(ys[i]), heading=hd,
                                              direction=int(dirs[i]))[0])
        return out

    def closest(self, x: Any, y: Any) -> np.ndarray:
        """:meth:`GeometricPath.closest` for every robot (rows)."""
        n = self.size
        xs, ys = (np.broadcast_to(np.asarray(a, dtype=float), (n,)) for a in (x, y))
        return np.array([self.row(i, self.path_of(i).closest(float(xs[i]), float(ys[i]))[0])
                         for i in range(n)], dtype=np.intp)
