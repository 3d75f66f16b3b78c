"""The controller node's pure rules without ROS: desired speed, path intake, markers, the
shared log throttle and the relocation watch."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from dpf_control.core.errors import PathError
from dpf_control.core.law.controller import ControllerConfig, plan_key
from dpf_control.core.law.relocation import RelocationWatch
from dpf_control.core.nodes import markers, speed_policy
from dpf_control.core.nodes.path_intake import PathIntake
from dpf_control.core.nodes.throttle import Throttle
from dpf_control.core.paths.path import MARKER_MAX_POINTS, to_poses
from dpf_control.core.paths.pathspec import parse_spec_text

FORWARD = ControllerConfig()
BACKWARD = ControllerConfig(L=-1.0)     # L < -d: reverse


# --- desired speed ---------------------------------------------------------------------------

def test_a_speed_is_clamped_to_max_speed_with_a_warning() -> None:
    assert speed_policy.clamp(2.0, FORWARD) == (2.0, '', '')
    clamped = speed_policy.clamp(-1e6, BACKWARD)
    assert clamped.speed == -FORWARD.max_speed
    assert clamped.warning == 'desired speed -1000000.0 m/s clamped to +-6.0 m/s'


@pytest.mark.parametrize('speed, config, why', [
    (math.nan, FORWARD, 'desired speed nan refused: not finite; keeping 0.5 m/s'),
    (-1.0, FORWARD, 'desired speed -1.0 m/s refused: with L = 0.0 > -d the robot drives '
                    'forwards'),
    (1.0, BACKWARD, 'desired speed 1.0 m/s refused: with L = -1.0 < -d the robot drives '
                    'backwards'),
])
def test_a_speed_from_the_topic_is_refused_when_not_finite_or_of_the_wrong_sign(
        speed, config, why) -> None:
    update = speed_policy.from_topic(speed, 0.5, config)
    assert update.speed == 0.5 and update.error.startswith(why)
    assert update.error.endswith('keeping 0.5 m/s')


def test_zero_fits_both_directions_and_a_speed_in_use_of_the_wrong_sign_stops_the_robot() -> None:
    assert speed_policy.wrong_sign(0.0, FORWARD) == speed_policy.wrong_sign(0.0, BACKWARD) == ''
    assert speed_policy.from_topic(-0.3, 0.5, BACKWARD) == (-0.3, '', '')
    assert speed_policy.stops_robot(1.0, FORWARD) == ''
    assert speed_policy.stops_robot(1.0, BACKWARD).endswith(
        ': the robot stops on the path until a speed of the right sign arrives')


# --- path intake -----------------------------------------------------------------------------

MIXED = parse_spec_text('start 0 0 0; line 5; arc 3 90; line 4')


def poses_of(path, spacing=None) -> list[tuple[float, ...]]:
    return [(x, y, 0.0, 0.0, 0.0, math.sin(h / 2), math.cos(h / 2))
            for x, y, h in to_poses(path, spacing)]


def prepare(intake: PathIntake, poses, frame_id='odom', pose_frames=None,
            config=FORWARD):
    return intake.prepare(frame_id, pose_frames or {}, poses, frame='odom',
                          fit_tolerance=0.01, config=config)


@pytest.mark.parametrize('spacing', [None, 0.05])
def test_a_path_is_read_drawn_and_planned(spacing) -> None:
    prepared = prepare(PathIntake(), poses_of(MIXED, spacing))
    assert len(prepared.path) == 3
    assert prepared.path.length == pytest.approx(MIXED.length, abs=1e-6)
    assert prepared.plan is not None and prepared.plan.key == plan_key(prepared.path, FORWARD)
    kinds = [strip.color for strip in prepared.strips]
    assert kinds == [markers.LINE_COLOR, markers.ARC_COLOR, markers.LINE_COLOR]
    assert all(np.allclose(s.points[0], p, atol=0.02) for s, p in zip(
        prepared.strips, [(0.0, 0.0), (5.0, 0.0), (8.0, 3.0)], strict=True))


def test_the_plan_follows_the_configuration_and_the_velocity_laws_have_none() -> None:
    assert prepare(PathIntake(), poses_of(MIXED), config=replace(
        FORWARD, mode='stanley')).plan is None
    weak = prepare(PathIntake(), poses_of(MIXED), config=replace(FORWARD, torque_limit=5.0))
    assert weak.plan.plan.binds


def test_the_path_in_use_sent_again_is_nothing_new_until_forgotten() -> None:
    intake = PathIntake()
    assert prepare(intake, poses_of(MIXED)) is not None
    assert prepare(intake, poses_of(MIXED)) is None
    intake.forget()
    assert prepare(intake, poses_of(MIXED)) is not None


@pytest.mark.parametrize('frame_id, pose_frames, why', [
    ('map', {}, "path frame 'map' is not 'odom'"),
    ('odom', {'odom': 0, 'map': 2}, "pose 2 frame 'map' is not 'odom'"),
])
def test_a_path_in_another_frame_is_refused(frame_id, pose_frames, why) -> None:
    intake = PathIntake()
    with pytest.raises(PathError, match=why):
        prepare(intake, poses_of(MIXED), frame_id, pose_frames)
    assert prepare(intake, poses_of(MIXED)) is not None      # nothing remembered of it


def test_a_bad_path_is_refused_and_not_remembered() -> None:
    intake = PathIntake()
    with pytest.raises(ValueError):
        prepare(intake, [(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)])
    assert prepare(intake, poses_of(MIXED)) is not None


def test_markers_keep_within_their_budget() -> None:
    many = parse_spec_text('; '.join(['line 1; arc 1 10'] * 300))
    strips = markers.path_strips(many, max_points=100)
    assert 2 <= sum(len(s.points) for s in strips) <= 100
    assert [s.id for s in strips] == list(range(len(strips)))
    assert sum(len(s.points) for s in markers.path_strips(many)) <= MARKER_MAX_POINTS


# --- the throttle and the relocation watch ---------------------------------------------------

def test_the_throttle_lets_one_message_of_a_kind_through_per_period() -> None:
    now = [0.0]
    throttle = Throttle(1.0, clock=lambda: now[0])
    assert throttle.ready('a') and not throttle.ready('a') and throttle.ready('b')
    now[0] = 0.99
    assert not throttle.ready('a')
    now[0] = 1.0
    assert throttle.ready('a')
    assert throttle.ready('c', 10.0)
    now[0] = 10.5
    assert throttle.ready('a') and not throttle.ready('c', 10.0)
    now[0] = 11.0
    assert throttle.ready('c', 10.0)


def test_the_relocation_watch_says_why() -> None:
    watch = RelocationWatch()
    assert watch.due(0.0, None, 0.0, 0.0, 1.0) is None          # nothing to compare with
    assert watch.due(0.1, 0.0, 0.5, 0.0, 1.0) is None
    assert watch.due(0.2, 0.1, 2.0, 0.0, 1.0) == (
        'the robot moved 1.500 m between two steps (more than relocate_distance 1.0 m)')
    assert watch.due(0.1, 0.2, 2.0, 0.0, 1.0) == 'time went back from 0.200000 s to 0.100000 s'
    watch.pending = 'mode path_following -> trajectory_tracking'
    assert watch.due(0.3, 0.2, 2.0, 0.0, 1.0) == watch.pending
    watch.anchor(5.0, 5.0)
    assert watch.pending is None and watch.due(0.4, 0.3, 5.0, 5.5, 1.0) is None
