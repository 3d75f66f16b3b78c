"""Property-based tests (hypothesis) of the path parser, path fitting, geometry and the
controller step.

Invariants: nothing but the documented error types escapes; torques are finite and within the
limit; a path read back from its own messages equals itself. ``DPF_HYPOTHESIS_PROFILE``
selects the profile: ``ci`` (default, a few thousand cases in all) or ``fuzz`` (``make fuzz``,
over 100,000 cases).
"""

from __future__ import annotations

import contextlib
import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, assume, example, given, settings
from hypothesis import strategies as st

from dpf_control.core.errors import PathError, PathSpecError
from dpf_control.core.law.batch_controller import BatchController
from dpf_control.core.law.controller import Controller, ControllerConfig
from dpf_control.core.paths.geometry import (
    MAX_COORDINATE,
    Arc,
    Line,
    wrap_angle,
    yaw_from_quaternion,
    yaws_from_quaternions,
)
from dpf_control.core.paths.path import GeometricPath, from_poses
from dpf_control.core.paths.pathspec import parse_spec_text, parse_spec_yaml, path_to_spec

# no explain phase: it traces every line of the code under test while shrinking, minutes
# for a controller step
_COMMON = {'deadline': None, 'print_blob': True,
           'phases': [Phase.explicit, Phase.reuse, Phase.generate, Phase.target, Phase.shrink],
           'suppress_health_check': [HealthCheck.too_slow, HealthCheck.filter_too_much]}
# CI runs the same cases every time (derandomized: a test run never flakes); make fuzz draws
# new ones on every run
settings.register_profile('ci', max_examples=150, derandomize=True, **_COMMON)
settings.register_profile('fuzz', max_examples=12_000, derandomize=False, **_COMMON)
settings.load_profile(os.environ.get('DPF_HYPOTHESIS_PROFILE', 'ci'))

CASES = {'cheap': 1.0, 'fit': 0.1}
"""Share of the profile's ``max_examples`` by cost: dense fitting is slow per case."""


def scaled(kind: str):
    """``settings`` with this test's share of the profile's case count."""
    return settings(max_examples=max(10, int(settings.default.max_examples * CASES[kind])))


# --- strategies ---------------------------------------------------------------------------------

any_float = st.floats(allow_nan=True, allow_infinity=True)
fair = st.floats(-50.0, 50.0, allow_nan=False)
number_text = st.one_of(
    any_float.map(repr), st.integers(-10**400, 10**400).map(str),
    st.sampled_from(['nan', 'inf', '-inf', '1e308', '1e-320', '0', '-0', '1e', '--1', 'x']))


@st.composite
def statements(draw) -> str:
    kind = draw(st.sampled_from(['start', 'line', 'arc', 'turn', 'bogus']))
    arity = {'start': 3, 'line': 1, 'arc': 2, 'turn': 1, 'bogus': 1}[kind]
    count = draw(st.sampled_from([arity, arity, arity, arity - 1, arity + 1]))
    return ' '.join([kind, *(draw(number_text) for _ in range(max(0, count)))])


@st.composite
def sane_segments(draw, max_segments: int = 6):
    """A realistic text spec: start, lines, arcs (laps too) and turns."""
    parts = [f'start {draw(fair):.6g} {draw(fair):.6g} {draw(st.floats(-180, 180)):.6g}']
    for _ in range(draw(st.integers(1, max_segments))):
        kind = draw(st.sampled_from(['line', 'arc', 'arc', 'turn']))
        if kind == 'line':
            parts.append(f'line {draw(st.floats(0.05, 30.0)):.6g}')
        elif kind == 'arc':
            radius = draw(st.floats(0.5, 20.0)) * draw(st.sampled_from([1, -1]))
            angle = draw(st.floats(1.0, 800.0)) * draw(st.sampled_from([1, -1]))
            parts.append(f'arc {radius:.6g} {angle:.6g}')
        else:
            parts.append(f'turn {draw(st.floats(-179, 179)):.6g}')
            parts.append(f'line {draw(st.floats(0.05, 30.0)):.6g}')
    return '; '.join(parts)


