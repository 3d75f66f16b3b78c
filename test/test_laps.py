"""Full circles, repeated laps and self-crossing paths: fitted, located and followed in order."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dpf_control.core.law.controller import ControllerConfig
from dpf_control.core.loop.batch import run_batch
from dpf_control.core.loop.closed_loop import run
from dpf_control.core.paths.geometry import Arc
from dpf_control.core.paths.path import GeometricPath, from_poses, to_poses
from dpf_control.core.paths.pathspec import parse_spec_text

R = 5.0
TWO_LAPS = parse_spec_text(f'start 0 {-R} 0; arc {R} 720')
LAPS_BETWEEN_LINES = parse_spec_text(f'start -5 {-R} 0; line 5; arc {R} 360; arc {R} 360; '
                                     'line 5')
EIGHT = 'line 5; arc 5 270; line 10; arc -5 270; line 5'
TWO_EIGHTS = parse_spec_text(f'start 0 0 45; {EIGHT}; {EIGHT}')


def test_laps_in_the_spec_are_arcs_of_at_most_half_a_turn():
    assert len(TWO_LAPS) == 4
    assert all(isinstance(s, Arc) and s.ccw for s in TWO_LAPS)
    assert TWO_LAPS.length == pytest.approx(4 * math.pi * R)
    assert TWO_LAPS.end == pytest.approx((0.0, -R), abs=1e-9)
    assert LAPS_BETWEEN_LINES.length == pytest.approx(10 + 4 * math.pi * R)
    assert parse_spec_text('arc 2 -540').length == pytest.approx(3 * math.pi * 2)


def turning(path: GeometricPath) -> float:
    """Total signed turning (rad) of a path: arcs' sweeps plus corners."""
    return sum(s.sweep for s in path if isinstance(s, Arc)) + sum(
        c for _, c in path.heading_breaks())


@pytest.mark.parametrize('path', [TWO_LAPS, LAPS_BETWEEN_LINES, TWO_EIGHTS],
                         ids=['two laps', 'laps between lines', 'two figure-eights'])
@pytest.mark.parametrize('spacing', [0.05, 0.2])
def test_dense_laps_are_fitted_in_order(path, spacing):
    poses = to_poses(path, spacing)
    fitted = from_poses(poses, form='dense')
    assert fitted.length == pytest.approx(path.length, rel=2e-3)
    assert turning(fitted) == pytest.approx(turning(path), abs=0.05)   # no reversed arc
    assert fitted.end == pytest.approx(path.end, abs=1e-9)
    # every pose is near the fitted path at about its own arc length (in order, lap by lap)
    s = np.linspace(0.0, fitted.length, len(poses))
    near = [min(math.dist(fitted.point_at(v), p) for v in (u - 0.3, u, u + 0.3))
            for u, p in zip(s[::25], poses[::25, :2], strict=True)]
    assert max(near) < 0.5


@pytest.mark.parametrize('path', [TWO_LAPS, LAPS_BETWEEN_LINES, TWO_EIGHTS],
                         ids=['two laps', 'laps between lines', 'two figure-eights'])
def test_sparse_laps_read_back(path):
    back = from_poses(to_poses(path))
    assert len(back) == len(path)
    assert back.length == pytest.approx(path.length, rel=1e-12)


def lap_count_ok(path: GeometricPath, trace_segment: np.ndarray) -> None:
    assert np.all(np.diff(trace_segment) >= 0)          # never back, never another lap
    assert np.all(np.diff(trace_segment) <= 1)          # and never skips one
    assert trace_segment[-1] == len(path) - 1


FORMS = {
    'two laps sparse': TWO_LAPS,
    'two laps dense': from_poses(to_poses(TWO_LAPS, 0.05)),
    'laps between lines dense': from_poses(to_poses(LAPS_BETWEEN_LINES, 0.05)),
    'two figure-eights sparse': TWO_EIGHTS,
    'two figure-eights dense': from_poses(to_poses(TWO_EIGHTS, 0.05)),
}


@pytest.mark.parametrize('name', FORMS)
def test_followed_lap_after_lap_in_the_closed_loop(name):
    path = FORMS[name]
    x0, y0 = path.start
    h0 = path.start_heading
    # start 0.3 m to the right of the start, facing along the path
    pose = (x0 + 0.3 * math.sin(h0), y0 - 0.3 * math.cos(h0), h0)
    duration = path.length / 3.0 + 10.0
    trace = run(path, ControllerConfig(), initial_pose=pose, desired_speed=3.0,
                duration=duration, period=0.01)
    lap_count_ok(path, trace.segment)
    assert bool(trace.finished[-1])
    d = ControllerConfig().model.d
    end_l = (trace.x[-1] + d * math.cos(trace.yaw[-1]), trace.y[-1] + d * math.sin(trace.yaw[-1]))
    assert math.dist(end_l, path.end) < 0.05
    assert np.all(trace.v[100:-1] > 0.0)                 # never turns round
    assert np.unwrap(trace.yaw)[-1] - pose[2] == pytest.approx(turning(path), abs=0.3)
    settled = trace.t > 8.0
    assert np.max(np.abs(trace.h1[settled])) < 0.1     # transients at curvature steps
    if 'sparse' in name:
        return
    batch = run_batch(path, ControllerConfig(), initial_poses=[pose], desired_speeds=3.0,
                      duration=duration, period=0.01)
    assert int(batch.segment[0]) == len(path) - 1
    assert bool(batch.finished[0])


def test_a_new_path_is_acquired_on_its_first_lap():
    from dpf_control.core.law.controller import Controller

    ctl = Controller()
    dense = FORMS['two laps dense']
    for x, y in [(0.0, -R), (0.2, -R - 0.1), (-0.5, -R + 0.2)]:
        ctl.set_path(dense, x, y, 0.0)
        assert dense.offsets[ctl.segment] < 0.5 * dense.length
