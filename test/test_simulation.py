"""The simulator node's pure half without ROS: configuration, the engine it steps, lockstep
arbitration, realtime pacing and the held command."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from dpf_control.core.nodes.lockstep import LockstepArbiter
from dpf_control.core.nodes.pacing import MAX_CATCH_UP, HeldCommand, Pacer
from dpf_control.core.nodes.sim_config import (
    build_config,
    config_change,
    make_engine,
    odometry_covariance,
)
from dpf_control.core.nodes.sim_params import SIM_DEFAULTS, SPEC_TABLE
from dpf_control.core.nodes.simulation import Simulation
from dpf_sim import engines, model
from dpf_sim.engine import NativeEngine
from dpf_sim.integrate import Plant
from dpf_sim.noise import NoiseOptions
from dpf_sim.params import CommandDelay, PlantOptions

PERIOD_NS = 10_000_000


def config(**changes):
    values = dict(SIM_DEFAULTS)
    values.update(changes)
    return build_config(values)


# --- configuration and engine ---------------------------------------------------------------

def test_every_engine_choice_has_a_factory() -> None:
    assert SPEC_TABLE['engine'].choices == engines.ENGINES
    assert config().engine == 'native'
    with pytest.raises(ValueError, match="parameter engine must be one of \\['native', "):
        config(engine='bullet')


def test_the_engine_is_the_plant_at_the_initial_pose() -> None:
    cfg = config(**{'initial_pose': [1.0, -2.0, 0.5], 'initial_speed': 0.3,
                    'plant.torque_limit': 5.0, 'plant.command_delay': 1})
    engine = make_engine(cfg)
    assert isinstance(engine, NativeEngine) and engine.substeps == cfg.substeps
    x = model.state_from_pose(1.0, -2.0, 0.5, cfg.robot, speed=0.3)
    assert engine.state == x
    plant, delay = Plant(cfg.robot, cfg.plant), CommandDelay(1)
    for tau in ((9.0, -1.0), (2.0, 2.0), (0.0, 0.0)):
        assert engine.step(*tau, cfg.control_period)
        x = plant.step(x, plant.saturate(*delay.push(tau)), cfg.control_period, cfg.substeps)
        assert engine.state == x                                   # bit for bit
    assert engine.observe().effort == (2.0, 2.0)


def test_the_covariance_holds_the_noise_variances() -> None:
    pose, twist = odometry_covariance(NoiseOptions(position=0.1, yaw=0.02, linear=0.03,
                                                   angular=0.04))
    assert (pose[0], pose[7], pose[35]) == pytest.approx((0.01, 0.01, 4e-4))
    assert (twist[0], twist[35]) == pytest.approx((9e-4, 16e-4))
    assert sum(pose) == pytest.approx(0.02 + 4e-4) and sum(twist) == pytest.approx(25e-4)
    assert odometry_covariance(NoiseOptions()) == ([0.0] * 36, [0.0] * 36)


def test_what_a_change_asks_of_a_running_simulator() -> None:
    lockstep, realtime = config(), config(mode='realtime')
    assert config_change(lockstep, lockstep) == (False, False, None)
    assert config_change(lockstep, config(resend_period=0.5)) == (False, False, 0.5)
    assert config_change(realtime, config(mode='realtime', real_time_factor=4.0)) == (
        False, False, 0.0025)
    change = config_change(lockstep, config(**{'plant.payload_mass': 5.0, 'noise.yaw': 0.1}))
    assert change.plant and change.noise and change.timer_period is None


def test_stop_time_and_the_period_in_nanoseconds() -> None:
    cfg = config(stop_time=1.0)
    assert cfg.period_ns == PERIOD_NS
    assert not cfg.stopped(0.99 - 1e-9) and cfg.stopped(0.995) and not config().stopped(1e9)


# --- lockstep arbitration -------------------------------------------------------------------

def test_lockstep_applies_the_first_answer_to_the_current_state_only() -> None:
    arbiter = LockstepArbiter(lockstep=True)
    assert arbiter.rule(0, 'a', 0).apply
    late = arbiter.rule(0, 'a', 0)                       # a second answer: ignored
    assert not late.apply and late.ignored.startswith(
        'ignored a command for the state at t = 0.000000 s (answered already; waiting for')
    early = arbiter.rule(PERIOD_NS, 'a', 0)              # a state not published yet
    assert not early.apply and '(not sent yet;' in early.ignored
    assert arbiter.rule(PERIOD_NS, 'a', PERIOD_NS).apply   # published now: the first answer
    assert arbiter.ignored == 2 and arbiter.conflicts == 0


def test_two_senders_answering_one_state_are_two_controllers() -> None:
    for lockstep, applied in ((True, False), (False, True)):
        arbiter = LockstepArbiter(lockstep)
        assert arbiter.rule(0, 'a', 0).apply
        second = arbiter.rule(0, 'b', 0)
        assert second.apply is applied and arbiter.conflicts == 1
        assert second.conflict.startswith('two controllers answer the same states (a and b,')
        held = 'only the first answer to each state is applied' if lockstep else \
            'the latest command is held'
        assert held in second.conflict
        assert not arbiter.rule(0, None, 0).conflict      # unnamed: no conflict to tell


def test_the_arbiter_remembers_a_bounded_number_of_states() -> None:
    arbiter = LockstepArbiter(lockstep=True, kept=3)
    for k in range(5):
        arbiter.rule(k * PERIOD_NS, 'a', k * PERIOD_NS)
    assert not arbiter.rule(0, 'b', 4 * PERIOD_NS).conflict     # forgotten: no conflict
    assert arbiter.rule(4 * PERIOD_NS, 'b', 4 * PERIOD_NS).conflict


# --- realtime pacing ------------------------------------------------------------------------

def test_the_pacer_runs_the_steps_due_and_drops_them_when_far_behind() -> None:
    pacer = Pacer()
    assert pacer.due(100.0, 0, 0.01, 1.0) == (1, 0)         # the first tick: one step due
    assert pacer.due(100.0, 1, 0.01, 1.0) == (0, 0)
    assert pacer.due(100.055, 1, 0.01, 1.0) == (5, 0)       # 6.5 periods since the anchor
    assert pacer.due(100.055, 1, 0.01, 2.0) == (12, 0)      # twice as fast
    behind = pacer.due(101.0, 6, 0.01, 1.0)
    assert behind.steps == 1 and behind.dropped == 101 - 6 - 1 + 1 > MAX_CATCH_UP
    assert pacer.anchor == (101.0, 7)
    pacer.restart()
    assert pacer.due(200.0, 50, 0.01, 1.0) == (1, 0)


def test_a_command_older_than_the_timeout_is_replaced_by_zero_once_reported() -> None:
    held = HeldCommand()
    assert held.torque(0.0, 0.5) == ((0.0, 0.0), False)
    assert not held.hold((1.0, 2.0), 1.0)
    assert held.torque(1.5, 0.5) == ((1.0, 2.0), False)
    assert held.torque(1.51, 0.5) == ((0.0, 0.0), True)     # timed out: reported once
    assert held.torque(1.6, 0.5) == ((0.0, 0.0), False)
    assert held.hold((3.0, 3.0), 2.0)                       # resumed
    assert held.torque(2.0, 0.5) == ((3.0, 3.0), False)


# --- the simulation -------------------------------------------------------------------------

def test_lockstep_steps_once_per_state_and_a_reset_takes_the_next_stamp() -> None:
    sim = Simulation(config())
    assert sim.command((1.0, 1.0), (0, 0), 'a') == (True, ((), (), ()))
    assert not sim.command((1.0, 1.0), (0, 0), 'a')[0]      # a second answer: ignored
    assert sim.step == 1
    advanced, notes = sim.command((1.0, 1.0), (0, 0), 'b')
    assert not advanced and notes.errors[0][0] == 'conflict' and notes.warnings[0][0] == \
        'ignored'
    sim.place(3.0, 4.0, 1.0)
    assert sim.step == 2 and sim.stamp_ns == 2 * PERIOD_NS
    assert not sim.command((1.0, 1.0), (0, PERIOD_NS), 'a')[0]   # answers the replaced state
    assert sim.command((0.5, 0.5), None, None)[0]                # unstamped: applied
    assert sim.step == 3


@pytest.mark.parametrize('data, undecodable, shown', [
    ((1.0,), '', '[1.0]'), ((math.nan, 0.0), '', '[nan, 0.0]'),
    ((), 'too short', '(undecodable: too short)')])
def test_a_malformed_command_is_refused_and_counted(data, undecodable, shown) -> None:
    sim = Simulation(config())
    advanced, notes = sim.command(data, None, None, undecodable, held=True)
    assert not advanced and sim.rejected == 1 and sim.step == 0
    assert notes.errors == (('torque', f'rejected wheel_torques {shown}: need 2 finite values '
                                       '[tau_right, tau_left] (1 rejected so far)'),)


def test_held_or_stopped_a_good_command_does_nothing() -> None:
    sim = Simulation(config(stop_time=0.01))
    assert sim.command((1.0, 1.0), None, None, held=True) == (False, ((), (), ()))
    assert sim.command((1.0, 1.0), None, None)[0] and sim.stopped
    assert not sim.command((1.0, 1.0), None, None)[0] and sim.step == 1


def test_a_step_that_diverges_is_reported() -> None:
    sim = Simulation(config())
    notes = sim.command((1e300, -1e300), None, None)[1]
    assert notes.errors[0][0] == 'nonfinite' and 'at step 1 with torque' in notes.errors[0][1]
    assert sim.engine.observe().v == 0.0


def test_realtime_holds_the_latest_command_for_the_steps_due() -> None:
    sim = Simulation(config(mode='realtime', command_timeout=0.02))
    assert sim.command((2.0, 2.0), (0, 0), 'a') == (False, ((), (), ()))   # held, no step
    count, _ = sim.due(10.0)
    assert count == 1
    sim.held_step()
    assert sim.engine.observe().effort == (2.0, 2.0) and sim.step == 1
    sim.held_step()
    sim.held_step()                                        # 0.02 s old: still held
    warned = sim.held_step()                               # 0.03 s: timed out
    assert sim.engine.observe().effort == (0.0, 0.0)
    assert warned.warnings[0][1].startswith('last torque command is older than')
    assert sim.command((1.0, 1.0), None, None)[1].infos == (('', 'torque commands resumed'),)


def test_a_payload_applies_from_the_next_step() -> None:
    sim = Simulation(config())
    heavy = replace(sim.config, plant=PlantOptions(payload_mass=50.0))
    assert sim.reconfigure(heavy).plant
    assert sim.engine.options.payload_mass == 50.0
