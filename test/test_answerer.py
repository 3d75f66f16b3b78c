"""The controller node's pure half: the odometry answer protocol and the path/plan workers.

No ROS: the answerer gets the numbers a message carries, the preparation runs its own threads.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import replace

import pytest

from dpf_control.core.law import controller as law_controller
from dpf_control.core.law.controller import ControllerConfig, prepare_plan
from dpf_control.core.law.regime import Regime
from dpf_control.core.modes import make_controller
from dpf_control.core.nodes.answerer import RESUME_REASON, Counts, Kind, OdometryAnswerer
from dpf_control.core.nodes.path_intake import PathIntake, PreparedPath
from dpf_control.core.nodes.preparation import Preparation
from dpf_control.core.paths.path import to_poses
from dpf_control.core.paths.pathspec import parse_spec_text
from dpf_control.core.peers.stanley import Stanley

PATH = parse_spec_text('start 0 0 0; line 5; arc 2 90; line 3')
OTHER = parse_spec_text('start 0 0 0; line 8')
CONFIG = ControllerConfig()


def answerer(config: ControllerConfig = CONFIG, path=PATH) -> OdometryAnswerer:
    a = OdometryAnswerer(make_controller(config))
    if path is not None:
        a.offer_path(path, prepare_plan(path, config))
    return a


def odom(a: OdometryAnswerer, k: int, x: float = 0.0, y: float = 0.1, yaw: float = 0.0,
         v: float = 0.5, sec: int | None = None):
    """The answer to state ``k`` (stamp ``k`` cs unless ``sec``), the message's fields as its
    identity."""
    stamp = (k // 100, k % 100 * 10_000_000) if sec is None else (sec, 0)
    return a.answer(*stamp, x, y, yaw, v, 0.0, 1.0, (stamp, x, y, yaw, v))


def test_a_path_is_swapped_in_at_the_next_odometry_and_each_state_gets_one_step() -> None:
    a = answerer(path=None)
    none = odom(a, 1)
    assert none.kind is Kind.NONE and none.new_state          # no path: no answer
    a.offer_path(PATH, prepare_plan(PATH, CONFIG))
    assert a.has_path and a.controller.path is None
    first = odom(a, 2)
    assert first.kind is Kind.STEP and a.controller.path is PATH and a.pending is None
    assert first.output.regime is Regime.FOLLOW and (first.tau_r, first.tau_l) != (0.0, 0.0)
    assert a.controller.speed_plan is not None
    odom(a, 3, x=0.005)
    assert a.counts.steps == 2


def test_a_resent_state_gets_the_same_torques_without_a_step() -> None:
    a = answerer()
    step = odom(a, 1)
    again = odom(a, 1)
    assert again.kind is Kind.REPEAT and not again.new_state
    assert (again.tau_r, again.tau_l) == (step.tau_r, step.tau_l) and again.output is None
    assert a.counts.steps == 1 and a.counts.repeated_stamps == 0


def test_a_stuck_clock_is_answered_with_a_step_each_time_and_counted() -> None:
    a = answerer()
    odom(a, 1)
    moved = odom(a, 1, x=0.01)            # the same stamp, another state
    assert moved.kind is Kind.STEP and moved.repeated_stamp and not moved.new_state
    assert a.counts.repeated_stamps == 1 and a.counts.steps == 2


@pytest.mark.parametrize('bad', [{'x': math.nan}, {'v': math.inf}, {'yaw': math.nan}])
def test_nan_or_inf_gets_zero_torque_and_no_step(bad) -> None:
    a = answerer()
    odom(a, 1)
    refused = odom(a, 2, **bad)
    assert refused.kind is Kind.ZERO and (refused.tau_r, refused.tau_l) == (0.0, 0.0)
    assert a.counts.invalid_odometry == 1 and a.counts.steps == 1
    assert odom(a, 2).kind is Kind.STEP          # that stamp again, good: a new state


def test_a_path_is_not_swapped_in_on_a_state_with_nan() -> None:
    a = answerer()
    odom(a, 1)
    a.offer_path(OTHER, prepare_plan(OTHER, CONFIG))
    assert odom(a, 2, x=math.nan).kind is Kind.ZERO
    assert a.controller.path is PATH and a.pending is not None
    assert odom(a, 3).kind is Kind.STEP and a.controller.path is OTHER


def test_after_an_inactive_spell_the_path_is_taken_up_where_the_robot_is() -> None:
    a = answerer()
    odom(a, 1)
    a.resume = True
    a.forget_state()
    out = odom(a, 500, x=6.0, y=1.0, yaw=math.pi / 2)
    assert out.kind is Kind.STEP and a.controller.relocations == 1
    assert out.notes == (f'path re-acquired where the robot is: {RESUME_REASON}',)
    assert a.controller.segment == 1 and not a.resume


def test_a_relocation_is_noted() -> None:
    a = answerer()
    odom(a, 1)
    out = odom(a, 2, x=6.0, y=1.0, yaw=math.pi / 2)     # moved 6 m between two states
    assert a.controller.relocations == 1 and 'moved 6.' in out.notes[0]


def test_a_parameter_change_keeps_the_plan_until_the_new_one_is_offered() -> None:
    a = answerer()
    odom(a, 1)
    old = a.controller.speed_plan
    weaker = replace(CONFIG, torque_limit=20.0)
    a.reconfigure(weaker)
    assert a.controller.config is weaker and a.controller.speed_plan is old
    need = a.plan_request()
    assert need == (PATH, weaker)
    assert a.plan_request() is None                        # asked once
    odom(a, 2)
    assert a.controller.speed_plan is old                  # answered on the old plan
    assert a.offer_plan(prepare_plan(*need))
    assert a.controller.speed_plan is not old and not a.controller.plan_stale
    assert a.plan_needed() is None


def test_a_plan_for_other_settings_is_not_taken() -> None:
    a = answerer()
    odom(a, 1)
    stale = prepare_plan(PATH, replace(CONFIG, torque_limit=50.0))
    assert not a.offer_plan(stale)
    assert a.controller.speed_plan.binds is False          # the 200 N m plan still


def test_a_path_waits_for_the_plan_of_the_settings_in_use() -> None:
    a = answerer()
    odom(a, 1)
    a.offer_path(OTHER, prepare_plan(OTHER, CONFIG))
    weaker = replace(CONFIG, torque_limit=20.0)
    a.reconfigure(weaker)                                  # the path's plan is stale now
    assert odom(a, 2).kind is Kind.STEP and a.controller.path is PATH
    assert a.plan_request() == (OTHER, weaker)
    a.offer_plan(prepare_plan(OTHER, weaker))
    odom(a, 3)
    assert a.controller.path is OTHER and not a.controller.plan_stale


def test_a_failed_plan_drops_the_pending_path() -> None:
    a = answerer()
    odom(a, 1)
    a.offer_path(OTHER, None)
    assert a.plan_request() == (OTHER, CONFIG)
    assert a.plan_failed(OTHER) and a.pending is None
    assert not a.plan_failed(PATH)                         # the path in use: kept


def test_a_mode_of_another_class_takes_the_path_over_at_the_next_odometry() -> None:
    a = answerer()
    odom(a, 1)
    a.reconfigure(replace(CONFIG, mode='stanley'))
    assert isinstance(a.successor, Stanley) and a.successor.path is None
    assert a.plan_needed() is None                         # Stanley plans nothing
    out = odom(a, 2)
    assert isinstance(a.controller, Stanley) and a.successor is None
    assert a.controller.path is PATH and out.output.regime is Regime.STANLEY
    a.reconfigure(CONFIG)                                  # back: a plan is needed first,
    assert odom(a, 3).output.regime is Regime.STANLEY      # Stanley answers meanwhile
    a.offer_plan(prepare_plan(*a.plan_request()))
    out = odom(a, 4)
    assert out.output.regime is Regime.FOLLOW and a.controller.speed_plan is not None
    a.reconfigure(replace(CONFIG, mode='regulated_pure_pursuit'))
    a.reconfigure(replace(CONFIG, mode='trajectory_tracking'))   # changed the mind: same class
    assert a.successor is None and a.pending is None
    assert odom(a, 5).output.regime is Regime.TRACKING


def test_answering_never_plans(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every plan is made before it is offered: answering (swaps, changes) makes none."""
    a = answerer()
    fresh = prepare_plan(OTHER, replace(CONFIG, torque_limit=30.0))

    def planning(*args):
        raise AssertionError('planned while answering odometry')

    monkeypatch.setattr(law_controller, 'plan_speed', planning)
    odom(a, 1)
    a.offer_path(OTHER, None)
    a.reconfigure(replace(CONFIG, torque_limit=30.0))
    for k in range(2, 5):
        assert odom(a, k).kind is Kind.STEP and a.controller.path is PATH
    a.offer_plan(fresh)
    odom(a, 5)
    assert a.controller.path is OTHER and a.controller.speed_plan is fresh.plan


