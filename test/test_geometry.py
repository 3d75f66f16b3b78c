"""Segments: signed distance convention, projections, derivatives, validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dpf_control.core.errors import PathError
from dpf_control.core.paths.geometry import (
    Arc,
    Line,
    Projection,
    distance_hessian,
    segment_through,
    wrap_angle,
)

PI = math.pi

LEFT_ARC = Arc((0.0, 0.0), 5.0, 0.0, PI / 2)     # from (5, 0) heading north, turning left
RIGHT_ARC = Arc((0.0, 0.0), 5.0, 0.0, -PI / 2)   # from (5, 0) heading south, turning right


def approx(value, tol=1e-12):
    return pytest.approx(value, abs=tol)


# --- sign convention -------------------------------------------------------------------------

@pytest.mark.parametrize(('segment', 'left_point', 'right_point'), [
    (Line((0.0, 0.0), (10.0, 0.0)), (3.0, 2.0), (3.0, -2.0)),
    (Line((10.0, 0.0), (0.0, 0.0)), (3.0, -2.0), (3.0, 2.0)),   # travelling -x: left is -y
    (LEFT_ARC, (4.0, 0.0), (6.0, 0.0)),                      # left turn: inside is left
    (RIGHT_ARC, (6.0, 0.0), (4.0, 0.0)),                     # right turn: outside is left
])
def test_signed_distance_is_positive_to_the_left(segment, left_point, right_point):
    assert segment.project(*left_point).distance > 0.0
    assert segment.project(*right_point).distance < 0.0
    assert abs(segment.project(*left_point).distance) == approx(
        abs(segment.project(*right_point).distance))


def test_arc_distance_is_sigma_r_minus_rho():
    assert LEFT_ARC.project(2.0, 0.0).distance == approx(3.0)
    assert RIGHT_ARC.project(2.0, 0.0).distance == approx(-3.0)
    assert LEFT_ARC.project(0.0, 8.0).distance == approx(-3.0)
    assert RIGHT_ARC.project(0.0, 8.0).distance == approx(3.0)


# --- hand computations -----------------------------------------------------------------------

def test_line_projection_by_hand():
    line = Line((1.0, 1.0), (4.0, 5.0))   # length 5, tangent (0.6, 0.8)
    assert line.length == approx(5.0)
    assert line.heading == approx(math.atan2(4.0, 3.0))
    # 2 m along, 1 m to the left (left normal (-0.8, 0.6)).
    proj = line.project(1.0 + 1.2 - 0.8, 1.0 + 1.6 + 0.6)
    assert proj.s == approx(2.0)
    assert proj.distance == approx(1.0)
    assert proj.foot == approx((2.2, 2.6))
    assert proj.tangent == approx((0.6, 0.8))
    assert proj.normal == approx((-0.8, 0.6))
    assert proj.curvature == 0.0
    assert line.project(1.0 - 0.6, 1.0 - 0.8).s == approx(-1.0)   # before the start
    assert line.project(7.0, 9.0).s == approx(10.0)               # past the end
    assert line.point_at(2.5) == approx((2.5, 3.0))
    assert line.end_heading == line.start_heading == line.heading_at(1.0) == line.heading


def test_arc_projection_worked_example_of_the_docstring():
    arc = Arc((0.0, 0.0), 2.0, -PI / 2, PI / 2)   # (0, -2) -> (2, 0), left turn
    assert arc.start == approx((0.0, -2.0))
    assert arc.end == approx((2.0, 0.0))
    assert arc.length == approx(PI)
    assert arc.start_heading == approx(0.0)
    assert arc.end_heading == approx(PI / 2)
    proj = arc.project(0.0, -1.0)
    assert proj == Projection(distance=approx(1.0), foot=approx((0.0, -2.0)), s=approx(0.0),
                              tangent=approx((1.0, 0.0)), normal=approx((0.0, 1.0)),
                              curvature=0.5)
    # Past the end: polar angle 45 deg, a quarter turn beyond the middle (-45 deg).
    r2 = math.sqrt(0.5)
    proj = arc.project(3.0, 3.0)
    assert proj.s == approx(2.0 * (PI / 2 + PI / 4))
    assert proj.s > arc.length
    assert proj.foot == approx((2.0 * r2, 2.0 * r2))
    assert proj.distance == approx(2.0 - 3.0 * math.sqrt(2.0))
    assert proj.tangent == approx((-r2, r2))
    assert proj.normal == approx((-r2, -r2))
    # Before the start (polar angle -135 deg).
    assert arc.project(-1.0, -1.0).s == approx(-2.0 * PI / 4)


def test_right_arc_projection_by_hand():
    arc = Arc((0.0, 0.0), 2.0, PI / 2, -PI)   # (0, 2) clockwise through (2, 0) to (0, -2)
    proj = arc.project(3.0, 0.0)
    assert proj.s == approx(PI)               # half way
    assert proj.foot == approx((2.0, 0.0))
    assert proj.tangent == approx((0.0, -1.0))   # heading south
    assert proj.normal == approx((1.0, 0.0))     # left of south is east
    assert proj.distance == approx(1.0)
    assert proj.curvature == -0.5
    assert arc.curvature == -0.5
    assert arc.start_heading == approx(0.0)
    assert arc.end_heading == approx(PI)
    assert arc.heading_at(PI) == approx(-PI / 2)


def test_arc_progress_is_continuous_across_the_branch_cut():
    arc = Arc((1.0, -2.0), 3.0, PI / 2, 1.5 * PI)   # crosses the polar angle pi
    s_values = np.linspace(-0.5, arc.length + 0.5, 200)
    on = [arc.project(*arc.point_at(s)).s for s in s_values]
    np.testing.assert_allclose(on, s_values, atol=1e-9)
    # Points 1 m outside and inside the circle: same progress as their foot.
    for offset in (-1.0, 1.0):
        progress = []
        for s in s_values:
            (x, y), (nx, ny) = arc.point_at(s), arc.project(*arc.point_at(s)).normal
            progress.append(arc.project(x + offset * nx, y + offset * ny).s)
        np.testing.assert_allclose(progress, s_values, atol=1e-9)


def test_full_circle_start_has_zero_progress():
    for sweep in (2 * PI, -2 * PI):
        arc = Arc((20.0, 20.0), 10.0, 0.0, sweep)
        assert arc.is_full_circle
        assert arc.project(31.0, 20.0).s == approx(0.0)
        assert arc.project(*arc.point_at(-1e-3)).s == pytest.approx(arc.length - 1e-3)
        assert arc.project(*arc.point_at(1e-3)).s == pytest.approx(1e-3)


def test_point_tangent_heading_are_consistent():
    for seg in (Line((1.0, 2.0), (-3.0, 5.0)), LEFT_ARC, RIGHT_ARC,
                Arc((2.0, 1.0), 0.7, 3.0, -4.0)):
        assert seg.point_at(0.0) == approx(seg.start)
        assert seg.point_at(seg.length) == approx(seg.end, 1e-9)
        assert seg.heading_at(0.0) == approx(seg.start_heading)
        assert seg.heading_at(seg.length) == approx(seg.end_heading)
        for s in np.linspace(0.0, seg.length, 7):
            eps = 1e-6
            (x0, y0), (x1, y1) = seg.point_at(s - eps), seg.point_at(s + eps)
            tx, ty = seg.tangent_at(s)
            assert ((x1 - x0) / (2 * eps), (y1 - y0) / (2 * eps)) == approx((tx, ty), 1e-8)
            assert wrap_angle(seg.heading_at(s) - math.atan2(ty, tx)) == approx(0.0)
            proj = seg.project(*seg.point_at(s))
            assert proj.s == approx(s, 1e-9)
            assert proj.distance == approx(0.0)
            assert proj.curvature == seg.curvature


# --- derivatives -----------------------------------------------------------------------------

DERIVATIVE_CASES = [
    (Line((1.0, 1.0), (4.0, 5.0)), (0.3, 2.0)),
    (LEFT_ARC, (3.0, 1.0)),
    (LEFT_ARC, (-4.0, 7.5)),
    (RIGHT_ARC, (3.0, 1.0)),
    (RIGHT_ARC, (6.0, -2.0)),
    (Arc((1.0, -1.0), 0.5, 1.0, -2.0), (1.2, -0.3)),
]


@pytest.mark.parametrize(('segment', 'point'), DERIVATIVE_CASES)
def test_normal_is_the_gradient_of_the_signed_distance(segment, point):
    def h(x, y):
        return segment.project(x, y).distance

    x, y, eps = *point, 1e-6
    grad = ((h(x + eps, y) - h(x - eps, y)) / (2 * eps),
            (h(x, y + eps) - h(x, y - eps)) / (2 * eps))
    assert segment.project(x, y).normal == approx(grad, 1e-8)


@pytest.mark.parametrize(('segment', 'point'), DERIVATIVE_CASES)
def test_distance_hessian_matches_finite_differences(segment, point):
    def h(x, y):
        return segment.project(x, y).distance

    x, y, e = *point, 1e-4
    hxx = (h(x + e, y) - 2 * h(x, y) + h(x - e, y)) / e**2
    hyy = (h(x, y + e) - 2 * h(x, y) + h(x, y - e)) / e**2
    hxy = (h(x + e, y + e) - h(x + e, y - e) - h(x - e, y + e) + h(x - e, y - e)) / (4 * e**2)
    hess = np.array(distance_hessian(segment.project(x, y)))
    np.testing.assert_allclose(hess, [[hxx, hxy], [hxy, hyy]], atol=2e-6)
    if isinstance(segment, Arc):
        assert np.abs(hess).max() > 1e-3   # the test would notice a zero Hessian


def test_distance_hessian_refuses_the_arc_centre():
    with pytest.raises(ValueError, match='centre'):
        distance_hessian(LEFT_ARC.project(0.0, 0.0))


# --- constructors and validation -------------------------------------------------------------

def test_from_heading_constructors():
    line = Line.from_heading((1.0, 1.0), PI / 2, 3.0)
    assert line.end == approx((1.0, 4.0))
    left = Arc.from_heading((0.0, 0.0), 0.0, 3.0, PI / 2)
    assert left.center == approx((0.0, 3.0))
    assert left.end == approx((3.0, 3.0))
    right = Arc.from_heading((0.0, 0.0), 0.0, 2.0, -PI / 2)
    assert right.center == approx((0.0, -2.0))
    assert right.end == approx((2.0, -2.0))
    assert right.end_heading == approx(-PI / 2)


def test_segment_through_line_and_arcs():
    assert segment_through((0.0, 0.0), PI / 4, (2.0, 2.0)) == Line((0.0, 0.0), (2.0, 2.0))
    left = segment_through((0.0, 0.0), 0.0, (3.0, 3.0))      # chord at +45 deg: quarter circle
    assert isinstance(left, Arc)
    assert left.radius == approx(3.0)
    assert left.sweep == approx(PI / 2)
    assert left.end == approx((3.0, 3.0))
    right = segment_through((0.0, 0.0), 0.0, (0.0, -4.0))    # chord at -90 deg: half circle
    assert right.radius == approx(2.0)
    assert right.sweep == approx(-PI)
    assert right.end == approx((0.0, -4.0))
    with pytest.raises(PathError, match='opposite the chord'):
        segment_through((0.0, 0.0), PI, (1.0, 0.0))


@pytest.mark.parametrize(('build', 'message'), [
    (lambda: Line((0.0, 0.0), (0.0, 0.0)), 'zero length'),
    (lambda: Line((0.0, math.nan), (1.0, 0.0)), 'finite'),
    (lambda: Line((0.0, 0.0), (math.inf, 0.0)), 'finite'),
    (lambda: Line((0.0,), (1.0, 0.0)), r'\(x, y\) pair'),
    (lambda: Arc((0.0, 0.0), 0.0, 0.0, 1.0), 'radius'),
    (lambda: Arc((0.0, 0.0), -1.0, 0.0, 1.0), 'radius'),
    (lambda: Arc((0.0, 0.0), 1.0, 0.0, 0.0), 'sweep must be nonzero'),
    (lambda: Arc((0.0, 0.0), 1.0, 0.0, 7.0), 'at most 2 pi'),
    (lambda: Arc((0.0, 0.0), 1.0, math.nan, 1.0), 'start_angle must be finite'),
    (lambda: Arc(('a', 0.0), 1.0, 0.0, 1.0), 'must be a number'),
])
def test_invalid_segments_raise_path_error(build, message):
    with pytest.raises(PathError, match=message):
        build()


def test_wrap_angle_range():
    assert wrap_angle(PI) == PI
    assert wrap_angle(-PI) == PI
    assert wrap_angle(3 * PI / 2) == approx(-PI / 2)
    assert wrap_angle(-7.0) == approx(-7.0 + 2 * PI)
    assert wrap_angle(PI, low=True) == -PI
    assert wrap_angle(-PI, low=True) == -PI


def test_wrap_angle_is_exact_and_the_same_for_floats_and_arrays():
    """``angle - 2 pi k`` with no rounding (a tiny angle or one a turn away keeps every bit,
    which ``(a + pi) % 2 pi - pi`` does not), the same bits for a float and in an array, in
    ``(-pi, pi]`` or (``low``) ``[-pi, pi)``."""
    tiny = 1e-20
    assert wrap_angle(tiny) == tiny and wrap_angle(-tiny) == -tiny
    assert wrap_angle(tiny + 2 * PI) == wrap_angle(2 * PI) == 0.0
    assert wrap_angle(0.1 + 2 * PI) == (0.1 + 2 * PI) - 2 * PI     # exact (Sterbenz)
    rng = np.random.default_rng(3)
    angles = np.concatenate([rng.uniform(-20.0, 20.0, 5000), rng.uniform(-1e6, 1e6, 500),
                             [PI, -PI, 3 * PI, -3 * PI, 2 * PI, -2 * PI, 0.0, 1e-300, 5e15]])
    for low in (False, True):
        wrapped = wrap_angle(angles, low=low)
        assert isinstance(wrapped, np.ndarray)
        singles = np.array([wrap_angle(float(a), low=low) for a in angles])
        np.testing.assert_array_equal(wrapped, singles)
        if low:
            assert np.all((wrapped >= -PI) & (wrapped < PI))
        else:
            assert np.all((wrapped > -PI) & (wrapped <= PI))
        turns = (angles - wrapped) / (2 * PI)
        np.testing.assert_allclose(turns, np.rint(turns), rtol=0.0, atol=1e-6)
