"""Paths made of line and arc segments, and their conversion from and to lists of poses.

A :class:`GeometricPath` is a position-continuous chain of :mod:`~dpf_control.core.paths.geometry`
segments with a global arc length ``s`` in ``[0, length]``. It may have heading breaks
(corners), which :meth:`GeometricPath.heading_breaks` reports. :meth:`GeometricPath.locate`
implements segment switching for the controller and :meth:`GeometricPath.acquire` picks the
initial segment (:meth:`GeometricPath.closest` the nearest).

Poses
-----
:func:`from_poses` reads an ``(N, 3)`` array of ``(x, y, yaw)`` (metres, radians), such as a
``nav_msgs/Path`` converted by the node, in one of two forms:

* **sparse**: pose ``i`` and pose ``i + 1`` bound segment ``i``. If the yaw of pose ``i`` lies
  within :data:`LINE_ANGLE_TOLERANCE` (1e-6 rad) of the chord direction the segment is a line,
  otherwise it is the unique arc tangent to that yaw through pose ``i + 1``
  (:func:`~dpf_control.core.paths.geometry.segment_through`: chord angle ``alpha`` relative to the
  yaw, ``sweep = 2 alpha``, ``R = chord / (2 |sin alpha|)``). A yaw within 1e-6 rad of the
  *opposite* of the chord is refused (a reversal, which a path cannot express). The last pose's yaw
  is the path's end heading; it is implied by the geometry and not used. Corners are expressed by
  the yaw of the pose at the corner. So a path of lines and arcs is sent exactly with one pose per
  segment end (:func:`to_poses` without ``spacing``).
* **dense** (a planner's output, poses a few centimetres apart): the *positions* are fitted by
  few lines and arcs such that every pose lies within ``fit_tolerance`` of the fitted path; the
  yaws are ignored (planners often leave them unset). Greedy longest runs: from the end of the
  previous segment, the longest run of following poses that one line, or one circle through
  both run ends (algebraic least squares for the interior poses), keeps within tolerance
  becomes the next segment; a line is preferred unless an arc covers clearly more poses
  (:data:`LINE_PREFERENCE`). A greedy run overshoots a smooth junction, so each joint is then
  moved back (over at most :data:`REFINE_CANDIDATES` poses) to where the heading change between
  the refitted neighbours is least. Consecutive segments join exactly (position continuous);
  their headings may still differ slightly at the joints (a fraction of a degree for a
  sampled line-and-arc path), and real corners stay corners. The poses' polar angles about a
  fitted circle are followed along the run, so an arc turns one way through its poses in
  order and at most :data:`MAX_FIT_SWEEP` (270 degrees): full circles and repeated laps become
  several arcs, never an arc and a reversed arc.

``form='auto'`` recognises the dense form when there are at least :data:`DENSE_MIN_POSES` (5)
poses and the median distance between consecutive poses is below
:data:`DENSE_MAX_MEDIAN_SPACING` (0.25 m); otherwise the poses are sparse. ``form='sparse'`` or
``'dense'`` forces one.

For all forms, an empty array, a single pose, more than :data:`MAX_POSES` poses, a non-finite
number, a coordinate beyond :data:`~dpf_control.core.paths.geometry.MAX_COORDINATE`, or two
consecutive poses at the same position is a :class:`~dpf_control.core.errors.PathError` naming the
pose index.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Iterable, Iterator, Sequence

import numpy as np

from dpf_control.core.errors import PathError
from dpf_control.core.paths.geometry import (
    MAX_COORDINATE,
    MAX_RADIUS,
    MIN_LENGTH,
    MIN_RADIUS,
    TAU,
    Arc,
    Line,
    Point,
    Projection,
    Segment,
    Vector,
    segment_through,
    wrap_angle,
)

LINE_ANGLE_TOLERANCE = 1e-6
"""Sparse form: a yaw within this angle (rad) of the chord makes a line, not an arc."""
DENSE_MIN_POSES = 5
"""``form='auto'``: fewest poses for the dense form."""
DENSE_MAX_MEDIAN_SPACING = 0.25
"""``form='auto'``: dense if the median spacing of consecutive poses is below this (m)."""
LINE_PREFERENCE = 0.75
"""Dense fit: take a line if it covers at least this fraction of the poses an arc covers."""
REFINE_CANDIDATES = 100
"""Dense fit: at most this many poses are tried when moving a joint back."""
MAX_FIT_SWEEP = 1.5 * math.pi
"""Dense fit: an arc turns at most this much (rad); a full circle or more is several arcs."""
FORMS = ('auto', 'sparse', 'dense')
CHUNK = 2048
"""Rows converted between Python objects and numpy at a time in the large loops."""
ACQUIRE_SLACK = 1.0
"""Picking the segment for a new path (:meth:`GeometricPath.acquire`): the earliest segment at
most this much (m) farther than the nearest one, so a robot at a self-crossing or on a repeated
lap starts on the first pass."""
LOCATE_WINDOW = 2.0
"""Segment switching (:meth:`GeometricPath.locate`) moves on at most this far (m of arc length)
beyond the current progress in one call, so a self-crossing or repeated path never jumps a lap."""
MAX_POSES = 100_000
"""Most poses a path may have (a ``nav_msgs/Path``, a pose list)."""
MAX_SEGMENTS = 100_000
"""Most segments a path may have."""
MAX_PATH_LENGTH = 1e7
"""Longest path (m), laps included."""


class GeometricPath:
    """A position-continuous chain of line and arc segments.

    ``position_tolerance`` (m) is the largest gap allowed between the end of one segment and
    the start of the next. A full circle can only be the last segment: progress on it wraps
    around, so :meth:`locate` would never leave it (split it into two arcs instead).
    """

    def __init__(self, segments: Iterable[Segment], *,
                 position_tolerance: float = 1e-6) -> None:
        segs = tuple(segments)
        if not segs:
            raise PathError('a path needs at least one segment, got none')
        if len(segs) > MAX_SEGMENTS:
            raise PathError(f'{len(segs)} segments: a path may have at most {MAX_SEGMENTS}')
        for i, seg in enumerate(segs):
            if not isinstance(seg, Line | Arc):
                raise PathError(f'segment {i} is not a Line or an Arc: {seg!r}')
        tol = float(position_tolerance)
        if not (math.isfinite(tol) and tol >= 0.0):
            raise PathError(f'position_tolerance must be finite and >= 0, got {tol}')
        for i in range(len(segs) - 1):
            (x0, y0), (x1, y1) = segs[i].end, segs[i + 1].start
            gap = math.hypot(x1 - x0, y1 - y0)
            if gap > tol:
                raise PathError(f'gap of {gap:.6g} m between the end of segment {i} {segs[i].end}'
                                f' and the start of segment {i + 1} {segs[i + 1].start} '
                                f'(tolerance {tol:g} m)')
            if isinstance(seg := segs[i], Arc) and seg.is_full_circle:
                raise PathError(f'segment {i} is a full circle but not the last segment: '
                                'split it into two arcs')
        self._segments = segs
        self._position_tolerance = tol
        offsets = [0.0]
        for seg in segs[:-1]:
            offsets.append(offsets[-1] + seg.length)
        self._offsets = tuple(offsets)
        self._length = offsets[-1] + segs[-1].length
        if not self._length <= MAX_PATH_LENGTH:
            raise PathError(f'path length {self._length:.6g} m is beyond the limit of '
                            f'{MAX_PATH_LENGTH:g} m')

    # --- structure -----------------------------------------------------------------------------

    @property
    def segments(self) -> tuple[Segment, ...]:
        return self._segments

    @property
    def offsets(self) -> tuple[float, ...]:
        """Global arc length at the start of each segment (``offsets[0] == 0``)."""
        return self._offsets

    @property
    def length(self) -> float:
        return self._length

    @property
    def position_tolerance(self) -> float:
        return self._position_tolerance

    @property
    def start(self) -> Point:
        return self._segments[0].start

    @property
    def end(self) -> Point:
        return self._segments[-1].end

    @property
    def start_heading(self) -> float:
        return self._segments[0].start_heading

    @property
    def end_heading(self) -> float:
        return self._segments[-1].end_heading

    def __len__(self) -> int:
        return len(self._segments)

    def __iter__(self) -> Iterator[Segment]:
        return iter(self._segments)

    def __getitem__(self, index: int) -> Segment:
        return self._segments[index]

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, GeometricPath):
            return NotImplemented
        return self._segments == other._segments

    def __hash__(self) -> int:
        return hash(self._segments)

    def __repr__(self) -> str:
        return f'GeometricPath({len(self._segments)} segments, length={self._length:.6g} m)'

    def heading_breaks(self, tolerance: float = 1e-6) -> list[tuple[int, float]]:
        """Heading discontinuities: ``(i, change)`` for each segment ``i >= 1`` whose start
        heading differs from the end heading of segment ``i - 1`` by more than ``tolerance``
        (rad); ``change = wrap(start_heading_i - end_heading_{i-1})`` in ``(-pi, pi]``,
        positive = a left turn at the corner."""
        breaks = []
        for i in range(1, len(self._segments)):
            change = wrap_angle(self._segments[i].start_heading
                                - self._segments[i - 1].end_heading)
            if abs(change) > tolerance:
                breaks.append((i, change))
        return breaks

    # --- evaluation by global arc length ------------------------------------------------------

    def segment_index(self, s_global: float) -> int:
        """Index of the segment holding global arc length ``s_global`` (clamped to the path);
        at a joint, the later segment."""
        return max(0, bisect.bisect_right(self._offsets, s_global) - 1)

    def _local(self, s_global: float) -> tuple[Segment, float]:
        s = min(max(float(s_global), 0.0), self._length)
        i = self.segment_index(s)
        seg = self._segments[i]
        return seg, min(s - self._offsets[i], seg.length)

    def point_at(self, s_global: float) -> Point:
        """The point at global arc length ``s_global``, clamped to ``[0, length]``."""
        seg, s = self._local(s_global)
        return seg.point_at(s)

    def tangent_at(self, s_global: float) -> Vector:
        seg, s = self._local(s_global)
        return seg.tangent_at(s)

    def heading_at(self, s_global: float) -> float:
        seg, s = self._local(s_global)
        return seg.heading_at(s)

    def curvature_at(self, s_global: float) -> float:
        seg, _ = self._local(s_global)
        return seg.curvature

    # --- projection ----------------------------------------------------------------------------

    def locate(self, x: float, y: float, index: int,
               window: float = LOCATE_WINDOW) -> tuple[int, Projection]:
        """Segment switching: the projection of ``(x, y)`` starting from segment ``index``.

        While the progress ``s`` on the current segment is ``>=`` its length and there is a next
        segment that starts at most ``window`` metres beyond the progress on segment ``index``
        (clamped to it), advance to it. Never goes back; stays on the last segment. Returns
        ``(new_index, projection on segment new_index)``.
        """
        n = len(self._segments)
        if not 0 <= index < n:
            raise IndexError(f'segment index {index} out of range for a path of {n} segments')
        seg = self._segments[index]
        proj = seg.project(x, y)
        reach = self._offsets[index] + min(max(proj.s, 0.0), seg.length) + window
        while (index < n - 1 and proj.s >= self._segments[index].length
               and self._offsets[index + 1] <= reach):
            index += 1
            proj = self._segments[index].project(x, y)
        return index, proj

    def distances(self, x: float, y: float) -> np.ndarray:
        """Distance from ``(x, y)`` to each segment itself (clipped to it), in numpy:
        :meth:`~dpf_control.core.paths.geometry.Line.distance_to` and ``Arc.distance_to`` for
        all."""
        with np.errstate(over='ignore', invalid='ignore'):   # far away: inf, never NaN
            return self._distances(float(x), float(y))

    def _distances(self, px: float, py: float) -> np.ndarray:
        t = self._table()
        out = np.empty(len(self._segments))
        line = t['line']
        rx, ry = px - t['ax'][line], py - t['ay'][line]
        sl = np.clip(rx * t['tx'][line] + ry * t['ty'][line], 0.0, t['length'][line])
        out[line] = np.hypot(rx - sl * t['tx'][line], ry - sl * t['ty'][line])
        arc = ~line
        dx, dy = px - t['cx'][arc], py - t['cy'][arc]
        rho = np.hypot(dx, dy)
        sigma, radius, half = t['sigma'][arc], t['radius'][arc], t['half'][arc]
        theta = np.where(rho > 0.0, np.arctan2(dy, dx), t['mid'][arc])
        u = wrap_angle(sigma * (theta - t['mid'][arc]), low=True)
        inside = np.abs(u) <= half
        sa = np.clip(radius * (u + half), 0.0, 2.0 * radius * half)
        angle = t['start_angle'][arc] + sigma * sa / radius
        ends = np.hypot(px - t['cx'][arc] - radius * np.cos(angle),
                        py - t['cy'][arc] - radius * np.sin(angle))
        out[arc] = np.where(inside, np.abs(rho - radius), ends)
        return out

    def _table(self) -> dict[str, np.ndarray]:
        """Segment parameters as arrays (built once, on first use)."""
        table = getattr(self, '_cached_table', None)
        if table is not None:
            return table
        rows = []
        for seg in self._segments:
            if isinstance(seg, Line):
                tx, ty = seg.tangent_at(0.0)
                rows.append((1.0, *seg.start, tx, ty, seg.length, 0.0, 0.0, 1.0, 1.0, 0.0,
                             0.0, 0.0))
            else:
                rows.append((0.0, 0.0, 0.0, 0.0, 0.0, seg.length, *seg.center, seg.radius,
                             1.0 if seg.ccw else -1.0, seg.mid_angle, 0.5 * abs(seg.sweep),
                             seg.start_angle))
        arr = rows_array(rows, 13).T
        names = ('line', 'ax', 'ay', 'tx', 'ty', 'length', 'cx', 'cy', 'radius', 'sigma', 'mid',
                 'half', 'start_angle')
        table = dict(zip(names, arr, strict=True))
        table['line'] = table['line'] > 0.5
        self._cached_table = table
        return table

    def closest(self, x: float, y: float) -> tuple[int, Projection]:
        """The segment nearest to ``(x, y)`` (by distance to the segment itself, not its
        carrier; the first on ties) and the projection on it."""
        best = int(np.argmin(self.distances(x, y)))
        return best, self._segments[best].project(x, y)

    def acquire(self, x: float, y: float, *, start: float = 0.0, window: float = math.inf,
                heading: float | None = None, direction: int = 1) -> tuple[int, Projection]:
        """The segment on which a robot at ``(x, y)`` takes up this path, and the projection.

        Among the segments that overlap ``[start, start + window]`` (m of arc length; all of
        them by default), the earliest whose distance to ``(x, y)`` (to the segment itself) is
        within :data:`ACQUIRE_SLACK` of the least: a robot at a self-crossing or on a repeated
        lap starts on the first pass, not on a later one that happens to be nearer. With a
        ``heading`` (rad; ``direction`` -1 when driving backwards), the earliest of those whose
        tangent at the projection points the way the robot travels comes first: on a narrow
        U-turn a robot on the way back takes up the way back.
        """
        dist = self.distances(x, y)
        offsets = np.asarray(self._offsets)
        ends = offsets + self._table()['length']
        usable = (ends >= start) & (offsets <= start + window)
        if not usable.any():
            usable[self.segment_index(start)] = True
        dist = np.where(usable, dist, math.inf)
        near = np.flatnonzero(dist <= float(np.min(dist)) + ACQUIRE_SLACK)
        if heading is not None:
            hx, hy = direction * math.cos(heading), direction * math.sin(heading)
            for index in near:
                proj = self._segments[index].project(x, y)
                tx, ty = proj.tangent
                if tx * hx + ty * hy > 0.0:
                    return int(index), proj
        best = int(near[0])
        return best, self._segments[best].project(x, y)

    def global_s(self, index: int, proj: Projection) -> float:
        """Global arc length of a projection on segment ``index`` (not clamped)."""
        return self._offsets[index] + proj.s


def circle(center: Sequence[float], radius: float, start_angle: float = 0.0,
           ccw: bool = True) -> GeometricPath:
    """A path of one full-circle :class:`~dpf_control.core.paths.geometry.Arc` (sweep ``+-2 pi``).

    ``start_angle`` (rad) is the polar angle of the start point about ``center``; ``ccw``
    travels counter-clockwise (the centre on the left). The paper's circle experiment
    (section 3.3.1) is ``circle((20, 20), 10)``.
    """
    sweep = TAU if ccw else -TAU
    arc = Arc(tuple(center), radius, start_angle, sweep)  # type: ignore[arg-type]  # Arc checks
    return GeometricPath([arc])


# --- poses ------------------------------------------------------------------------------------

def _as_poses(poses: np.ndarray | Sequence[Sequence[float]]) -> np.ndarray:
    try:
        arr = np.asarray(poses, dtype=float)
    except (TypeError, ValueError) as err:
        raise PathError(f'poses must be an (N, 3) array of (x, y, yaw): {err}') from err
    if arr.size == 0:
        raise PathError('no poses: a path needs at least two')
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise PathError(f'poses must be an (N, 3) array of (x, y, yaw), got shape {arr.shape}')
    if len(arr) < 2:
        raise PathError('one pose only: a path needs at least two')
    if len(arr) > MAX_POSES:
        raise PathError(f'{len(arr)} poses: a path may have at most {MAX_POSES}')
    bad = np.flatnonzero(~np.isfinite(arr).all(axis=1))
    if bad.size:
        raise PathError(f'pose {bad[0]} is not finite: {tuple(arr[bad[0]].tolist())}')
    far = np.flatnonzero((np.abs(arr[:, :2]) > MAX_COORDINATE).any(axis=1))
    if far.size:
        raise PathError(f'pose {far[0]} {tuple(arr[far[0], :2].tolist())} is beyond the '
                        f'coordinate limit of +-{MAX_COORDINATE:g} m')
    steps = np.hypot(*np.diff(arr[:, :2], axis=0).T)
    repeated = np.flatnonzero(steps <= MIN_LENGTH)
    if repeated.size:
        i = int(repeated[0])
        raise PathError(f'poses {i} and {i + 1} are at the same position '
                        f'{tuple(arr[i, :2].tolist())}: zero-length segment (remove the '
                        'repeated pose)')
    return arr


def from_poses(poses: np.ndarray | Sequence[Sequence[float]], *, fit_tolerance: float = 0.01,
               form: str = 'auto') -> GeometricPath:
    """A path from ``(x, y, yaw)`` poses (metres, radians), sparse or dense.

    ``form`` is ``'auto'``, ``'sparse'`` or ``'dense'``; ``fit_tolerance`` (m) is the largest
    distance of a pose from the fitted path in the dense form. See the module docstring for
    both forms and the ``'auto'`` rule. Raises :class:`~dpf_control.core.errors.PathError` for bad
    poses, naming the pose index.
    """
    if form not in FORMS:
        raise PathError(f'form must be one of {FORMS}, got {form!r}')
    arr = _as_poses(poses)
    if form == 'auto':
        form = pose_form(arr)
    if form == 'sparse':
        return GeometricPath(_sparse_segments(arr))
    tol = float(fit_tolerance)
    if not (math.isfinite(tol) and tol > 0.0):
        raise PathError(f'fit_tolerance must be positive, got {fit_tolerance}')
    return GeometricPath(_fit_dense(arr[:, :2], tol))


def pose_form(poses: np.ndarray | Sequence[Sequence[float]]) -> str:
    """``'dense'`` or ``'sparse'``: the ``form='auto'`` rule of the module docstring."""
    arr = _as_poses(poses)
    if len(arr) < DENSE_MIN_POSES:
        return 'sparse'
    spacing = float(np.median(np.hypot(*np.diff(arr[:, :2], axis=0).T)))
    return 'dense' if spacing < DENSE_MAX_MEDIAN_SPACING else 'sparse'


def _sparse_segments(arr: np.ndarray) -> list[Segment]:
    """:func:`~dpf_control.core.paths.geometry.segment_through` for every pair of poses, in
    numpy."""
    p0, p1 = arr[:-1, :2], arr[1:, :2]
    yaw = wrap_angle(arr[:-1, 2])     # exact; any finite yaw, however large
    d = p1 - p0
    chord = np.hypot(d[:, 0], d[:, 1])
    raw = np.arctan2(d[:, 1], d[:, 0]) - yaw
    alpha = wrap_angle(raw)
    line = np.abs(alpha) <= LINE_ANGLE_TOLERANCE
    with np.errstate(divide='ignore', over='ignore'):   # huge radii are refused below
        radius = np.where(line, 0.0, chord / (2.0 * np.abs(np.sin(alpha))))
    bad = np.flatnonzero(~line & ((np.abs(alpha) >= math.pi - LINE_ANGLE_TOLERANCE)
                                  | ~(radius >= MIN_RADIUS) | ~(radius <= MAX_RADIUS)))
    if bad.size:
        i = int(bad[0])
        try:   # the scalar code names the reason
            segment_through(tuple(arr[i, :2]), float(arr[i, 2]), tuple(arr[i + 1, :2]),
                            angle_tolerance=LINE_ANGLE_TOLERANCE)
        except PathError as err:
            raise PathError(f'poses {i} -> {i + 1}: {err}') from err
        raise PathError(f'poses {i} -> {i + 1}: no segment (chord angle {alpha[i]:.6g} rad '
                        f'off the yaw, radius {radius[i]:.6g} m)')
    sigma = np.where(alpha > 0.0, 1.0, -1.0)
    cx = p0[:, 0] - sigma * radius * np.sin(yaw)
    cy = p0[:, 1] + sigma * radius * np.cos(yaw)
    start_angle = yaw - sigma * 0.5 * math.pi
    tx, ty = d[:, 0] / chord, d[:, 1] / chord
    segments: list[Segment] = []
    columns = (line, p0, p1, chord, tx, ty, cx, cy, radius, start_angle, 2.0 * alpha)
    for first in range(0, len(line), CHUNK):   # small steps: a thread waiting for the GIL
        rows = zip(*(c[first:first + CHUNK].tolist() for c in columns), strict=True)
        for is_line, a, e, length, ux, uy, x, y, r, angle, sweep in rows:
            if is_line:
                segments.append(Line._trusted((a[0], a[1]), (e[0], e[1]), length, (ux, uy)))
            else:
                segments.append(Arc._trusted((x, y), r, angle, sweep))
    return segments


def rows_array(rows: Sequence[Sequence[float]], width: int) -> np.ndarray:
    """``np.array(rows)`` of shape ``(N, width)``, converted :data:`CHUNK` rows at a time (one
    conversion holds the GIL: a thread answering odometry waits at most for one chunk)."""
    parts = [np.array(rows[i:i + CHUNK], dtype=float).reshape(-1, width)
             for i in range(0, len(rows), CHUNK)]
    return np.concatenate(parts) if parts else np.empty((0, width))


def to_poses(path: GeometricPath, spacing: float | None = None) -> np.ndarray:
    """``(N, 3)`` poses ``(x, y, yaw)`` of ``path``.

    Without ``spacing`` (sparse form): the start of each segment with its start heading, then
    the end of the path with its end heading; a full circle (only possible as the last
    segment) also gets its middle, so that :func:`from_poses` reads the poses back exactly.
    With ``spacing`` > 0 (dense form): poses at global arc lengths ``0, spacing, 2 spacing, ...``
    and always the end point (a sample closer than ``spacing / 2`` to the end is dropped).
    """
    if spacing is None:
        rows = []
        for seg in path.segments:
            rows.append((*seg.start, seg.start_heading))
            if isinstance(seg, Arc) and seg.is_full_circle:
                half = 0.5 * seg.length
                rows.append((*seg.point_at(half), seg.heading_at(half)))
        rows.append((*path.end, path.end_heading))
        return np.array(rows, dtype=float)
    step = float(spacing)
    if not (math.isfinite(step) and step > 0.0):
        raise PathError(f'spacing must be positive, got {spacing}')
    count = math.floor(path.length / step + 1e-9)
    samples = [k * step for k in range(count + 1)]
    if path.length - samples[-1] < 0.5 * step and len(samples) > 1:
        samples.pop()
    rows = [(*path.point_at(s), path.heading_at(s)) for s in samples]
    rows.append((*path.end, path.end_heading))
    return np.array(rows, dtype=float)


# --- dense fitting ----------------------------------------------------------------------------

FAIL_FAST_STRIDE = 16
"""Dense fit: a run is first checked on every this-many-th pose; a deviation there already
above the tolerance refuses it without the full check (a lower bound: exact)."""
FIT_SAMPLES = 2000
"""Dense fit: the circle of a run is fitted to at most this many of its interior poses (evenly
spread); every pose is then checked against it."""


def _line_deviation(a: np.ndarray, e: np.ndarray, pts: np.ndarray, tol: float) -> float:
    """Largest distance of ``pts`` to the segment ``a``-``e`` (or a lower bound above
    ``tol``)."""
    d = e - a
    length = float(np.hypot(*d))
    if length <= MIN_LENGTH:
        return math.inf  # a run that returns to its start (a closed loop): not one segment
    t = d / length
    if len(pts) > 4 * FAIL_FAST_STRIDE:
        r = pts[::FAIL_FAST_STRIDE] - a
        cross = np.max(np.abs(r[:, 0] * t[1] - r[:, 1] * t[0]))
        if cross > tol:   # distance to the segment >= distance to its line
            return float(cross)
    r = pts - a
    s = r @ t
    # off the ends the distance is to the end point, which is at least that to the line
    dev = float(np.max(np.abs(r @ np.array([-t[1], t[0]]))))
    before, after = s < 0.0, s > length
    if before.any():
        dev = max(dev, float(np.max(np.hypot(*r[before].T))))
    if after.any():
        dev = max(dev, float(np.max(np.hypot(*(pts[after] - e).T))))
    return dev


def _travel_angles(center: np.ndarray, start_angle: float, pts: np.ndarray) -> np.ndarray:
    """Polar angles of ``pts`` (in order along a run) about ``center``, unwrapped from
    ``start_angle``: continuous along the run, so a second lap reads beyond ``2 pi``."""
    d = pts - center
    angles = np.arctan2(d[:, 1], d[:, 0])
    steps = np.diff(angles, prepend=start_angle)
    steps -= TAU * np.rint(steps / TAU)
    return start_angle + np.cumsum(steps)


def _arc_deviation(arc: Arc, pts: np.ndarray, tol: float) -> float:
    """Largest distance of ``pts`` (in order along the run) to the arc itself (or a lower
    bound above ``tol``).

    The angles are followed along the run (:func:`_travel_angles`), so a pose one lap on is
    beyond the arc's end, not on it again.
    """
    c = np.asarray(arc.center)
    if len(pts) > 4 * FAIL_FAST_STRIDE:
        sub = pts[::FAIL_FAST_STRIDE] - c
        radial = float(np.max(np.abs(np.hypot(sub[:, 0], sub[:, 1]) - arc.radius)))
        if radial > tol:   # the distance to any point of the circle is at least this
            return radial
    sigma = 1.0 if arc.ccw else -1.0
    u = sigma * (_travel_angles(c, arc.start_angle, pts) - arc.start_angle)
    dist = np.abs(np.hypot(*(pts - c).T) - arc.radius)
    after, before = u > abs(arc.sweep), u < 0.0
    dist[after] = np.hypot(*(pts[after] - np.asarray(arc.end)).T)
    dist[before] = np.hypot(*(pts[before] - np.asarray(arc.start)).T)
    return float(np.max(dist))


def _fit_arc(a: np.ndarray, e: np.ndarray, pts: np.ndarray) -> Arc | None:
    """The circle through ``a`` and ``e`` closest to the interior ``pts`` (algebraic fit, on at
    most :data:`FIT_SAMPLES` of them), as the arc from ``a`` to ``e`` through the interior poses
    in their order; None if degenerate, if the poses do not turn one way round it in steps
    below 90 degrees, or if it turns more than :data:`MAX_FIT_SWEEP` (laps are several
    arcs)."""
    m = 0.5 * (a + e)
    chord = e - a
    d = float(np.hypot(*chord))
    if d <= MIN_LENGTH:
        return None
    n = np.array([-chord[1], chord[0]]) / d
    # |P - C|^2 - R^2 with C = m + t n, R^2 = d^2/4 + t^2 is linear in t.
    sample = pts[::max(1, math.ceil(len(pts) / FIT_SAMPLES))]
    r = sample - m
    coef = 2.0 * (r @ n)
    rhs = np.einsum('ij,ij->i', r, r) - 0.25 * d * d
    denom = float(coef @ coef)
    if denom <= 1e-24:
        return None
    t = float(coef @ rhs) / denom
    if abs(t) > 1e4 * d:
        return None  # practically straight: a line fits as well
    c = m + t * n
    radius = math.hypot(0.5 * d, t)
    a0 = math.atan2(a[1] - c[1], a[0] - c[0])
    angles = _travel_angles(c, a0, np.vstack((pts, e)))
    steps = np.diff(angles, prepend=a0)
    sweep = float(angles[-1] - a0)
    if (sweep == 0.0 or abs(sweep) > MAX_FIT_SWEEP
            or np.any(steps * math.copysign(1.0, sweep) < 0.0)
            or np.any(np.abs(steps) >= 0.5 * math.pi)):
        return None
    try:
        return Arc((float(c[0]), float(c[1])), radius, a0, sweep)
    except PathError:
        return None


def _fit_run(a: np.ndarray, xy: np.ndarray, i: int, j: int, tol: float,
             allow_arc: bool) -> Segment | None:
    """A segment from ``a`` to ``xy[j]`` keeping ``xy[i..j]`` within ``tol``, or None."""
    e = xy[j]
    pts = xy[i:j + 1]
    if _line_deviation(a, e, pts, tol) <= tol:
        return Line((float(a[0]), float(a[1])), (float(e[0]), float(e[1])))
    if not allow_arc or j - i < 2:
        return None
    arc = _fit_arc(a, e, xy[i + 1:j])
    if arc is not None and _arc_deviation(arc, pts, tol) <= tol:
        return arc
    return None


def _longest_run(a: np.ndarray, xy: np.ndarray, i: int, tol: float,
                 allow_arc: bool) -> tuple[int, Segment]:
    """Largest ``j`` (galloping, then bisection) for which :func:`_fit_run` succeeds."""
    last = len(xy) - 1
    best_j = i + 1
    best = _fit_run(a, xy, i, best_j, tol, allow_arc)
    if best is None:  # a point may stray from a joint that is not exactly on it: bridge it
        best = Line((float(a[0]), float(a[1])), (float(xy[best_j][0]), float(xy[best_j][1])))
    fail = None
    while best_j < last:
        j = min(i + 2 * (best_j - i), last)
        seg = _fit_run(a, xy, i, j, tol, allow_arc)
        if seg is None:
            fail = j
            break
        best_j, best = j, seg
    while fail is not None and fail - best_j > 1:
        j = (best_j + fail) // 2
        seg = _fit_run(a, xy, i, j, tol, allow_arc)
        if seg is None:
            fail = j
        else:
            best_j, best = j, seg
    return best_j, best


def _fit_dense(xy: np.ndarray, tol: float) -> list[Segment]:
    """Greedy longest runs, then the joints moved back to where the heading kink is least."""
    segments: list[Segment] = []
    joints = [0]
    a = xy[0]
    i = 0
    while i < len(xy) - 1:
        j, seg = _longest_run(a, xy, i, tol, allow_arc=True)
        if isinstance(seg, Arc):
            j_line, line = _longest_run(a, xy, i, tol, allow_arc=False)
            if isinstance(line, Line) and j_line - i >= LINE_PREFERENCE * (j - i):
                j, seg = j_line, line
        segments.append(seg)
        joints.append(j)
        a = np.asarray(seg.end)
        i = j
    _refine_joints(xy, segments, joints, tol)
    return segments


def _kink(first: Segment, second: Segment) -> float:
    return abs(wrap_angle(second.start_heading - first.end_heading))


def _refine_joints(xy: np.ndarray, segments: list[Segment], joints: list[int],
                   tol: float) -> None:
    """Move each joint back into the run before it (left to right, in place).

    A greedy run overshoots a smooth junction (a line runs on into the arc after it while the
    arc stays within tolerance of it), which leaves a kink of a few degrees. For joint ``k`` the
    candidates are the poses in the second half of the run before it, at most
    :data:`REFINE_CANDIDATES`; both neighbouring segments are refitted and the candidate with
    the smallest heading change is kept. Every refit keeps its poses within ``tol``.
    """
    for k in range(1, len(segments)):
        i, j, end = joints[k - 1], joints[k], joints[k + 1]
        a = np.asarray(segments[k - 1].start)
        best = (_kink(segments[k - 1], segments[k]), segments[k - 1], segments[k], j)
        lowest = max(i + 1, j - min((j - i) // 2, REFINE_CANDIDATES))
        for jj in range(j - 1, lowest - 1, -1):
            first = _fit_run(a, xy, i, jj, tol, allow_arc=True)
            if first is None:
                continue
            second = _fit_run(np.asarray(first.end), xy, jj, end, tol, allow_arc=True)
            if second is None:
                break  # moving further back only adds poses to the second run
            kink = _kink(first, second)
            if kink < best[0]:
                best = (kink, first, second, jj)
        _, segments[k - 1], segments[k], joints[k] = best


# --- drawing ----------------------------------------------------------------------------------

MARKER_MAX_POINTS = 20_000
"""Most points in all the polylines that draw a path (:func:`polylines`)."""


def points_at(path: GeometricPath, s_global: np.ndarray) -> np.ndarray:
    """``(N, 2)`` points at the global arc lengths ``s_global`` (clamped), in numpy."""
    s = np.clip(np.asarray(s_global, dtype=float), 0.0, path.length)
    offsets = np.asarray(path.offsets)
    index = np.clip(np.searchsorted(offsets, s, side='right') - 1, 0, len(path) - 1)
    local = s - offsets[index]
    out = np.empty((len(s), 2))
    segs = path.segments
    table = rows_array([(*seg.start, *seg.tangent_at(0.0), 0.0, 0.0, 0.0, 0.0)
                        if isinstance(seg, Line) else
                        (0.0, 0.0, 0.0, 0.0, *seg.center, seg.radius, seg.start_angle)
                        for seg in segs], 8)
    sigma = rows_array([(0.0,) if isinstance(seg, Line) else (1.0 if seg.ccw else -1.0,)
                        for seg in segs], 1)[index, 0]
    row = table[index]
    is_arc = sigma != 0.0
    line = ~is_arc
    out[line] = row[line, 0:2] + local[line, None] * row[line, 2:4]
    angle = row[is_arc, 7] + sigma[is_arc] * local[is_arc] / row[is_arc, 6]
    out[is_arc] = row[is_arc, 4:6] + row[is_arc, 6, None] * np.column_stack(
        (np.cos(angle), np.sin(angle)))
    return out


def polylines(path: GeometricPath, max_points: int = MARKER_MAX_POINTS,
              spacing: float = 0.05) -> list[tuple[bool, np.ndarray]]:
    """The path as polylines for drawing: ``(is_line, (n, 2) points)`` per run of consecutive
    segments of one kind, with at most ``max_points`` points in all.

    Points are ``spacing`` m apart along each run (fewer when the budget asks for it), always
    with the run's ends and, budget allowing, every segment joint, so corners stay sharp. When
    there are more runs than half the budget, the whole path is one polyline (an arc's colour
    is lost for so many runs).
    """
    budget = max(4, int(max_points))
    segs = path.segments
    kinds = [isinstance(seg, Line) for seg in segs]
    offsets = [*path.offsets, path.length]
    runs: list[tuple[bool, int, int]] = []   # kind, first segment, last segment + 1
    for i, kind in enumerate(kinds):
        if runs and runs[-1][0] == kind:
            runs[-1] = (kind, runs[-1][1], i + 1)
        else:
            runs.append((kind, i, i + 1))
    if 2 * len(runs) > budget:
        runs = [(all(kinds), 0, len(segs))]
    total = path.length
    free = budget - 2 * len(runs)
    out = []
    for kind, first, stop in runs:
        s0, s1 = offsets[first], offsets[stop]
        share = free * (s1 - s0) / total if total > 0.0 else 0.0
        count = int(min(max(0.0, (s1 - s0) / spacing - 1.0), share))
        joints = offsets[first + 1:stop]
        s = np.linspace(s0, s1, count + 2)
        if len(joints) <= count // 2:
            s = np.union1d(s, joints)
        out.append((kind, points_at(path, s)))
    return out