def test_counts_are_shared_with_the_node() -> None:
    counts = Counts()
    a = OdometryAnswerer(make_controller(CONFIG), counts)
    a.offer_path(PATH, prepare_plan(PATH, CONFIG))
    odom(a, 1)
    assert counts.steps == 1


# --- the workers ---------------------------------------------------------------------------

def _wait(predicate, timeout: float = 30.0) -> bool:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def test_the_preparation_prepares_paths_and_plans_in_its_threads() -> None:
    intake, threads = PathIntake(), []

    def prepare(poses):
        threads.append(threading.get_ident())
        prepared = intake.prepare('odom', {}, poses, frame='odom', fit_tolerance=0.01,
                                  config=CONFIG)
        return None if prepared is None else (prepared, 'drawn')

    prep = Preparation(prepare, lambda poses: str(len(poses)))
    a = OdometryAnswerer(make_controller(CONFIG))
    try:
        sparse = [(x, y, 0.0, 0.0, 0.0, math.sin(h / 2), math.cos(h / 2))
                  for x, y, h in to_poses(PATH)]
        prep.submit(sparse)
        taken = []
        assert _wait(lambda: taken.append(prep.take(a)) or taken[-1].path is not None)
        assert isinstance(taken[-1].path, PreparedPath) and taken[-1].drawing == 'drawn'
        assert a.pending is not None and math.isclose(a.pending.path.length, PATH.length)
        odom(a, 1)
        assert a.controller.path is taken[-1].path.path
        a.reconfigure(replace(CONFIG, torque_limit=20.0))
        prep.request(a)
        assert _wait(lambda: (prep.take(a), not a.controller.plan_stale)[1])
        prep.submit([(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)])        # one pose: refused
        assert _wait(lambda: (t := prep.take(a)).refused == 1 and taken.append(t) is None)
        assert taken[-1].errors[0].startswith('path refused (1 poses): ')
        assert taken[-1].errors[0].endswith('; keeping the previous path')
        assert threading.get_ident() not in threads
    finally:
        prep.stop()
