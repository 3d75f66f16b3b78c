"""Adaptation that never winds up (README "Traction, wind-up and the envelope"): the closed loop
with joint states (``closed_loop.run(engine='native')``) against the same loop with the
protections off (``protect=False``: the law as it runs on odometry alone), on the cases where
the world departs from the model: motors weaker than the controller believes, a relocation far
away and back, a payload at the extremes of its ranges. With the wheels gripping and nothing
short of its command the protections change nothing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dpf_control.core.law.controller import ControllerConfig
from dpf_control.core.law.robust import LawConfig
from dpf_control.core.loop import closed_loop
from dpf_control.core.paths.geometry import Arc, Line
from dpf_control.core.paths.path import GeometricPath
from dpf_sim.params import PlantOptions

MIXED = GeometricPath([Line((0.0, 0.0), (5.0, 0.0)),
                       Arc((5.0, 3.0), 3.0, -math.pi / 2, math.pi / 2),
                       Line((8.0, 3.0), (8.0, 7.0))])
LONG = GeometricPath([Line((0.0, 0.0), (40.0, 0.0)),
                      Arc((40.0, 5.0), 5.0, -math.pi / 2, math.pi / 2),
                      Line((45.0, 5.0), (45.0, 40.0))])
WEAK = PlantOptions(torque_limit=5.0, wheel_friction=2.0)
"""Motors of 5 N m and viscous friction 2 N m s/rad the controller (200 N m) knows nothing of."""


def _run(protect: bool, path: GeometricPath = MIXED, **kw):  # type: ignore[no-untyped-def]
    return closed_loop.run(path, ControllerConfig(protect=protect), engine='native', **kw)


def test_weak_motors_wind_up_without_the_protections_and_not_with_them() -> None:
    """2 m/s asked of 5 N m motors against friction 2 (about 0.37 m/s is all they make), then a
    reachable 0.3 m/s from 10 s on. Without the protections the law commands 200 N m, its
    observers and estimates wind up while the motors give 5 and the robot leaves the arc
    (3.6 m off at the end); with them (the applied torque of the joint states differs from
    the command: held, leaking to the model) it stays within 5 cm once 0.3 m/s is asked."""
    kw = dict(plant_options=WEAK, desired_speed=lambda t: 2.0 if t < 10.0 else 0.3,
              duration=30.0, initial_pose=(0.0, 0.2, 0.0))
    before = _run(False, **kw)
    after = _run(True, **kw)
    late = after.t >= 20.0
    assert np.abs(before.h1[late]).max() > 1.0          # the wind-up of the issue
    assert np.abs(before.tau).max() == pytest.approx(200.0)
    assert np.abs(after.h1[late]).max() < 0.05
    guard = after.protection
    assert guard is not None and any(g.held for g in guard[:1000])   # reported while short
    assert not guard[-1].held and guard[-1].guarded


def test_relocated_far_away_and_back_follows_again() -> None:
    """``/initialpose`` at x = 1e200 for 2 s (beyond the path limits: zero torque, the law
    restarted from the model), then back onto the path: within 5 cm 10 s later, no faster
    than asked."""
    back = 5.0
    trace = _run(True, LONG, desired_speed=1.0, duration=back + 12.0,
                 resets=[(3.0, (1e200, 0.0, 0.0)), (back, (3.0, 0.0, 0.0))])
    far = (trace.t >= 3.0) & (trace.t < back)
    assert not np.any(trace.tau[far])
    assert np.abs(trace.h1[trace.t >= back + 10.0]).max() < 0.05
    assert np.abs(trace.v[trace.t > back]).max() < 1.05


def test_payload_extremes_never_drive_beyond_max_speed() -> None:
    """A payload of 1e4 kg at x = 100 m (each value within its range) put on at 3 s and taken
    off at 8 s, 2 m/s asked: without the protections the adaptive law's estimates, grown for
    the load, drive the bare robot to 13 m/s; with the speed envelope it never exceeds
    ``max_speed`` (6 m/s)."""
    changes = [(3.0, PlantOptions(payload_mass=1e4, payload_x=100.0)), (8.0, PlantOptions())]
    before = _run(False, LONG, desired_speed=2.0, duration=20.0, plant_changes=changes)
    after = _run(True, LONG, desired_speed=2.0, duration=20.0, plant_changes=changes)
    max_speed = ControllerConfig().max_speed
    assert np.abs(before.v).max() > 2.0 * max_speed
    assert np.abs(after.v).max() <= max_speed
    assert abs(after.h1[-1]) < 0.05


GRIP_CASES = [
    (MIXED, (0.0, 0.0, 0.0), 1.0, PlantOptions()),
    (MIXED, (0.0, 0.5, 0.2), 2.0, PlantOptions()),
    (LONG, (0.0, 1.0, 0.0), 1.0, PlantOptions()),
    (MIXED, (0.0, 0.3, 0.0), 2.0, PlantOptions(torque_limit=20.0)),
    (MIXED, (0.0, 0.3, 0.0), 1.5, PlantOptions(wheel_friction=0.5, payload_mass=20.0)),
    (MIXED, (0.0, 0.0, 0.0), 2.0, PlantOptions(slip=True, mu=1.0, torque_limit=20.0)),
]


@pytest.mark.parametrize('law', ['adaptive_dob', 'paper'])
@pytest.mark.parametrize('case', range(len(GRIP_CASES)))
def test_on_a_gripping_floor_the_protections_change_nothing(law: str, case: int) -> None:
    """mu 1 (or exact rolling), torques within what the motors give: the loop with joint
    states runs as the loop on odometry alone, to 1 mm (here: bit for bit)."""
    path, pose, speed, options = GRIP_CASES[case]
    cfg = ControllerConfig(law=LawConfig(law=law))
    kw = dict(plant_options=options, desired_speed=speed, duration=12.0, initial_pose=pose)
    alone = closed_loop.run(path, cfg, **kw)
    guarded = closed_loop.run(path, cfg, engine='native', **kw)
    assert guarded.protection is not None and all(g.guarded for g in guarded.protection)
    assert np.hypot(alone.x - guarded.x, alone.y - guarded.y).max() <= 1e-3
    assert np.array_equal(alone.tau, guarded.tau)


def test_speed_envelope_stops_the_model_exactly_at_max_speed() -> None:
    """Going straight at 5.9 m/s with 50 N m on both wheels asked: the common torque is cut
    so that one period of the model ends at ``max_speed`` (6 m/s) exactly; a steering
    difference is kept; well below ``max_speed`` the torques pass unchanged."""
    from dpf_control.core.law.control_step import loop_constants
    from dpf_control.core.law.envelope import speed_envelope
    from dpf_control.core.law.ops import FLOAT_OPS
    from dpf_sim import model
    from dpf_sim.integrate import Plant

    cfg = ControllerConfig()
    k = loop_constants(lambda fn: fn(cfg))
    tau_r, tau_l = speed_envelope(k, FLOAT_OPS, 50.0, 50.0, 5.9, 0.0, 0.01)
    assert tau_r == tau_l < 50.0
    x = model.state_from_pose(0.0, 0.0, 0.0, cfg.model, speed=5.9)
    x = Plant(cfg.model).step(x, (tau_r, tau_l), 0.01)
    assert model.forward_speed(x[5], x[6], cfg.model) == pytest.approx(6.0, abs=1e-9)
    steer = speed_envelope(k, FLOAT_OPS, 52.0, 48.0, 5.9, 0.0, 0.01)
    assert steer[0] - steer[1] == pytest.approx(4.0)
    assert speed_envelope(k, FLOAT_OPS, 5.0, 3.0, 1.0, 0.5, 0.01) == (5.0, 3.0)


def test_runaway_only_after_converging_and_moving_away() -> None:
    from dpf_control.core.law.envelope import RunawayWatch

    watch = RunawayWatch(1.0)
    assert not watch.update(2.0, 1.0, 0.01)          # far but never converged
    for _ in range(101):
        assert not watch.update(0.01, 0.0, 0.01)     # 1 s within 5 cm: converged
    assert not watch.update(1.5, -0.5, 0.01)         # off, coming back
    assert watch.update(1.5, 0.5, 0.01) and watch.runaways == 1
    assert not watch.update(1.6, 0.5, 0.01)          # counted once; converge anew first
