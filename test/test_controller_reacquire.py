"""The core controller when the world changes under it: a mode switch while moving, the robot
moved (reset, initial pose, a restarted simulator), time going backwards; and the speed bound
of trajectory tracking. Core controller on the core plant, no ROS."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pytest

from dpf_control.core.law.controller import Controller, ControllerConfig
from dpf_control.core.loop import closed_loop
from dpf_control.core.paths.geometry import Arc, Line
from dpf_control.core.paths.path import GeometricPath
from dpf_sim.integrate import Plant
from dpf_sim.model import base_pose, forward_speed, state_from_pose, yaw_rate
from dpf_sim.params import RobotParams

P = RobotParams()
PERIOD = 0.01
LINE = GeometricPath([Line((0.0, 0.0), (300.0, 0.0))])
# out 30 m east, a left U-turn of radius 5, back 30 m west at y = 10
U_TURN = GeometricPath([Line((0.0, 0.0), (30.0, 0.0)),
                        Arc((30.0, 5.0), 5.0, -math.pi / 2, math.pi),
                        Line((30.0, 10.0), (0.0, 10.0))])


@dataclass
class Loop:
    """The core controller driving the core plant, step by step, with the robot movable."""

    path: GeometricPath
    config: ControllerConfig = field(default_factory=lambda: ControllerConfig(stop_at_end=False))
    pose: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        self.plant = Plant(P)
        self.ctl = Controller(self.config)
        self.x = state_from_pose(*self.pose, P)
        self.ctl.set_path(self.path, *self.pose)
        self.t = 0.0
        self.rows: list[tuple[float, ...]] = []

    def run(self, duration: float, speed: float = 1.0) -> np.ndarray:
        """Rows ``(t, x_l, y_l, v, |tau|max, x_ref, y_ref)`` of the next ``duration`` s."""
        start = len(self.rows)
        for _ in range(round(duration / PERIOD)):
            xo, yo, yaw = base_pose(self.x, P)
            v, w = forward_speed(self.x[5], self.x[6], P), yaw_rate(self.x[5], self.x[6], P)
            out = self.ctl.step(self.t, xo, yo, yaw, v, w, speed)
            e = P.d + self.ctl.config.L
            self.rows.append((self.t, xo + e * math.cos(yaw), yo + e * math.sin(yaw), v,
                              max(abs(out.tau_r), abs(out.tau_l)), out.x_ref, out.y_ref))
            self.x = self.plant.step(self.x, (out.tau_r, out.tau_l), PERIOD, 2)
            self.t += PERIOD
        return np.array(self.rows[start:])

    def move_to(self, x: float, y: float, yaw: float) -> None:
        """What ``~/reset`` or ``/initialpose`` does: the robot put there at rest."""
        self.x = state_from_pose(x, y, yaw, P)


def progress(path: GeometricPath, x: float, y: float) -> float:
    index, proj = path.closest(x, y)
    return path.global_s(index, proj)


# --- mode switch -------------------------------------------------------------------------------

@pytest.mark.parametrize('speed', [1.0, 4.0])
def test_switching_to_tracking_while_moving_starts_the_reference_at_the_robot(speed) -> None:
    loop = Loop(LINE)
    before = loop.run(15.0, speed)
    s_robot = progress(LINE, before[-1, 1], before[-1, 2])
    assert s_robot > 10.0
    loop.ctl.configure(loop.config.with_values(mode='trajectory_tracking'))
    after = loop.run(10.0, speed)
    # the reference starts where the robot is, not at the path's start ...
    assert abs(after[0, 5] - before[-1, 1]) < 0.1 and abs(after[0, 6]) < 1e-9
    # ... so the robot carries on forwards at the desired speed, within the limits
    assert np.all(after[:, 3] > 0.9 * speed) and np.max(after[:, 3]) < 1.05 * speed
    assert np.max(after[:, 4]) < loop.config.torque_limit
    assert np.max(np.abs(after[:, 2])) < 0.02
    assert np.all(np.diff(after[:, 1]) > 0.0)
    # and back: path following picks up the segment where the robot is
    loop.ctl.configure(loop.config.with_values(mode='path_following'))
    back = loop.run(5.0, speed)
    assert np.all(back[:, 3] > 0.9 * speed) and np.max(np.abs(back[:, 2])) < 0.02


@pytest.mark.parametrize(('speed', 'start'), [(6.0, (0.0, 5.0, 0.0)), (5.0, (-5.0, 0.0, 0.0)),
                                              (6.0, (3.0, -4.0, math.pi))])
def test_tracking_never_drives_faster_than_max_speed(speed, start) -> None:
    """Catching up a reference far ahead asks for more than ``max_speed``: refused."""
    cfg = ControllerConfig(mode='trajectory_tracking', stop_at_end=False)
    trace = closed_loop.run(LINE, cfg, initial_pose=start, desired_speed=speed,
                            duration=25.0, period=PERIOD, substeps=2)
    assert np.max(np.abs(trace.v)) <= cfg.max_speed * 1.01
    assert np.max(np.abs(trace.tau)) <= cfg.torque_limit + 1e-9
    assert trace.v[-1] == pytest.approx(speed, abs=0.05)   # and still tracks
    assert abs(trace.y[-1]) < 0.05


# --- relocation --------------------------------------------------------------------------------

def test_a_robot_moved_across_re_acquires_the_path_where_it_is() -> None:
    """Reset from the way back of a U-turn to the way out: follow the way out, not the old
    segment 10 m across."""
    loop = Loop(U_TURN)
    loop.run(65.0)
    assert loop.ctl.segment == 2
    loop.move_to(5.0, 0.3, 0.0)
    after = loop.run(10.0)
    assert loop.ctl.relocations == 1 and loop.ctl.segment == 0
    assert np.max(np.abs(after[:, 2])) < 0.35          # stays on y = 0 ...
    assert after[-1, 1] > 12.0                          # ... going east, at speed
    assert after[-1, 3] == pytest.approx(1.0, abs=0.05)


def test_small_moves_do_not_relocate_but_time_going_back_does() -> None:
    """Within ``relocate_distance`` (a narrow U-turn: the way back 0.8 m off the way out) only
    a stamp going backwards (a restarted simulator) tells that the robot is somewhere else."""
    narrow = GeometricPath([Line((0.0, 0.0), (30.0, 0.0)),
                            Arc((30.0, 0.4), 0.4, -math.pi / 2, math.pi),
                            Line((30.0, 0.8), (0.0, 0.8))])
    ctl = Controller(ControllerConfig(stop_at_end=False))
    ctl.set_path(narrow, 15.0 + P.d, 0.8, math.pi)        # on the way back, heading west
    for k in range(10):
        ctl.step(50.0 + k * PERIOD, 15.0 + P.d - k * 0.01, 0.8, math.pi, 1.0, 0.0, 1.0)
    assert ctl.segment == 2
    ctl.step(50.1, 15.0, 0.1, 0.0, 0.0, 0.0, 1.0)       # moved 0.7 m (< 1 m): no relocation
    assert ctl.segment == 2 and ctl.relocations == 0
    ctl.step(0.0, 15.0, 0.1, 0.0, 0.0, 0.0, 1.0)        # time went back: relocate
    assert ctl.segment == 0 and ctl.relocations == 1
    ctl.configure(ctl.config.with_values(relocate_distance=0.5))
    ctl.step(0.01, 15.0, 0.8, math.pi, 0.0, 0.0, 1.0)   # 0.7 m > 0.5 m
    assert ctl.segment == 2 and ctl.relocations == 2


def test_tracking_reference_restarts_where_the_robot_was_put() -> None:
    cfg = ControllerConfig(mode='trajectory_tracking', stop_at_end=False)
    loop = Loop(LINE, cfg)
    loop.run(20.0)
    loop.move_to(5.0, 0.0, 0.0)
    after = loop.run(5.0)
    assert abs(after[0, 5] - (5.0 + P.d)) < 0.05        # not the old reference 20 m ahead
    assert np.max(after[:, 3]) < 1.2                  # it starts from rest: a small overshoot


def test_relocate_distance_is_validated() -> None:
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match='relocate_distance'):
            ControllerConfig(relocate_distance=bad)


@pytest.mark.parametrize('mode', ['regulated_pure_pursuit', 'stanley'])
def test_velocity_peers_re_acquire_after_a_move(mode: str) -> None:
    """The peers too: moved back to the start after the U-turn, they follow the first line
    again instead of heading for the segment they were on."""
    from dpf_control.core.modes import make_controller

    loop = Loop(U_TURN, ControllerConfig(mode=mode, stop_at_end=False))
    loop.ctl = make_controller(loop.config)
    loop.ctl.set_path(U_TURN, *loop.pose)
    loop.run(45.0, speed=1.5)
    assert loop.ctl.segment == 2
    loop.move_to(2.0, 0.0, 0.0)
    rows = loop.run(10.0, speed=1.5)
    assert loop.ctl.relocations == 1 and 'moved' in loop.ctl.relocation_reason
    assert loop.ctl.segment == 0
    assert np.abs(rows[:, 2]).max() < 0.5       # stays on the first line (y = 0)
    assert rows[-1, 1] > 8.0                    # and goes on along it