def close_paths(a: GeometricPath, b: GeometricPath, tol: float = 1e-6) -> bool:
    """The same geometry: length, and point and heading at every joint of either path and
    between them (a full circle that ends a path reads back from poses as two half circles)."""
    if not math.isclose(a.length, b.length, rel_tol=tol, abs_tol=tol):
        return False
    joints = np.union1d(a.offsets, b.offsets)
    s = np.union1d(joints, 0.5 * (joints + np.append(joints[1:], a.length)))
    s = np.append(s, a.length)
    for v in s:
        if math.dist(a.point_at(v), b.point_at(v)) > tol:
            return False
        inside = 1e-6 < v < a.length - 1e-6
        here = v + (1e-7 if inside else 0.0)   # just after a corner: the later heading
        if abs(wrap_angle(a.heading_at(here) - b.heading_at(here))) > 1e-6:
            return False
    return True


# --- the path parser ----------------------------------------------------------------------------

@scaled('cheap')
@given(st.lists(statements(), min_size=0, max_size=6).map('; '.join))
@example('line 1e307')
@example('start 1e308 0 0; line 1')
@example('arc 1e300 1e-300')
def test_spec_text_gives_a_path_or_a_path_spec_error(text):
    try:
        path = parse_spec_text(text)
    except PathSpecError:
        return
    for seg in path:
        assert all(abs(c) <= MAX_COORDINATE for c in (*seg.start, *seg.end))
    assert math.isfinite(path.length)


@scaled('cheap')
@given(st.text(max_size=80))
def test_any_text_gives_a_path_or_a_path_spec_error(text):
    with contextlib.suppress(PathSpecError):
        parse_spec_text(text)


yaml_values = st.recursive(
    st.one_of(st.none(), st.booleans(), any_float, st.integers(-10**30, 10**30),
              st.text(max_size=8)),
    lambda inner: st.one_of(st.lists(inner, max_size=4),
                            st.dictionaries(st.sampled_from(
                                ['start', 'segments', 'poses', 'form', 'fit_tolerance', 'line',
                                 'arc', 'turn', 'radius', 'angle', 'length', 'x']), inner,
                                max_size=4)),
    max_leaves=12)


@scaled('cheap')
@given(yaml_values)
@example({'segments': [{'arc': [1e300, 1e-300]}]})
@example({'poses': [[0, 0, 0], [1e308, 0, 0]]})
def test_yaml_gives_a_path_or_a_path_spec_error(data):
    with contextlib.suppress(PathSpecError):
        parse_spec_yaml(data)


@scaled('cheap')
@given(sane_segments())
def test_spec_round_trip(text):
    path = parse_spec_text(text)
    back = parse_spec_text(path_to_spec(path))
    assert close_paths(path, back, tol=1e-6)


# --- poses, messages and fitting ----------------------------------------------------------------

pose_arrays = st.integers(0, 8).flatmap(lambda n: st.lists(
    st.tuples(any_float, any_float, any_float) | st.tuples(fair, fair, fair),
    min_size=n, max_size=n))


@scaled('cheap')
@given(pose_arrays, st.sampled_from(['auto', 'sparse', 'dense']))
@example([(0.0, 0.0, 1.7976931348623157e308), (1.0, 0.0, 0.0)], 'sparse')   # a huge yaw
@example([(0.0, 0.0, -1e300), (1.0, 1.0, 0.0), (2.0, 0.0, 5e299)], 'sparse')
def test_poses_give_a_path_or_a_path_error(poses, form):
    try:
        path = from_poses(np.array(poses, dtype=float).reshape(-1, 3), form=form)
    except PathError:
        return
    assert math.isfinite(path.length) and path.length > 0.0


