"""The closed loops on a floor that lets the wheels slip: the controller measures the chassis
(odometry) as a simulator does, while the wheels spin; without slip nothing changes."""

from __future__ import annotations

import math

import numpy as np

from dpf_control.core.law.controller import ControllerConfig
from dpf_control.core.loop import closed_loop
from dpf_control.core.loop.batch import run_batch
from dpf_control.core.paths.geometry import Arc, Line
from dpf_control.core.paths.path import GeometricPath
from dpf_sim import model
from dpf_sim.contact import contact_loads
from dpf_sim.params import PlantOptions, RobotParams

P = RobotParams()
LINE = GeometricPath([Line((0.0, 0.0), (30.0, 0.0))])
MIXED = GeometricPath([Line((0.0, 0.0), (5.0, 0.0)),
                       Arc((5.0, 3.0), 3.0, -math.pi / 2, math.pi / 2),
                       Line((8.0, 3.0), (8.0, 7.0))])
SLIPPERY = PlantOptions(slip=True, mu=0.3, torque_limit=20.0)


def test_on_a_slippery_floor_the_wheels_spin_and_the_chassis_lags() -> None:
    """mu 0.3, 20 N m motors, the default controller from rest asked for 3 m/s: it commands
    more torque than the tyres carry, so the wheels spin up while the chassis gains speed at
    the traction limit ``mu N_axle / m`` (2.12 m/s^2) only; the controller is fed the chassis
    speed (odometry), not the wheels'."""
    slipping = closed_loop.run(LINE, ControllerConfig(), plant_options=SLIPPERY,
                               desired_speed=3.0, duration=2.0)
    gripping = closed_loop.run(LINE, ControllerConfig(),
                               plant_options=PlantOptions(torque_limit=20.0),
                               desired_speed=3.0, duration=2.0)
    states = slipping.states
    assert states.shape == (201, 10)
    chassis = np.array([model.chassis_twist(s, P) for s in states])
    assert np.array_equal(slipping.v, chassis[:, 0]) and np.array_equal(slipping.w, chassis[:, 2])
    rim = 0.5 * P.r * (states[:, 5] + states[:, 6])         # the wheels' own speed
    limit = 0.3 * contact_loads(P).axle / P.m
    early = slipping.t <= 0.5
    assert np.allclose(slipping.v[early], limit * slipping.t[early], rtol=1e-9, atol=1e-12)
    assert rim[50] > 10.0 * slipping.v[50]
    assert (states[1:51, 7] < 0.0).all() and (states[1:51, 8] < 0.0).all()   # spinning
    assert np.max(np.abs(slipping.tau[:51])) > 20.0          # asked beyond what the tyres carry
    assert gripping.v[50] > 1.1 * slipping.v[50]


def test_batch_loop_equals_the_scalar_loop_with_slip() -> None:
    """run_batch and run on the slippery floor (wheels spinning, a lateral slide in the arc):
    the same run to 1e-9 relative."""
    poses = [(0.0, 0.3, 0.0), (0.0, -0.2, 0.1)]
    options = [SLIPPERY, PlantOptions(slip=True, mu=0.25, torque_limit=15.0)]
    result = run_batch(MIXED, ControllerConfig(), initial_poses=poses, plant_options=options,
                       desired_speeds=2.0, duration=6.0, record=[0, 1])
    for i, (pose, opt) in enumerate(zip(poses, options, strict=True)):
        trace = closed_loop.run(MIXED, ControllerConfig(), plant_options=opt,
                                initial_pose=pose, desired_speed=2.0, duration=6.0)
        ours = result.histories[i].states
        assert np.any(trace.states[:, 7:] != 0.0)
        assert np.all(np.abs(ours - trace.states) <= 1e-9 * np.maximum(1.0,
                                                                        np.abs(trace.states)))
        assert np.allclose(result.histories[i].v, trace.v, rtol=1e-9, atol=1e-9)
    assert result.final_state.shape == (2, 10)


def test_with_a_large_mu_the_loops_run_as_without_slip() -> None:
    """Slip on with mu 1e6 (every substep rolls) against slip off, with motor limits that
    bind: the same runs to 1e-9 m, the slips zero throughout."""
    base = PlantOptions(torque_limit=8.0, wheel_friction=0.1)
    grip = PlantOptions(torque_limit=8.0, wheel_friction=0.1, slip=True, mu=1e6)
    off = closed_loop.run(MIXED, ControllerConfig(), plant_options=base,
                          initial_pose=(0.0, 0.5, 0.2), desired_speed=2.0, duration=8.0)
    on = closed_loop.run(MIXED, ControllerConfig(), plant_options=grip,
                         initial_pose=(0.0, 0.5, 0.2), desired_speed=2.0, duration=8.0)
    assert np.abs(on.states[:, :7] - off.states).max() <= 1e-9
    assert not on.states[:, 7:].any()
    assert np.abs(on.x - off.x).max() <= 1e-9 and np.abs(on.y - off.y).max() <= 1e-9
    batch = run_batch(MIXED, ControllerConfig(), initial_poses=[(0.0, 0.5, 0.2)] * 2,
                      plant_options=[grip, base], desired_speeds=2.0, duration=8.0,
                      record=[0, 1])
    assert batch.final_state.shape == (2, 10)
    for i in (0, 1):
        assert np.abs(batch.histories[i].states[:, :7] - off.states).max() <= 1e-9
        assert np.abs(batch.histories[i].x - off.x).max() <= 1e-9


def test_slip_switched_on_and_off_during_a_run() -> None:
    """A plant change that turns slip on starts the robot rolling; one that turns it off
    lets it roll on at its wheel rates."""
    changes = [(0.1, SLIPPERY), (0.4, PlantOptions(torque_limit=20.0))]
    trace = closed_loop.run(LINE, ControllerConfig(), plant_options=PlantOptions(),
                            desired_speed=3.0, duration=1.0, plant_changes=changes)
    assert trace.states.shape == (101, 10)
    assert not trace.states[:11, 7:].any() and not trace.states[41:, 7:].any()
    assert trace.states[11:41, 7].min() < 0.0
    batch = run_batch(LINE, ControllerConfig(), initial_poses=[(0.0, 0.0, 0.0)],
                      desired_speeds=3.0, duration=1.0, plant_changes=changes, record=[0])
    assert np.allclose(batch.histories[0].states, trace.states, rtol=1e-9, atol=1e-9)
