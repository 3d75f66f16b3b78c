"""Paths: construction, evaluation, segment switching, poses in the sparse and dense forms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pathcheck import same_segment

from dpf_control.core.errors import PathError
from dpf_control.core.paths.geometry import Arc, Line, Segment
from dpf_control.core.paths.path import GeometricPath, circle, from_poses, pose_form, to_poses

PI = math.pi
TOL = 0.01


def chain(*commands: tuple, start=(0.0, 0.0), heading=0.0) -> GeometricPath:
    """('line', L) / ('arc', R, deg; R < 0 = right) / ('turn', deg), each from the last end."""
    segments: list[Segment] = []
    point = start
    for kind, *values in commands:
        if kind == 'turn':
            heading += math.radians(values[0])
            continue
        if kind == 'line':
            seg: Segment = Line.from_heading(point, heading, values[0])
        else:
            radius, angle = values
            seg = Arc.from_heading(point, heading, abs(radius),
                                   math.copysign(math.radians(angle), radius))
        segments.append(seg)
        point, heading = seg.end, seg.end_heading
    return GeometricPath(segments)


# Two lines, a left arc and a right arc (ends at (10, 9), heading 0).
EXAMPLE = chain(('line', 5.0), ('arc', 3.0, 90.0), ('line', 4.0), ('arc', -2.0, 90.0))


# --- construction and evaluation -------------------------------------------------------------

def test_example_by_hand():
    assert EXAMPLE.end == pytest.approx((10.0, 9.0), abs=1e-12)
    assert EXAMPLE.end_heading == pytest.approx(0.0, abs=1e-12)
    assert EXAMPLE.length == pytest.approx(5.0 + 1.5 * PI + 4.0 + PI)
    assert EXAMPLE.offsets == pytest.approx((0.0, 5.0, 5.0 + 1.5 * PI, 9.0 + 1.5 * PI))
    assert len(EXAMPLE) == 4


def test_point_tangent_heading_by_global_arc_length_clamp():
    assert EXAMPLE.point_at(-3.0) == (0.0, 0.0)
    assert EXAMPLE.point_at(2.0) == pytest.approx((2.0, 0.0))
    assert EXAMPLE.point_at(5.0 + 0.75 * PI) == pytest.approx(
        (5.0 + 3.0 * math.sqrt(0.5), 3.0 - 3.0 * math.sqrt(0.5)))
    assert EXAMPLE.point_at(1e3) == pytest.approx((10.0, 9.0))
    assert EXAMPLE.heading_at(5.0 + 1.5 * PI + 1.0) == pytest.approx(PI / 2)
    assert EXAMPLE.tangent_at(5.0 + 1.5 * PI + 1.0) == pytest.approx((0.0, 1.0), abs=1e-12)
    assert EXAMPLE.heading_at(1e3) == pytest.approx(0.0, abs=1e-12)
    assert EXAMPLE.curvature_at(6.0) == pytest.approx(1.0 / 3.0)
    assert EXAMPLE.segment_index(5.0) == 1   # at a joint: the later segment


def test_empty_path_and_gaps_are_refused():
    with pytest.raises(PathError, match='at least one segment'):
        GeometricPath([])
    first = Line((0.0, 0.0), (1.0, 0.0))
    with pytest.raises(PathError, match=r'gap of 0\.01 m between the end of segment 0'):
        GeometricPath([first, Line((1.0, 0.01), (2.0, 0.0))])
    GeometricPath([first, Line((1.0, 5e-7), (2.0, 0.0))])            # within the tolerance
    GeometricPath([first, Line((1.0, 0.01), (2.0, 0.0))], position_tolerance=0.02)
    with pytest.raises(PathError, match='segment 1 is not a Line or an Arc'):
        GeometricPath([first, (1.0, 2.0)])


def test_full_circle_must_be_last():
    full = Arc((0.0, 1.0), 1.0, -PI / 2, 2 * PI)
    GeometricPath([Line((-1.0, 0.0), (0.0, 0.0)), full])
    with pytest.raises(PathError, match='segment 0 is a full circle'):
        GeometricPath([full, Line((0.0, 0.0), (1.0, 0.0))])


def test_heading_breaks():
    assert EXAMPLE.heading_breaks() == []
    square = chain(('line', 2.0), ('turn', 90.0), ('line', 2.0), ('turn', -30.0),
                   ('arc', 1.0, 45.0))
    breaks = square.heading_breaks()
    assert [i for i, _ in breaks] == [1, 2]
    assert [c for _, c in breaks] == pytest.approx([PI / 2, -PI / 6])


def test_circle_helper_is_the_papers_circle():
    path = circle((20.0, 20.0), 10.0)
    assert len(path) == 1
    assert path.length == pytest.approx(20.0 * PI)
    assert path.start == pytest.approx((30.0, 20.0))
    assert path.start_heading == pytest.approx(PI / 2)
    index, proj = path.locate(30.0, 15.0, 0)   # the paper's start point P_l = (30, 15)
    assert index == 0
    assert proj.distance == pytest.approx(10.0 - math.hypot(10.0, 5.0))
    cw = circle((0.0, 0.0), 2.0, PI / 2, ccw=False)
    assert cw.segments[0].sweep == -2 * PI
    assert cw.start_heading == pytest.approx(0.0, abs=1e-12)


# --- segment switching -----------------------------------------------------------------------

def test_locate_advances_at_the_end_of_each_segment():
    index, proj = EXAMPLE.locate(4.999, 0.3, 0)
    assert index == 0
    assert proj.s == pytest.approx(4.999)
    index, proj = EXAMPLE.locate(5.0, 0.3, 0)        # progress == length: switch
    assert index == 1
    assert proj.s == pytest.approx(0.0, abs=1e-12)
    assert proj.distance == pytest.approx(0.3)
    index, proj = EXAMPLE.locate(8.5, 4.0, 1)        # past the arc, on the second line
    assert index == 2
    assert proj.s == pytest.approx(1.0)


def test_locate_skips_several_segments_and_stays_on_the_last():
    index, proj = EXAMPLE.locate(11.0, 9.5, 0, window=math.inf)
    assert index == 3
    assert proj.s > EXAMPLE.segments[3].length      # past the end: stays on the last
    index, _ = EXAMPLE.locate(50.0, 50.0, 3)
    assert index == 3


def test_locate_moves_on_at_most_a_window_beyond_the_progress():
    # progress 5 m (the end of segment 0): segment 1 starts within 2 m of it, segment 2 not
    assert EXAMPLE.locate(11.0, 9.5, 0)[0] == 1
    assert EXAMPLE.locate(11.0, 9.5, 0, window=5.0)[0] == 2
    index = 0
    for _ in range(3):                                 # one window per call
        index, _ = EXAMPLE.locate(11.0, 9.5, index)
    assert index == 3


def test_locate_never_goes_back():
    index, proj = EXAMPLE.locate(0.5, 0.0, 2)        # near the start, but on segment 2
    assert index == 2
    assert proj.s < 0.0
    with pytest.raises(IndexError):
        EXAMPLE.locate(0.0, 0.0, 4)


def test_closest_picks_the_nearest_segment():
    assert EXAMPLE.closest(2.0, -1.0)[0] == 0
    assert EXAMPLE.closest(7.0, 1.0)[0] == 1
    index, proj = EXAMPLE.closest(7.0, 5.0)
    assert index == 2
    assert proj.distance == pytest.approx(1.0)      # left of the line going north
    # The carrier of segment 0 passes through (20, 0); the nearest segment there is the last.
    assert EXAMPLE.closest(11.0, 0.0)[0] != 0
    assert EXAMPLE.closest(0.0, 0.0)[0] == 0


def test_acquire_takes_the_earliest_pass_and_closest_the_nearest():
    from dpf_control.core.paths.pathspec import parse_spec_text

    eight = parse_spec_text('start 0 0 45; line 5; arc 5 270; line 10; arc -5 270; line 5')
    # 0.3 m right of the start: the crossing line (segment 2) passes through the point
    x, y = 0.3 * math.sin(PI / 4), -0.3 * math.cos(PI / 4)
    assert eight.closest(x, y)[0] == 2
    assert eight.acquire(x, y)[0] == 0
    assert eight.acquire(x, y, start=10.0)[0] == 2         # searching from 10 m on
    assert EXAMPLE.acquire(7.0, 5.0)[0] == 2               # far from the earlier segments
    assert list(EXAMPLE.distances(7.0, 5.0)) == pytest.approx(
        [seg.distance_to(7.0, 5.0) for seg in EXAMPLE])


# --- sparse poses ----------------------------------------------------------------------------

@pytest.mark.parametrize('form', ['sparse', 'auto'])
def test_sparse_round_trip_is_exact(form):
    path = chain(('line', 5.0), ('arc', 3.0, 90.0), ('line', 4.0), ('arc', -2.0, 120.0),
                 ('arc', 6.0, 30.0), start=(1.0, -2.0), heading=0.3)
    poses = to_poses(path)
    assert poses.shape == (6, 3)
    assert pose_form(poses) == 'sparse'
    back = from_poses(poses, form=form)
    assert len(back) == len(path)
    for a, b in zip(path.segments, back.segments, strict=True):
        assert same_segment(a, b), (a, b)


def test_sparse_corners_come_from_the_pose_yaws():
    poses = [(0.0, 0.0, 0.0), (2.0, 0.0, PI / 2), (2.0, 2.0, PI / 2)]
    path = from_poses(poses)
    assert [type(s) for s in path] == [Line, Line]
    assert path.heading_breaks() == [(1, pytest.approx(PI / 2))]
    arc = from_poses([(0.0, 0.0, 0.0), (3.0, 3.0, 0.0)]).segments[0]   # last yaw is not used
    assert isinstance(arc, Arc)
    assert arc.radius == pytest.approx(3.0)
    assert arc.sweep == pytest.approx(PI / 2)


def test_sparse_round_trip_of_a_full_circle_adds_its_middle():
    path = circle((20.0, 20.0), 10.0)
    poses = to_poses(path)
    assert len(poses) == 3
    back = from_poses(poses)
    assert len(back) == 2
    assert back.length == pytest.approx(path.length)
    assert back.end == pytest.approx(path.end)


@pytest.mark.parametrize(('poses', 'message'), [
    (np.empty((0, 3)), 'no poses'),
    ([], 'no poses'),
    ([(0.0, 0.0, 0.0)], 'one pose only'),
    ([(0.0, 0.0), (1.0, 0.0)], r'\(N, 3\)'),
    ([(0.0, 0.0, 0.0), (1.0, math.nan, 0.0), (2.0, 0.0, 0.0)], 'pose 1 is not finite'),
    ([(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (2.0, 0.0, math.inf)], 'pose 2 is not finite'),
    ([(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (1.0, 0.0, 0.5), (2.0, 0.0, 0.0)],
     'poses 1 and 2 are at the same position'),
    ([(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.5, 0.0, 0.0)], r'poses 1 -> 2: .*opposite the chord'),
])
def test_bad_poses_are_refused_with_the_index(poses, message):
    with pytest.raises(PathError, match=message):
        from_poses(poses)


def test_bad_form_and_tolerance():
    poses = [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0)]
    with pytest.raises(PathError, match='form must be one of'):
        from_poses(poses, form='medium')
    with pytest.raises(PathError, match='fit_tolerance'):
        from_poses(poses, form='dense', fit_tolerance=0.0)


# --- dense poses -----------------------------------------------------------------------------

def noisy_samples(path: GeometricPath, spacing: float, noise: float, seed: int) -> np.ndarray:
    """Positions every ``spacing`` along ``path``, each moved by less than ``noise``."""
    s = np.append(np.arange(0.0, path.length, spacing), path.length)
    xy = np.array([path.point_at(v) for v in s])
    rng = np.random.default_rng(seed)
    angle = rng.uniform(0.0, 2 * PI, len(xy))
    radius = noise * np.sqrt(rng.uniform(0.0, 1.0, len(xy)))
    return xy + np.column_stack([radius * np.cos(angle), radius * np.sin(angle)])


def max_deviation(path: GeometricPath, xy: np.ndarray) -> float:
    return max(min(seg.distance_to(x, y) for seg in path) for x, y in xy)


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_dense_fit_has_few_segments_within_tolerance(seed):
    xy = noisy_samples(EXAMPLE, 0.05, TOL / 3, seed)
    poses = np.column_stack([xy, np.zeros(len(xy))])   # planners often leave the yaw unset
    assert pose_form(poses) == 'dense'
    fit = from_poses(poses, fit_tolerance=TOL)
    assert len(fit) <= 2 * len(EXAMPLE)
    assert max_deviation(fit, xy) <= TOL
    assert fit.length == pytest.approx(EXAMPLE.length, rel=0.01)
    assert fit.start == pytest.approx(tuple(xy[0]))
    assert fit.end == pytest.approx(tuple(xy[-1]))
    # Joints are moved to where the heading kink is least: smooth junctions stay smooth.
    assert all(abs(change) < math.radians(2.0) for _, change in fit.heading_breaks())


def test_dense_fit_keeps_corners_and_arcs():
    path = chain(('line', 3.0), ('turn', 90.0), ('line', 3.0), ('arc', -1.5, 180.0),
                 ('arc', 4.0, 60.0))
    xy = noisy_samples(path, 0.05, TOL / 3, 7)
    fit = from_poses(np.column_stack([xy, np.zeros(len(xy))]), form='dense', fit_tolerance=TOL)
    assert len(fit) <= 2 * len(path)
    assert max_deviation(fit, xy) <= TOL
    corners = [c for _, c in fit.heading_breaks() if abs(c) > math.radians(10.0)]
    assert corners == [pytest.approx(PI / 2, abs=math.radians(2.0))]
    assert sum(isinstance(s, Arc) for s in fit) >= 2


def test_to_poses_dense_sampling_includes_the_end():
    poses = to_poses(EXAMPLE, spacing=0.5)
    steps = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    assert poses[0] == pytest.approx([0.0, 0.0, 0.0])
    assert poses[-1] == pytest.approx([10.0, 9.0, 0.0], abs=1e-12)
    assert steps.max() <= 0.5 + 1e-9
    assert steps.min() >= 0.25 - 1e-9
    fit = from_poses(to_poses(EXAMPLE, spacing=0.05))        # auto: dense; noise free
    assert len(fit) == len(EXAMPLE)
    with pytest.raises(PathError, match='spacing'):
        to_poses(EXAMPLE, spacing=0.0)


def test_auto_rule():
    close = [(0.1 * i, 0.0, 0.0) for i in range(4)]
    assert pose_form(close) == 'sparse'                       # fewer than 5 poses
    assert pose_form([(0.1 * i, 0.0, 0.0) for i in range(5)]) == 'dense'
    assert pose_form([(0.3 * i, 0.0, 0.0) for i in range(50)]) == 'sparse'
