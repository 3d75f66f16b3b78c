"""Limits on what a path may be, and quaternions read into yaws: refused with a clear error."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dpf_control.core.errors import PathError, PathSpecError
from dpf_control.core.paths.geometry import (
    MAX_COORDINATE,
    MAX_RADIUS,
    MIN_RADIUS,
    Arc,
    Line,
    yaw_from_quaternion,
    yaws_from_quaternions,
)
from dpf_control.core.paths.path import (
    MAX_PATH_LENGTH,
    MAX_POSES,
    MAX_SEGMENTS,
    GeometricPath,
    from_poses,
)
from dpf_control.core.paths.pathspec import parse_spec_text


@pytest.mark.parametrize(('text', 'message'), [
    ('line 1e307', 'LENGTH'),
    ('start 1e308 0 0; line 1', 'X'),
    ('start 0 -1e308 0; line 1', 'Y'),
    (f'line {MAX_PATH_LENGTH * 2}', 'LENGTH'),
    (f'arc {MAX_RADIUS * 10} 1', 'RADIUS'),
    (f'arc {MIN_RADIUS / 10} 90', 'RADIUS'),
    ('arc 1e300 1e-300', 'RADIUS'),
    ('line 2e6', 'coordinate'),
    ('arc 1 3.6e9', 'length limit'),
    ('arc 1 3.6e7', 'segments'),
])
def test_absurd_specs_are_refused_naming_the_statement(text, message):
    with pytest.raises(PathSpecError, match=message) as info:
        parse_spec_text(text)
    assert info.value.statement is not None


def test_many_statements_are_refused():
    with pytest.raises(PathSpecError, match='segments'):
        parse_spec_text('; '.join(['line 1'] * (MAX_SEGMENTS + 1)))


@pytest.mark.parametrize('value', [1e307, -1e308, MAX_COORDINATE * 1.5])
def test_poses_beyond_the_coordinate_limit_are_refused_with_the_index(value):
    poses = [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (value, 0.0, 0.0)]
    with pytest.raises(PathError, match=r'pose 2 .*coordinate'):
        from_poses(poses)


def test_too_many_poses_are_refused():
    poses = np.zeros((MAX_POSES + 1, 3))
    poses[:, 0] = np.arange(MAX_POSES + 1) * 1e-3
    with pytest.raises(PathError, match='poses'):
        from_poses(poses)


def test_segments_check_their_limits():
    with pytest.raises(PathError, match='coordinate'):
        Line((0.0, 0.0), (2 * MAX_COORDINATE, 0.0))
    with pytest.raises(PathError, match='radius'):
        Arc((0.0, 0.0), MIN_RADIUS / 2, 0.0, 1.0)
    with pytest.raises(PathError, match='radius'):
        Arc((0.0, 0.0), MAX_RADIUS * 2, 0.0, 1e-9)
    half = [Arc((0.0, 0.0), 5e5, 0.0, math.pi), Arc((0.0, 0.0), 5e5, math.pi, math.pi)]
    assert 8 * half[0].length > MAX_PATH_LENGTH
    with pytest.raises(PathError, match='length'):
        GeometricPath(half * 4)


# --- quaternions -----------------------------------------------------------------------------

@pytest.mark.parametrize('scale', [1.0, 0.3, 7.0, 1e-200, 1e200])
@pytest.mark.parametrize('yaw', [0.0, 0.7, -2.5, math.pi])
def test_yaw_of_a_scaled_quaternion_is_the_yaw(yaw, scale):
    q = (0.0, 0.0, scale * math.sin(yaw / 2), scale * math.cos(yaw / 2))
    assert math.cos(yaw_from_quaternion(*q) - yaw) == pytest.approx(1.0, abs=1e-12)
    assert math.cos(yaws_from_quaternions(np.array([q]))[0] - yaw) == pytest.approx(1.0,
                                                                                     abs=1e-12)


def test_yaw_of_a_tilted_quaternion_is_its_heading():
    # 90 deg yaw then 30 deg roll (ZYX): the heading is still 90 deg
    cy, sy = math.cos(math.pi / 4), math.sin(math.pi / 4)
    cr, sr = math.cos(math.pi / 12), math.sin(math.pi / 12)
    q = (sr * cy, sr * sy, cr * sy, cr * cy)
    assert yaw_from_quaternion(*q) == pytest.approx(math.pi / 2)


@pytest.mark.parametrize('q', [(0.0, 0.0, 0.0, 0.0), (0.0, 0.0, math.nan, 1.0),
                               (math.inf, 0.0, 0.0, 1.0)])
def test_zero_and_non_finite_quaternions_are_refused(q):
    with pytest.raises(ValueError, match='quaternion'):
        yaw_from_quaternion(*q)
    with pytest.raises(PathError, match='pose 1: quaternion'):
        yaws_from_quaternions(np.array([(0.0, 0.0, 0.0, 1.0), q]))


def test_one_yaw_helper_everywhere():
    """No copy of the quaternion-to-yaw formula outside geometry.py."""
    from pathlib import Path as FsPath

    root = FsPath(__file__).resolve().parent.parent
    hits = [str(f.relative_to(root)) for pkg in ('dpf_control', 'dpf_sim', 'bench')
            for f in (root / pkg).rglob('*.py')
            if 'atan2(2' in f.read_text().replace(' ', '') and f.name != 'geometry.py']
    assert hits == []


@pytest.mark.parametrize('spec', ['line 1e307', 'start 1e308 0 0; line 1', 'arc 1e-9 90'])
def test_dpf_path_refuses_absurd_paths_before_sending(spec, capsys):
    from dpf_control.tools.path import main

    with pytest.raises(SystemExit) as info:
        main([spec, '--once', '--timeout', '0'])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "dpf_path: error: statement 1" in err and ('at most' in err or 'within' in err)


@pytest.mark.parametrize('heading', [1e300, -1.7976931348623157e308, 2 * math.pi * 1e9 + 0.3])
def test_headings_are_read_modulo_a_turn(heading):
    from dpf_control.core.paths.geometry import segment_through

    wrapped = math.remainder(heading, 2 * math.pi)
    for make in (lambda h: Arc.from_heading((1.0, 2.0), h, 3.0, 1.0),
                 lambda h: Line.from_heading((1.0, 2.0), h, 3.0),
                 lambda h: segment_through((1.0, 2.0), h, (2.0, 1.0))):
        a, b = make(heading), make(wrapped)
        assert a.end == pytest.approx(b.end, abs=1e-9)
        assert math.cos(a.start_heading - b.start_heading) == pytest.approx(1.0)
    assert Arc((1.0, 2.0), 3.0, heading, 1.0).end == pytest.approx(
        Arc((1.0, 2.0), 3.0, wrapped, 1.0).end, abs=1e-9)
    sparse = from_poses([(1.0, 2.0, heading), (2.0, 1.0, 0.0)], form='sparse')
    assert sparse.segments[0].end == pytest.approx((2.0, 1.0), abs=1e-9)
    assert sparse == from_poses([(1.0, 2.0, wrapped), (2.0, 1.0, 0.0)], form='sparse') or \
        math.cos(sparse.start_heading - wrapped) == pytest.approx(1.0)
