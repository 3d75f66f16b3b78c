"""Path spec text and YAML: parsing, error messages, round trips, files."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pathcheck import same_segment

from dpf_control.core.errors import PathError, PathSpecError
from dpf_control.core.paths.geometry import Arc, Line
from dpf_control.core.paths.path import GeometricPath, circle, from_poses, to_poses
from dpf_control.core.paths.pathspec import (
    load_path_file,
    parse_spec_text,
    parse_spec_yaml,
    path_to_spec,
)

PI = math.pi
EXAMPLE_TEXT = 'start 0 0 0; line 5; arc 3 90; line 4; arc -2 90'
EXAMPLE_YAML = """
start: [0, 0, 0]        # x, y, heading_deg
segments:
  - line: 5
  - arc: {radius: 3, angle: 90}
  - line: {length: 4}
  - arc: [-2, 90]
"""
# By hand: (0,0) -> line -> (5,0); left arc about (5,3) -> (8,3) heading 90; line -> (8,7);
# right arc about (10,7) -> (10,9) heading 0.
EXPECTED = (
    Line((0.0, 0.0), (5.0, 0.0)),
    Arc((5.0, 3.0), 3.0, -PI / 2, PI / 2),
    Line((8.0, 3.0), (8.0, 7.0)),
    Arc((10.0, 7.0), 2.0, PI, -PI / 2),
)


def assert_same_path(a: GeometricPath, b: GeometricPath, tol: float = 1e-9) -> None:
    assert len(a) == len(b)
    for x, y in zip(a.segments, b.segments, strict=True):
        assert same_segment(x, y, tol), (x, y)


# --- text ------------------------------------------------------------------------------------

def test_example_text_by_hand():
    path = parse_spec_text(EXAMPLE_TEXT)
    assert_same_path(path, GeometricPath(EXPECTED), 1e-12)
    assert path.end == pytest.approx((10.0, 9.0), abs=1e-12)
    assert path.end_heading == pytest.approx(0.0, abs=1e-12)
    assert path.heading_breaks() == []


def test_text_layout_comments_and_default_start():
    text = """
    # the example, one statement a line
    line 5      # along +x from the origin
    arc 3 90;  line 4
    ARC -2 90
    """
    assert_same_path(parse_spec_text(text), GeometricPath(EXPECTED), 1e-12)


@pytest.mark.parametrize(('statement', 'ccw'), [
    ('arc 3 90', True), ('arc -3 90', False), ('arc 3 -90', False), ('arc -3 -90', True),
])
def test_arc_turn_direction_rules(statement, ccw):
    arc = parse_spec_text(statement).segments[0]
    assert arc.ccw is ccw
    assert arc.radius == 3.0
    assert abs(arc.sweep) == pytest.approx(PI / 2)
    assert arc.end == pytest.approx((3.0, 3.0 if ccw else -3.0))


def test_start_pose_and_turn():
    path = parse_spec_text('start 1 2 90; line 2; turn -90; line 3')
    assert path.start == (1.0, 2.0)
    assert path.segments[0].end == pytest.approx((1.0, 4.0))
    assert path.end == pytest.approx((4.0, 4.0))
    assert path.heading_breaks() == [(1, pytest.approx(-PI / 2))]


def test_circle_spec_is_the_circle_helper():
    assert_same_path(parse_spec_text('start 30 20 90; arc 10 360'), circle((20.0, 20.0), 10.0))


@pytest.mark.parametrize(('text', 'message', 'token'), [
    ('start 0 0 0; line 5; arc 3', "statement 3 'arc 3': expected 'arc RADIUS ANGLE_DEG', "
     'got 1 number', None),
    ('line 5; line 1 2', "statement 2 'line 1 2': expected 'line LENGTH', got 2 numbers", '2'),
    ('line five', "statement 1 'line five': 'five' is not a number", 'five'),
    ('line 5; lin 3', "statement 2 'lin 3': unknown command 'lin'", 'lin'),
    ('line 5\narc 3 nan', r"statement 2 \(line 2\) 'arc 3 nan': 'nan' is not a finite number",
     'nan'),
    ('line -1', 'LENGTH must be positive, got -1', '-1'),
    ('arc 0 90', 'RADIUS must be nonzero', '0'),
    ('arc 2 0', 'ANGLE_DEG must be nonzero', '0'),
    ('line 1; start 0 0 0', "statement 2 'start 0 0 0': 'start' must be the first", 'start'),
    ('line 1; turn 200; line 1', 'within \\[-180, 180\\]', '200'),
    ('line 1; turn 20', "statement 2 'turn 20': a 'turn' must be followed", 'turn'),
    ('# nothing', 'no segments', None),
])
def test_bad_text_names_the_statement_and_token(text, message, token):
    with pytest.raises(PathSpecError, match=message) as info:
        parse_spec_text(text)
    assert info.value.token == token
    assert isinstance(info.value, PathError)


# --- YAML ------------------------------------------------------------------------------------

def test_example_yaml_equals_the_text():
    assert_same_path(parse_spec_yaml(EXAMPLE_YAML), GeometricPath(EXPECTED), 1e-12)
    mapping = {'segments': [{'line': 5}, {'arc': {'radius': 3, 'angle': 90}}, 'line 4',
                            {'arc': {'radius': -2, 'angle': 90}}]}
    assert_same_path(parse_spec_yaml(mapping), GeometricPath(EXPECTED), 1e-12)
    assert_same_path(parse_spec_yaml(f'"{EXAMPLE_TEXT}"'), GeometricPath(EXPECTED), 1e-12)


def test_yaml_poses_are_sparse_with_degrees():
    path = parse_spec_yaml('poses: [[0, 0, 0], [5, 0, 0], [8, 3, 90], [8, 7, 90], [10, 9, 0]]')
    assert_same_path(path, GeometricPath(EXPECTED))


@pytest.mark.parametrize(('text', 'message', 'token'), [
    ('segments: [{arc: {radius: 3}}]', r'segments item 1 .*missing \[.angle.\]', 'angle'),
    ('segments: [{line: 1}, {lin: 3}]', "segments item 2 .*unknown segment 'lin'", 'lin'),
    ('segments: [{line: yes}]', 'length must be a number', 'True'),
    ('segments: [{arc: [3]}]', r'expected \[RADIUS, ANGLE\], got 1 values', None),
    ('segment: [{line: 1}]', r"unknown key\(s\) \['segment'\]", 'segment'),
    ('start: [0, 0]\nsegments: [{line: 1}]', "'start' must be", 'start'),
    ('poses: [[0, 0, 0], [0, 0, 0]]', 'poses 0 and 1 are at the same position', None),
    ('[1, 2', 'invalid YAML', None),
    ('42', 'must be a mapping', None),
])
def test_bad_yaml_names_the_item(text, message, token):
    with pytest.raises(PathSpecError, match=message) as info:
        parse_spec_yaml(text)
    assert info.value.token == token


# --- round trips and files -------------------------------------------------------------------

def test_path_to_spec_of_the_example_is_the_example():
    assert path_to_spec(parse_spec_text(EXAMPLE_TEXT)) == EXAMPLE_TEXT


@pytest.mark.parametrize('text', [
    'start 1.5 -2 30; line 2.25; arc -0.8 135; turn 45; arc 4 -20; line 0.1',
    'start 30 20 90; arc 10 360',
    'start 0 0 -170; line 1; turn -90; line 1; turn 180; line 3',
])
def test_path_to_spec_round_trip(text):
    path = parse_spec_text(text)
    again = parse_spec_text(path_to_spec(path))
    assert_same_path(again, path)
    assert path_to_spec(again) == path_to_spec(path)


def test_path_to_spec_of_arbitrary_segments():
    poses = to_poses(parse_spec_text(EXAMPLE_TEXT), spacing=0.05)
    poses[:, 1] += 0.003 * np.sin(np.arange(len(poses)))   # a dense fit: small kinks
    path = from_poses(poses)
    assert path.heading_breaks()
    assert_same_path(parse_spec_text(path_to_spec(path)), path, 1e-8)


def test_load_path_file(tmp_path):
    (tmp_path / 'p.yaml').write_text(EXAMPLE_YAML)
    (tmp_path / 'p.txt').write_text(EXAMPLE_TEXT.replace('; ', '\n'))
    (tmp_path / 'bad.path').write_text('line 5\narc 3\n')
    for name in ('p.yaml', 'p.txt'):
        assert_same_path(load_path_file(tmp_path / name), GeometricPath(EXPECTED), 1e-12)
    with pytest.raises(PathSpecError, match=r"bad\.path: statement 2 \(line 2\) 'arc 3'") as info:
        load_path_file(tmp_path / 'bad.path')
    assert info.value.statement == 2
    with pytest.raises(PathSpecError, match='cannot read path file'):
        load_path_file(tmp_path / 'missing.yaml')
