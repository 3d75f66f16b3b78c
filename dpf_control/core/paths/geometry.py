"""Path segments (straight lines and circular arcs) and the signed distance to them.

Conventions (SI units, angles in radians, world frame x/y, headings counter-clockwise from +x):

* A segment is travelled from ``start`` to ``end``; ``s`` is arc length from ``start``.
* The **signed distance** ``h`` of a point to a segment is measured to the segment's *carrier*
  (the infinite line, or the full circle) and is **positive to the left** of the direction of
  travel. For a line with unit tangent ``t`` through ``A``: ``h = t x (P - A)``. For an arc of
  radius ``R`` about ``C``, with ``rho = |P - C|`` and ``sigma = +1`` counter-clockwise (left
  turn), ``-1`` clockwise: ``h = sigma (R - rho)``.
* The gradient of ``h`` is the unit left normal ``n = (-t_y, t_x)`` at the foot point, and its
  Hessian is ``-k / (1 - k h) t t^T`` with the signed curvature ``k`` (``+1/R`` left arc,
  ``-1/R`` right arc, ``0`` line); see :func:`distance_hessian`.
* Progress on an arc is measured from the start angle along the direction of travel, with the
  polar angle of the point taken relative to the arc's middle angle and wrapped to
  ``[-pi, pi)`` (in the direction of travel) so that it is continuous on and around the arc. The
  one discontinuity is on the ray opposite the middle; for a full circle that ray is the start,
  which is given progress ``0`` (never ``length``).

Worked example (checked by ``test_geometry``): the left arc ``Arc((0, 0), 2, -pi/2, pi/2)`` runs
from ``(0, -2)`` to ``(2, 0)``; the point ``(0, -1)`` projects to the foot ``(0, -2)`` with
``s = 0``, ``h = +1`` (inside a left turn is left), tangent ``(1, 0)`` and curvature ``0.5``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import overload

import numpy as np

from dpf_control.core.errors import PathError
from dpf_control.core.validate import number

Point = tuple[float, float]
Vector = tuple[float, float]
Matrix2 = tuple[tuple[float, float], tuple[float, float]]
Angle = float | np.ndarray

TAU = 2.0 * math.pi
MIN_LENGTH = 1e-9
"""Shortest segment length (m) accepted."""
MAX_COORDINATE = 1e6
"""Largest ``|x|`` or ``|y|`` (m) of a segment end, an arc centre or a path pose. Beyond it a
path is refused: the geometry loses precision and arc lengths overflow long before the
floating-point range ends (``line 1e307`` would be ``inf`` metres of markers)."""
MIN_RADIUS = 1e-3
"""Smallest arc radius (m): the largest curvature is ``MAX_CURVATURE = 1 / MIN_RADIUS``."""
MAX_CURVATURE = 1.0 / MIN_RADIUS
"""Largest ``|curvature|`` (1/m) of an arc."""
MAX_RADIUS = 1e8
"""Largest arc radius (m); flatter than that is a line (within 1e-8 m over the coordinate
range's precision)."""
LARGE_ANGLE = 64 * TAU
"""An arc's start angle beyond this (rad) is reduced modulo a turn (headings always are)."""
SWEEP_SLACK = 1e-12
"""Relative slack on ``|sweep| <= 2 pi``; sweeps within it are clamped to a full circle."""


@overload
def wrap_angle(angle: float, low: bool = False) -> float: ...
@overload
def wrap_angle(angle: np.ndarray, low: bool = False) -> np.ndarray: ...
def wrap_angle(angle: Angle, low: bool = False) -> Angle:
    """``angle`` wrapped to ``(-pi, pi]`` (``low``: to ``[-pi, pi)``), exactly; a float or an
    array of them.

    The result is ``angle - 2 pi k`` for the integer ``k`` that puts it in the range, with no
    rounding: ``math.remainder`` for a float; for an array ``fmod`` (exact) and one correction by
    ``2 pi`` (exact, Sterbenz), so both give the same bits. The closed end only matters for
    ``+-pi``: headings and heading errors use ``(-pi, pi]``; the progress on an arc, measured
    from its middle in the direction of travel, uses ``[-pi, pi)`` (the ray opposite the middle
    is the start of a full circle, never its end).
    """
    if not isinstance(angle, np.ndarray):
        r = math.remainder(angle, TAU)
        if low:
            return -math.pi if r == math.pi else r
        return math.pi if r == -math.pi else r
    a = np.fmod(angle, TAU)
    if low:
        a = np.where(a >= math.pi, a - TAU, a)
        return np.where(a < -math.pi, a + TAU, a)
    a = np.where(a > math.pi, a - TAU, a)
    return np.where(a <= -math.pi, a + TAU, a)


def _point(value: object, name: str) -> Point:
    try:
        items: tuple[object, ...] = tuple(value)  # type: ignore[arg-type]  # TypeError below
    except TypeError as err:
        raise PathError(f'{name} must be an (x, y) pair, got {value!r}') from err
    if isinstance(value, str) or len(items) != 2:
        raise PathError(f'{name} must be an (x, y) pair, got {value!r}')
    return (number(items[0], f'{name} x', error=PathError),
            number(items[1], f'{name} y', error=PathError))


def _bounded(point: Point, name: str) -> Point:
    if not (abs(point[0]) <= MAX_COORDINATE and abs(point[1]) <= MAX_COORDINATE):
        raise PathError(f'{name} ({point[0]:.6g}, {point[1]:.6g}) is beyond the coordinate '
                        f'limit of +-{MAX_COORDINATE:g} m')
    return point


def _radius(value: object, name: str) -> float:
    radius = number(value, name, error=PathError)
    if not MIN_RADIUS <= radius <= MAX_RADIUS:
        raise PathError(f'{name} must be within [{MIN_RADIUS:g}, {MAX_RADIUS:g}] m (curvature '
                        f'at most {MAX_CURVATURE:g} 1/m), got {radius:.6g}')
    return radius


# --- quaternions ------------------------------------------------------------------------------

def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Yaw (rotation about z, ZYX convention) of the quaternion ``(x, y, z, w)``.

    The quaternion is normalised first (``q / |q|``), so a scaled one gives the same yaw:
    ``yaw = atan2(2 (w z + x y), 1 - 2 (y^2 + z^2))`` of the unit quaternion. A zero or
    non-finite quaternion has no orientation: ``ValueError``.
    """
    values = (float(x), float(y), float(z), float(w))
    scale = max(map(abs, values))
    if not (all(map(math.isfinite, values)) and scale > 0.0):
        raise ValueError(f'quaternion {values} is zero or not finite: no orientation')
    scaled = tuple(v / scale for v in values)         # no overflow in the squares
    norm = math.hypot(*scaled)
    x, y, z, w = (v / norm for v in scaled)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def yaws_from_quaternions(quaternions: np.ndarray) -> np.ndarray:
    """:func:`yaw_from_quaternion` of each row ``(x, y, z, w)`` of an ``(N, 4)`` array.

    A zero or non-finite row is a :class:`~dpf_control.core.errors.PathError` naming the pose
    index.
    """
    q = np.asarray(quaternions, dtype=float).reshape(-1, 4)
    with np.errstate(over='ignore', invalid='ignore'):
        scale = np.max(np.abs(q), axis=1)
        good = np.isfinite(scale) & (scale > 0.0)
        q = q / np.where(good, scale, 1.0)[:, None]      # no overflow in the squares
        norm = np.sqrt(np.einsum('ij,ij->i', q, q))
    bad = np.flatnonzero(~good)
    if bad.size:
        i = int(bad[0])
        raise PathError(f'pose {i}: quaternion {tuple(quaternions[i].tolist())} is zero or '
                        'not finite: no orientation')
    x, y, z, w = (q / norm[:, None]).T
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


@dataclass(frozen=True)
class Projection:
    """The projection of a point onto a segment's carrier curve (see the module docstring)."""

    distance: float
    """Signed distance to the carrier, positive to the left of travel."""
    foot: Point
    """Foot point on the carrier (perpendicular foot / radial projection)."""
    s: float
    """Progress: arc length from the segment start to the foot (< 0 before, > length after)."""
    tangent: Vector
    """Unit tangent at the foot in the direction of travel."""
    normal: Vector
    """Unit left normal ``(-t_y, t_x)``: the gradient of ``distance``."""
    curvature: float
    """Signed curvature: ``+1/R`` left (CCW) arc, ``-1/R`` right (CW) arc, ``0`` line."""


def distance_hessian(proj: Projection) -> Matrix2:
    """Hessian of the signed distance at the projected point: ``-k / (1 - k h) t t^T``.

    ``k`` is ``proj.curvature``, ``h`` is ``proj.distance`` and ``t`` is ``proj.tangent``. It is
    zero for a line. For an arc ``1 - k h = rho / R``, so it is undefined only at the centre,
    where a ``ValueError`` is raised.
    """
    k, h = proj.curvature, proj.distance
    if k == 0.0:
        return ((0.0, 0.0), (0.0, 0.0))
    den = 1.0 - k * h
    if den <= 0.0:
        raise ValueError('distance_hessian: the point is at the centre of the arc, where the '
                         'signed distance is not differentiable')
    g = -k / den
    tx, ty = proj.tangent
    return ((g * tx * tx, g * tx * ty), (g * tx * ty, g * ty * ty))


@dataclass(frozen=True)
class Line:
    """A straight segment from ``start`` to ``end`` (points, metres)."""

    start: Point
    end: Point
    _tangent: Vector = field(init=False, repr=False, compare=False)
    _length: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        start = _bounded(_point(self.start, 'Line start'), 'Line start')
        end = _bounded(_point(self.end, 'Line end'), 'Line end')
        length = math.hypot(end[0] - start[0], end[1] - start[1])
        if not length > MIN_LENGTH:
            raise PathError(f'Line from {start} to {end} has zero length '
                            f'(minimum {MIN_LENGTH} m)')
        object.__setattr__(self, 'start', start)
        object.__setattr__(self, 'end', end)
        object.__setattr__(self, '_length', length)
        object.__setattr__(self, '_tangent',
                           ((end[0] - start[0]) / length, (end[1] - start[1]) / length))

    @classmethod
    def _trusted(cls, start: Point, end: Point, length: float, tangent: Vector) -> Line:
        """A line from values already checked (vectorised builders); no validation."""
        line = object.__new__(cls)
        object.__setattr__(line, 'start', start)
        object.__setattr__(line, 'end', end)
        object.__setattr__(line, '_length', length)
        object.__setattr__(line, '_tangent', tangent)
        return line

    @classmethod
    def from_heading(cls, start: Sequence[float], heading: float, length: float) -> Line:
        """The line of ``length`` metres from ``start`` in direction ``heading``."""
        start_pt = _bounded(_point(start, 'Line start'), 'Line start')
        # exact for any finite heading
        heading = wrap_angle(number(heading, 'Line heading', error=PathError))
        length = number(length, 'Line length', error=PathError)
        if not length > MIN_LENGTH:
            raise PathError(f'Line length must be more than {MIN_LENGTH} m, got {length}')
        if not length <= 4.0 * MAX_COORDINATE:
            raise PathError(f'Line length {length:.6g} m leaves the coordinate limit of '
                            f'+-{MAX_COORDINATE:g} m')
        return cls(start_pt, (start_pt[0] + length * math.cos(heading),
                              start_pt[1] + length * math.sin(heading)))

    @property
    def length(self) -> float:
        return self._length

    @property
    def heading(self) -> float:
        """Direction of travel, in ``(-pi, pi]``."""
        return math.atan2(self._tangent[1], self._tangent[0])

    @property
    def start_heading(self) -> float:
        return self.heading

    @property
    def end_heading(self) -> float:
        return self.heading

    @property
    def curvature(self) -> float:
        return 0.0

    def point_at(self, s: float) -> Point:
        """The point at progress ``s`` on the carrier line (not clamped to the segment)."""
        tx, ty = self._tangent
        return (self.start[0] + s * tx, self.start[1] + s * ty)

    def tangent_at(self, s: float) -> Vector:
        return self._tangent

    def heading_at(self, s: float) -> float:
        return self.heading

    def project(self, x: float, y: float) -> Projection:
        """Project ``(x, y)`` onto the carrier line."""
        tx, ty = self._tangent
        rx, ry = x - self.start[0], y - self.start[1]
        s = rx * tx + ry * ty
        return Projection(
            distance=tx * ry - ty * rx,
            foot=(self.start[0] + s * tx, self.start[1] + s * ty),
            s=s,
            tangent=(tx, ty),
            normal=(-ty, tx),
            curvature=0.0,
        )

    def distance_to(self, x: float, y: float) -> float:
        """Unsigned Euclidean distance from ``(x, y)`` to the segment itself (clipped)."""
        s = min(max(self.project(x, y).s, 0.0), self._length)
        px, py = self.point_at(s)
        return math.hypot(x - px, y - py)


@dataclass(frozen=True)
class Arc:
    """A circular arc about ``center`` of ``radius`` > 0.

    ``start_angle`` is the polar angle of the start point about the centre, ``sweep`` the signed
    angle travelled (``+`` counter-clockwise = left turn, ``-`` clockwise = right turn),
    ``0 < |sweep| <= 2 pi``.
    """

    center: Point
    radius: float
    start_angle: float
    sweep: float
    _sigma: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        center = _point(self.center, 'Arc center')
        radius = _radius(self.radius, 'Arc radius')
        start_angle = number(self.start_angle, 'Arc start_angle', error=PathError)
        if abs(start_angle) > LARGE_ANGLE:   # adding the sweep would lose it
            start_angle = wrap_angle(start_angle)
        sweep = number(self.sweep, 'Arc sweep', error=PathError)
        if sweep == 0.0:
            raise PathError('Arc sweep must be nonzero')
        if abs(sweep) > TAU * (1.0 + SWEEP_SLACK):
            raise PathError(f'Arc sweep must be at most 2 pi in magnitude, got {sweep} rad '
                            f'({math.degrees(sweep):.6g} deg)')
        if abs(sweep) > TAU:
            sweep = math.copysign(TAU, sweep)
        if not radius * abs(sweep) > MIN_LENGTH:
            raise PathError(f'Arc of radius {radius} and sweep {sweep} has zero length')
        object.__setattr__(self, 'center', center)
        object.__setattr__(self, 'radius', radius)
        object.__setattr__(self, 'start_angle', start_angle)
        object.__setattr__(self, 'sweep', sweep)
        object.__setattr__(self, '_sigma', 1.0 if sweep > 0.0 else -1.0)
        _bounded(self.start, 'Arc start')
        _bounded(self.end, 'Arc end')

    @classmethod
    def _trusted(cls, center: Point, radius: float, start_angle: float, sweep: float) -> Arc:
        """An arc from values already checked (vectorised builders); no validation."""
        arc = object.__new__(cls)
        object.__setattr__(arc, 'center', center)
        object.__setattr__(arc, 'radius', radius)
        object.__setattr__(arc, 'start_angle', start_angle)
        object.__setattr__(arc, 'sweep', sweep)
        object.__setattr__(arc, '_sigma', 1.0 if sweep > 0.0 else -1.0)
        return arc

    @classmethod
    def from_heading(cls, start: Sequence[float], heading: float, radius: float,
                     sweep: float) -> Arc:
        """The arc leaving ``start`` with ``heading``, of ``radius`` > 0 and signed ``sweep``."""
        start_pt = _bounded(_point(start, 'Arc start'), 'Arc start')
        heading = wrap_angle(number(heading, 'Arc heading', error=PathError))
        radius = _radius(radius, 'Arc radius')
        sweep = number(sweep, 'Arc sweep', error=PathError)
        if sweep == 0.0:
            raise PathError('Arc sweep must be nonzero')
        sigma = 1.0 if sweep > 0.0 else -1.0
        center = (start_pt[0] - sigma * radius * math.sin(heading),
                  start_pt[1] + sigma * radius * math.cos(heading))
        return cls(center, radius, heading - sigma * math.pi / 2.0, sweep)

    @property
    def ccw(self) -> bool:
        """True for a left (counter-clockwise) turn."""
        return self._sigma > 0.0

    @property
    def is_full_circle(self) -> bool:
        return abs(self.sweep) == TAU

    @property
    def length(self) -> float:
        return self.radius * abs(self.sweep)

    @property
    def curvature(self) -> float:
        return self._sigma / self.radius

    @property
    def end_angle(self) -> float:
        """Polar angle of the end point (``start_angle + sweep``, not wrapped)."""
        return self.start_angle + self.sweep

    @property
    def mid_angle(self) -> float:
        """Polar angle of the middle of the arc (``start_angle + sweep / 2``, not wrapped)."""
        return self.start_angle + 0.5 * self.sweep

    @property
    def start(self) -> Point:
        return self._point(self.start_angle)

    @property
    def end(self) -> Point:
        return self._point(self.end_angle)

    @property
    def start_heading(self) -> float:
        return wrap_angle(self.start_angle + self._sigma * math.pi / 2.0)

    @property
    def end_heading(self) -> float:
        return wrap_angle(self.end_angle + self._sigma * math.pi / 2.0)

    def _point(self, angle: float) -> Point:
        return (self.center[0] + self.radius * math.cos(angle),
                self.center[1] + self.radius * math.sin(angle))

    def _angle_at(self, s: float) -> float:
        return self.start_angle + self._sigma * s / self.radius

    def point_at(self, s: float) -> Point:
        """The point at progress ``s`` on the carrier circle (not clamped to the segment)."""
        return self._point(self._angle_at(s))

    def tangent_at(self, s: float) -> Vector:
        a = self._angle_at(s)
        return (-self._sigma * math.sin(a), self._sigma * math.cos(a))

    def heading_at(self, s: float) -> float:
        return wrap_angle(self._angle_at(s) + self._sigma * math.pi / 2.0)

    def project(self, x: float, y: float) -> Projection:
        """Project ``(x, y)`` radially onto the carrier circle.

        At the centre itself the direction is undefined; the middle of the arc is used.
        """
        sigma, radius = self._sigma, self.radius
        dx, dy = x - self.center[0], y - self.center[1]
        rho = math.hypot(dx, dy)
        mid = self.mid_angle
        theta = math.atan2(dy, dx) if rho > 0.0 else mid
        u = wrap_angle(sigma * (theta - mid), low=True)  # direction-of-travel angle from mid
        s = radius * (u + 0.5 * abs(self.sweep))
        if rho > 0.0:
            c, sn = dx / rho, dy / rho
        else:
            c, sn = math.cos(mid), math.sin(mid)
        tangent = (-sigma * sn, sigma * c)
        return Projection(
            distance=sigma * (radius - rho),
            foot=(self.center[0] + radius * c, self.center[1] + radius * sn),
            s=s,
            tangent=tangent,
            normal=(-tangent[1], tangent[0]),
            curvature=sigma / radius,
        )

    def distance_to(self, x: float, y: float) -> float:
        """Unsigned Euclidean distance from ``(x, y)`` to the arc itself (clipped)."""
        proj = self.project(x, y)
        if 0.0 <= proj.s <= self.length:
            return abs(proj.distance)
        px, py = self.point_at(min(max(proj.s, 0.0), self.length))
        return math.hypot(x - px, y - py)


Segment = Line | Arc
"""A path segment: both types share the interface used by
:class:`dpf_control.core.paths.path.GeometricPath`."""


def segment_through(start: Sequence[float], heading: float, end: Sequence[float], *,
                    angle_tolerance: float = 1e-6) -> Segment:
    """The segment leaving ``start`` with ``heading`` that ends at ``end``.

    With ``alpha`` the angle of the chord ``end - start`` relative to ``heading`` (wrapped to
    ``(-pi, pi]``): a :class:`Line` if ``|alpha| <= angle_tolerance``, otherwise the unique arc
    tangent to ``heading`` at ``start`` through ``end``: ``sweep = 2 alpha``,
    ``R = chord / (2 |sin alpha|)``. A heading within ``angle_tolerance`` of the *opposite* of
    the chord is refused (the arc would be a near-full circle of unbounded radius: in practice a
    reversal that a path cannot express).
    """
    p0 = _point(start, 'start')
    p1 = _point(end, 'end')
    heading = wrap_angle(number(heading, 'heading', error=PathError))
    dx, dy = p1[0] - p0[0], p1[1] - p0[1]
    chord = math.hypot(dx, dy)
    if not chord > MIN_LENGTH:
        raise PathError(f'start {p0} and end {p1} coincide: zero-length segment')
    alpha = wrap_angle(math.atan2(dy, dx) - heading)
    if abs(alpha) <= angle_tolerance:
        return Line(p0, p1)
    if abs(alpha) >= math.pi - angle_tolerance:
        raise PathError(f'heading {heading:.6g} rad at {p0} points away from the end {p1} '
                        '(opposite the chord): a reversal cannot be a segment')
    radius = chord / (2.0 * abs(math.sin(alpha)))
    return Arc.from_heading(p0, heading, radius, 2.0 * alpha)