@scaled('cheap')
@given(st.tuples(any_float, any_float, any_float, any_float))
@example((0.0, 0.0, 1.2711610061536462e+308, 1.2711610061536464e+308))   # overflowed
@example((0.0, 0.0, math.nan, 1.0))
def test_quaternions_give_a_yaw_or_a_value_error(q):
    try:
        yaw = yaw_from_quaternion(*q)
    except ValueError:
        with pytest.raises(PathError):
            yaws_from_quaternions(np.array([q]))
        return
    assert -math.pi <= yaw <= math.pi
    assert math.cos(yaws_from_quaternions(np.array([q]))[0] - yaw) == pytest.approx(1.0)


def message_poses(path: GeometricPath, spacing: float | None) -> np.ndarray:
    """``path`` as dpf_path sends it, serialised, then read as the controller reads it."""
    from rclpy.serialization import serialize_message

    from dpf_control.bags import cdr
    from dpf_control.ros.path_message import to_message

    fields = cdr.decode_path(serialize_message(to_message(path, 'odom', spacing)))
    raw = np.array(fields.poses).reshape(-1, 7)
    return np.column_stack((raw[:, :2], yaws_from_quaternions(raw[:, 3:7])))


@scaled('cheap')
@given(sane_segments())
@example('start 0 0 0; line 1; line 1; line 1; line 1; line 1; arc 1 360')  # a full circle
def test_a_path_read_back_from_its_own_message_equals_itself(text):
    path = parse_spec_text(text)
    back = from_poses(message_poses(path, None), form='sparse')
    assert close_paths(path, back, tol=1e-6)


@scaled('fit')
@given(sane_segments(max_segments=4), st.floats(0.02, 0.2))
@example('start 0 0 0; line 1; line 1; turn 103; line 0.5', 0.1875)   # a cut corner
def test_dense_fit_keeps_every_pose_within_tolerance(text, spacing):
    path = parse_spec_text(text)
    assume(path.length < 400.0)
    poses = message_poses(path, spacing)
    assume(len(poses) >= 5)
    fitted = from_poses(poses, form='dense', fit_tolerance=0.01)
    worst = max(float(np.min(fitted.distances(x, y))) for x, y in poses[:, :2])
    assert worst <= 0.01 + 1e-9
    assert fitted.start == pytest.approx(tuple(poses[0, :2]), abs=1e-9)
    assert fitted.end == pytest.approx(tuple(poses[-1, :2]), abs=1e-9)
    # a corner between two poses is cut, by at most one spacing
    corners = len(path.heading_breaks(1e-3))
    assert fitted.length == pytest.approx(path.length, rel=0.02, abs=0.05 + corners * spacing)


# --- geometry -----------------------------------------------------------------------------------

@st.composite
def segments(draw):
    if draw(st.booleans()):
        start = (draw(fair), draw(fair))
        return Line.from_heading(start, draw(st.floats(-4, 4)), draw(st.floats(0.01, 30.0)))
    return Arc((draw(fair), draw(fair)), draw(st.floats(0.01, 30.0)),
               draw(st.floats(-10.0, 10.0)),
               draw(st.floats(0.01, 2 * math.pi)) * draw(st.sampled_from([1, -1])))


@scaled('cheap')
@given(segments(), st.floats(-80.0, 80.0), st.floats(-80.0, 80.0))
def test_projection_is_consistent(seg, x, y):
    proj = seg.project(x, y)
    values = (proj.distance, proj.s, *proj.foot, *proj.tangent, *proj.normal, proj.curvature)
    assert all(math.isfinite(v) for v in values)
    assert math.hypot(*proj.tangent) == pytest.approx(1.0)
    # the foot is |distance| away, the left normal points from the foot towards a left point
    assert math.dist(proj.foot, (x, y)) == pytest.approx(abs(proj.distance), abs=1e-9)
    nx, ny = proj.normal
    assert nx * (x - proj.foot[0]) + ny * (y - proj.foot[1]) == pytest.approx(proj.distance,
                                                                              abs=1e-9)
    if 0.0 <= proj.s <= seg.length:
        assert seg.point_at(proj.s) == pytest.approx(proj.foot, abs=1e-7)
        assert seg.distance_to(x, y) == pytest.approx(abs(proj.distance), abs=1e-9)
    assert seg.distance_to(x, y) >= abs(proj.distance) - 1e-9
    nearest = GeometricPath([seg]).distances(x, y)[0]
    assert nearest == pytest.approx(seg.distance_to(x, y), abs=1e-7)


