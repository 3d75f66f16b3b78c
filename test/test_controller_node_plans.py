"""The speed plan is made in the path worker, never on the thread that answers odometry.

A new path and a run-time change of what the plan depends on (``torque_limit``) are planned
off the executor's thread; odometry keeps being answered on the plan in use meanwhile, and the
new plan is swapped in when it is ready. The planning here is held at a gate, so the tests do
not depend on how long a plan takes: the lockstep simulator must go on stepping (every state
answered) while the plan waits at the gate.
"""

from __future__ import annotations

import threading

import pytest
from rclpy.parameter import Parameter
from test_controller_node import MIXED, Probe, path_msg, start_pair

from dpf_control.core.law import controller as law_controller
from dpf_control.core.paths.path import to_poses
from dpf_control.core.paths.pathspec import parse_spec_text
from dpf_control.ros.rosutil import spin_until

pytestmark = pytest.mark.ros

WAIT = 30.0
"""Wall seconds a condition may take (a loaded machine is slow)."""
GATE_TIMEOUT = 5.0
"""Wall seconds the gated planner waits at most (only when planning blocks the test itself)."""
STEPS_WHILE_PLANNING = 100
"""States the lockstep simulator must advance while a plan waits at the gate."""
OTHER = parse_spec_text('start 0 0 0; line 6; arc 2 90; line 5')


class GatedPlanner:
    """``plan_speed`` recorded (the thread of each call) and, while armed, held at a gate."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.plan_speed = law_controller.plan_speed
        self.threads: list[int] = []
        self.armed = False
        self.waiting = threading.Event()     # a call waits at the gate
        self.gate = threading.Event()
        self.returned = 0
        self.returned_before = 0
        monkeypatch.setattr(law_controller, 'plan_speed', self)

    def __call__(self, *args, **kwargs):
        self.threads.append(threading.get_ident())
        if self.armed:
            self.waiting.set()
            self.gate.wait(GATE_TIMEOUT)
        try:
            return self.plan_speed(*args, **kwargs)
        finally:
            self.returned += 1

    def arm(self) -> None:
        self.armed = True
        self.returned_before = self.returned
        self.waiting.clear()
        self.gate.clear()

    def release(self) -> None:
        self.armed = False
        self.gate.set()


def _running(ros_context, executor, monkeypatch):
    planner = GatedPlanner(monkeypatch)
    sim, ctl = start_pair(ros_context, executor, (-0.5, 0.2, 0.0))
    probe = Probe(ros_context, executor)
    probe.path_pub.publish(path_msg(to_poses(MIXED)))
    assert spin_until(executor, lambda: ctl.controller.path is not None
                      and sim.step_count > 20, WAIT)
    return planner, sim, ctl, probe


def _steps_while_planning(executor, planner: GatedPlanner, sim) -> None:
    """The planner is waiting at its gate; the simulator advances ``STEPS_WHILE_PLANNING``
    states meanwhile (each answered: in lockstep an unanswered state stops the simulation)."""
    assert spin_until(executor, planner.waiting.is_set, WAIT), 'no plan was asked for'
    start = sim.step_count
    assert spin_until(executor, lambda: sim.step_count >= start + STEPS_WHILE_PLANNING, WAIT)
    assert planner.returned == planner.returned_before, (
        'the plan was finished before the states were answered: planned on the thread that '
        'answers odometry')


def test_a_new_path_is_planned_in_the_worker(ros_context, executor, monkeypatch) -> None:
    planner, sim, ctl, probe = _running(ros_context, executor, monkeypatch)
    kept = ctl.controller.path
    planner.arm()
    probe.path_pub.publish(path_msg(to_poses(OTHER)))
    _steps_while_planning(executor, planner, sim)
    assert ctl.controller.path is kept            # answered on the path (and plan) in use
    planner.release()
    assert spin_until(executor, lambda: len(ctl.controller.path) == len(OTHER), WAIT)
    assert ctl.controller.speed_plan is not None
    steps = sim.step_count
    assert spin_until(executor, lambda: sim.step_count > steps + 10, WAIT)
    main = threading.get_ident()
    assert planner.threads and main not in planner.threads


def test_a_parameter_change_is_planned_in_the_worker(ros_context, executor,
                                                     monkeypatch) -> None:
    planner, sim, ctl, _ = _running(ros_context, executor, monkeypatch)
    old_plan = ctl.controller.speed_plan
    assert old_plan is not None
    planner.arm()
    result = ctl.set_parameters([Parameter('torque_limit', value=150.0)])
    assert result[0].successful
    _steps_while_planning(executor, planner, sim)
    assert ctl.controller.speed_plan is old_plan   # the plan in use until the new one is ready
    assert ctl.controller.config.torque_limit == 150.0
    planner.release()
    assert spin_until(executor, lambda: ctl.controller.speed_plan is not old_plan, WAIT)
    config = ctl.controller.config
    assert ctl.controller.speed_plan == planner.plan_speed(
        ctl.controller.path, config.torque_model(), config.speed_plan_resolution)
    main = threading.get_ident()
    assert planner.threads and main not in planner.threads
