"""dpf_sim.engine: the native engine is the plant, its delay and its guard, behind one protocol."""

from __future__ import annotations

import math

import pytest

from dpf_sim import model
from dpf_sim.engine import Engine, NativeEngine, is_finite_observation
from dpf_sim.integrate import Plant
from dpf_sim.params import CommandDelay, PlantOptions, RobotParams

P = RobotParams()


def test_native_engine_steps_the_plant_bit_for_bit() -> None:
    options = PlantOptions(torque_limit=8.0, wheel_friction=0.3, command_delay=2)
    engine: Engine = NativeEngine(P, options, substeps=3)
    engine.reset(1.0, -2.0, 0.4, speed=0.5)
    plant, delay = Plant(P, options), CommandDelay(2)
    x = model.state_from_pose(1.0, -2.0, 0.4, P, speed=0.5)
    for k in range(50):
        tau = (10.0 * math.sin(0.1 * k), -3.0 + 0.2 * k)
        applied = plant.saturate(*delay.push(tau))
        x = plant.step(x, applied, 0.01, 3)
        assert engine.step(*tau, 0.01)
        obs = engine.observe()
        assert obs.effort == applied
    x_o, y_o, yaw = model.base_pose(x, P)
    assert (obs.x, obs.y, obs.yaw) == (x_o, y_o, yaw)
    assert obs.wheel_velocity == (x[5], x[6]) and obs.wheel_position == (x[3], x[4])
    assert obs.v == model.forward_speed(x[5], x[6], P) and obs.v_lat == 0.0
    assert obs.w == model.yaw_rate(x[5], x[6], P)


def test_reset_forgets_the_commands_in_flight() -> None:
    engine = NativeEngine(P, PlantOptions(command_delay=1))
    engine.step(5.0, 5.0, 0.01)
    engine.reset(0.0, 0.0, 0.0)
    engine.step(0.0, 0.0, 0.01)            # the 5 N m in flight would be applied now
    obs = engine.observe()
    assert obs.effort == (0.0, 0.0) and obs.v == 0.0


def test_a_step_that_diverges_puts_the_robot_at_rest_at_its_last_pose() -> None:
    engine = NativeEngine(P)
    engine.reset(3.0, 4.0, 1.0, speed=1.0)
    before = engine.observe()
    assert not engine.step(1e300, -1e300, 0.01)
    after = engine.observe()
    assert is_finite_observation(after)
    assert (after.x, after.y, after.yaw) == pytest.approx((before.x, before.y, before.yaw))
    assert after.v == after.w == 0.0


def test_options_change_the_delay_and_keep_the_state() -> None:
    engine = NativeEngine(P)
    engine.reset(0.0, 0.0, 0.0, speed=1.0)
    engine.set_options(PlantOptions(command_delay=3))
    assert engine.delay.steps == 3 and engine.observe().v == pytest.approx(1.0)
    with pytest.raises(ValueError, match='substeps'):
        NativeEngine(P, substeps=0)