@scaled('cheap')
@given(st.floats(allow_nan=False, allow_infinity=False), st.floats(0.01, 10.0),
       st.floats(-6.0, 6.0).filter(lambda a: abs(a) > 1e-3))
def test_any_finite_heading_is_read_modulo_a_turn(heading, radius, sweep):
    wrapped = math.remainder(heading, 2 * math.pi)
    a = Arc.from_heading((1.0, 2.0), heading, radius, sweep)
    b = Arc.from_heading((1.0, 2.0), wrapped, radius, sweep)
    assert a.end == pytest.approx(b.end, abs=1e-9)
    assert Line.from_heading((1.0, 2.0), heading, radius).end == pytest.approx(
        Line.from_heading((1.0, 2.0), wrapped, radius).end, abs=1e-9)


# --- the controller step ------------------------------------------------------------------------

CONTROL_PATHS = [parse_spec_text('line 5; arc 3 90; line 4; arc -2 90'),
                 parse_spec_text('start 0 0 45; line 5; arc 5 270; line 10; arc -5 270; line 5'),
                 parse_spec_text('start 0 -5 0; arc 5 720')]
state_value = st.one_of(st.floats(-30.0, 30.0), any_float)


@scaled('cheap')
@given(st.sampled_from(range(len(CONTROL_PATHS))),
       st.sampled_from(['path_following', 'trajectory_tracking']),
       st.lists(st.tuples(state_value, state_value, state_value, state_value, state_value,
                          state_value), min_size=1, max_size=4),
       st.floats(0.5, 400.0), st.sampled_from([0.0, 0.3, -0.6]))
# an invalid first measurement: the adaptive law's filters start at the next one in both cores
@example(0, 'trajectory_tracking', [(0.0, 0.0, 0.0, 0.0, 0.0, math.inf),
                                    (0.0, 0.0, 0.0, 0.0, 1.0, 0.0),
                                    (0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
                                    (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)], 1.0, 0.0)
def test_controller_step_gives_bounded_finite_torques(which, mode, states, limit, big_l):
    path = CONTROL_PATHS[which]
    # the states jump about at random: no re-acquisition (which the batch core leaves out) but
    # for the largest jumps (the comparison below skips those)
    config = ControllerConfig(mode=mode, torque_limit=limit, L=big_l, relocate_distance=1e6)
    ctl = Controller(config)
    x0, y0, phi0 = states[0][:3]
    assume(all(map(math.isfinite, (x0, y0, phi0))))
    ctl.set_path(path, x0, y0, phi0)
    batch = BatchController(path, config, 1)
    batch.reset([x0], [y0], [phi0])
    for k, (x, y, phi, v, w, vd) in enumerate(states):
        out = ctl.step(0.01 * k, x, y, phi, v, w, vd)
        assert math.isfinite(out.tau_r) and math.isfinite(out.tau_l)
        assert max(abs(out.tau_r), abs(out.tau_l)) <= limit * (1 + 1e-12)
        assert 0 <= out.segment < len(path)
        bout = batch.step(0.01 * k, np.array([x]), np.array([y]), np.array([phi]),
                          np.array([v]), np.array([w]), np.array([vd]))
        assert np.all(np.isfinite(bout.tau_r)) and np.all(np.isfinite(bout.tau_l))
        assert max(abs(float(bout.tau_r[0])), abs(float(bout.tau_l[0]))) <= limit * (1 + 1e-12)
        # the batch core agrees (it never re-acquires the path: only until the scalar does)
        if ctl.relocations == 0 and all(abs(c) < 1e6 for c in (x, y, phi, v, w, vd)):
            assert int(bout.segment[0]) == out.segment
            assert float(bout.tau_r[0]) == pytest.approx(out.tau_r, rel=1e-6, abs=1e-6)
            assert float(bout.tau_l[0]) == pytest.approx(out.tau_l, rel=1e-6, abs=1e-6)
