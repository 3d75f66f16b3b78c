"""The batch core against the scalar one: ``run_batch`` robot by robot equals ``closed_loop.run``,
``BatchController`` step by step equals ``Controller``, and the batch plant's pieces."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest

from dpf_control.core.law import robust
from dpf_control.core.law.batch_controller import (
    ALIGN,
    FOLLOW,
    INVALID,
    BatchController,
)
from dpf_control.core.law.controller import Controller, ControllerConfig, Gains
from dpf_control.core.law.regime import Regime
from dpf_control.core.law.robust import LawConfig
from dpf_control.core.loop import closed_loop
from dpf_control.core.loop.batch import (
    FAIL_NONFINITE,
    FAIL_NOT_CONVERGED,
    FAIL_WRONG_WAY,
    run_batch,
)
from dpf_control.core.paths.geometry import Arc, Line
from dpf_control.core.paths.path import GeometricPath, circle
from dpf_sim.integrate import BatchPlant, Plant
from dpf_sim.model import state_from_pose
from dpf_sim.noise import NoiseOptions
from dpf_sim.params import PlantOptions, RobotParams

P = RobotParams()
CIRCLE = circle((20.0, 20.0), 10.0)                       # section 3.3.1, CCW
LINE = GeometricPath([Line((0.0, 0.0), (50.0, 0.0))])
MIXED = GeometricPath([Line((0.0, 0.0), (5.0, 0.0)),
                       Arc((5.0, 3.0), 3.0, -math.pi / 2, math.pi / 2),
                       Line((8.0, 3.0), (8.0, 7.0)),
                       Arc((10.0, 7.0), 2.0, math.pi, -math.pi / 2)])
TOL = 1e-9


def pose_for_pl(x_l: float, y_l: float, yaw_deg: float, L: float = 0.0
                ) -> tuple[float, float, float]:
    """base_link pose that puts P_l at ``(x_l, y_l)``."""
    yaw = math.radians(yaw_deg)
    e = P.d + L
    return x_l - e * math.cos(yaw), y_l - e * math.sin(yaw), yaw


def assert_same_trace(a: closed_loop.Trace, b: closed_loop.Trace, tol: float = TOL) -> None:
    assert a.t.shape == b.t.shape
    np.testing.assert_array_equal(a.t, b.t)
    for name in ('states', 'tau', 'x', 'y', 'yaw', 'v', 'w', 'h1', 'h1_dot', 'det_phi',
                 'x_ref', 'y_ref'):
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=0.0, atol=tol,
                                   err_msg=name)
    assert a.regime == b.regime
    np.testing.assert_array_equal(a.segment, b.segment)
    np.testing.assert_array_equal(a.finished, b.finished)


def compare_with_scalar(path: GeometricPath, configs: list[ControllerConfig],
                        poses: list[tuple[float, float, float]], speeds: list[float],
                        desired: list[float], duration: float,
                        plants: list[RobotParams] | None = None,
                        noise: list[NoiseOptions] | None = None,
                        options: PlantOptions | None = None) -> list[closed_loop.Trace]:
    n = len(poses)
    result = run_batch(path, configs, initial_poses=poses, initial_speeds=speeds,
                       desired_speeds=desired, duration=duration, period=0.01,
                       plant_params=plants, plant_options=options, noise=noise,
                       record=range(n))
    traces = []
    for i in range(n):
        trace = closed_loop.run(path, configs[i], initial_pose=poses[i],
                                initial_speed=speeds[i], desired_speed=desired[i],
                                duration=duration, period=0.01,
                                plant_params=None if plants is None else plants[i],
                                plant_options=options,
                                noise=None if noise is None else noise[i])
        assert_same_trace(trace, result.histories[i])
        np.testing.assert_allclose(result.final_state[i], trace.states[-1], rtol=0.0, atol=TOL)
        traces.append(trace)
    return traces


# --- run_batch against closed_loop.run -----------------------------------------------------------

def test_circle_singular_and_backward_headings_match_the_scalar_loop() -> None:
    """The paper's singular headings -26.6 and 153.4 deg, facing backwards (243.4), facing the
    centre (90), tangent (0), at 5 m/s (section 3.3.1): robot by robot as closed_loop.run."""
    headings = [-26.6, 153.4, 243.4, 90.0, 0.0]
    cfg = ControllerConfig(stop_at_end=False)
    traces = compare_with_scalar(CIRCLE, [cfg] * 5,
                                 [pose_for_pl(30.0, 15.0, h) for h in headings],
                                 [5.0] * 5, [1.414] * 5, duration=20.0)
    regimes = [set(t.regime) for t in traces]
    assert regimes[1] == {Regime.FOLLOW, Regime.ALIGN}         # the runs do switch regime
    assert regimes[4] == {Regime.FOLLOW}


def test_line_facing_backwards_with_per_robot_gains_l_and_masses() -> None:
    """Different gains, L (forward and reverse), model mass errors and plant masses per robot."""
    cfgs = [ControllerConfig(stop_at_end=False),
            ControllerConfig(stop_at_end=False, gains=Gains(k_p=2.0, k_d=3.0, k_v=2.0)),
            ControllerConfig(stop_at_end=False, L=0.5, model=P.with_mass_factors(0.5, 0.5)),
            ControllerConfig(stop_at_end=False, L=-0.8)]
    plants = [P, P.with_mass_factors(2.0, 2.0), P, P]
    traces = compare_with_scalar(
        LINE, cfgs, [(2.0, 1.0, math.pi), (2.0, 1.0, math.pi), (0.0, 2.0, 0.3),
                     (0.0, 0.5, math.pi)],
        [1.0, 1.0, 0.0, 0.0], [1.0, 1.0, 1.5, -1.0], duration=20.0, plants=plants)
    assert Regime.ALIGN in traces[0].regime
    assert traces[3].v[-1] == pytest.approx(-1.0, abs=0.02)    # reverse, P_l behind


def test_mixed_path_with_end_stop_matches_and_finishes() -> None:
    poses = [(-1.0, 0.5, 0.0), (2.0, 1.0, math.pi), (6.0, -1.0, 1.0), (8.5, 5.0, 1.7)]
    traces = compare_with_scalar(MIXED, [ControllerConfig()] * 4, poses, [0.0, 1.0, 0.5, 0.0],
                                 [1.0, 1.0, 2.0, 0.5], duration=30.0)
    assert all(t.finished[-1] for t in traces)
    assert sorted(set(traces[0].segment)) == [0, 1, 2, 3]
    assert traces[2].segment[0] > 0                           # starts nearest to a later one


def test_modelling_error_on_the_circle_matches() -> None:
    """Section 3.3.2: plant masses twice the model's, and the model's half the plant's."""
    cfgs = [ControllerConfig(stop_at_end=False),
            ControllerConfig(stop_at_end=False, model=P.with_mass_factors(0.5, 0.5))]
    compare_with_scalar(CIRCLE, cfgs, [pose_for_pl(30.0, 15.0, 0.0)] * 2, [5.0, 5.0],
                        [1.414, 1.414], duration=20.0,
                        plants=[P.with_mass_factors(2.0, 2.0), P])


def test_trajectory_tracking_matches() -> None:
    cfg = ControllerConfig(mode='trajectory_tracking')
    compare_with_scalar(MIXED, [cfg, cfg], [(-1.0, 0.5, 0.0), (0.5, -0.3, 0.2)], [0.0, 0.5],
                        [1.0, 1.5], duration=25.0)


def test_trajectory_tracking_speed_bound_matches() -> None:
    """Catching up a reference far ahead: both bound the speed to ``max_speed`` alike."""
    cfg = ControllerConfig(mode='trajectory_tracking', stop_at_end=False)
    line = GeometricPath([Line((0.0, 0.0), (300.0, 0.0))])
    traces = compare_with_scalar(line, [cfg, cfg], [(-5.0, 0.0, 0.0), (0.0, 5.0, 0.0)],
                                 [0.0, 0.0], [5.0, 6.0], duration=15.0)
    assert all(np.max(np.abs(t.v)) == pytest.approx(cfg.max_speed, abs=0.05) for t in traces)


def test_noise_and_plant_limits_match() -> None:
    """Per-robot noise streams (seeds) and the plant's saturation and friction."""
    noise = [NoiseOptions(position=0.02, yaw=0.01, linear=0.01, angular=0.01, seed=3),
             NoiseOptions(), NoiseOptions(position=0.05, seed=9)]
    cfg = ControllerConfig(torque_limit=3.0, stop_at_end=False)
    compare_with_scalar(LINE, [cfg] * 3, [(0.0, 1.0, 0.0), (0.0, -1.0, 0.5), (1.0, 0.0, 2.5)],
                        [0.0, 0.0, 1.0], [1.0, 4.0, 1.0], duration=10.0, noise=noise,
                        options=PlantOptions(torque_limit=2.5, wheel_friction=0.1))


def test_every_law_and_plant_effect_per_robot_matches_the_scalar_loop() -> None:
    """One batch: each law (paper, integral, dob, adaptive, adaptive_dob) per robot, each with
    its own plant effects (Coulomb and viscous friction, command delay, payload off the axis,
    mass error, noise) and a payload put on every robot while moving; robot by robot as
    ``closed_loop.run``."""
    laws = list(robust.LAWS)
    n = len(laws) + 1
    cfgs = [ControllerConfig(stop_at_end=False, law=LawConfig(law=law)) for law in laws]
    cfgs.append(ControllerConfig(stop_at_end=False, mode='path_following',
                                 law=LawConfig(law='adaptive_dob', dob_bandwidth=8.0,
                                               adapt_gain=10.0)))
    options = [PlantOptions(coulomb_friction=1.0, wheel_friction=0.3),
               PlantOptions(command_delay=1, coulomb_friction=0.5),
               PlantOptions(command_delay=2, payload_mass=10.0, payload_y=0.2),
               PlantOptions(wheel_friction=0.5, torque_limit=6.0),
               PlantOptions(coulomb_friction=1.0, command_delay=1),
               PlantOptions()]
    plants = [P.with_mass_factors(2.0, 2.0), P, P.with_mass_factors(0.5, 0.5), P,
              P.with_mass_factors(3.0, 3.0), P]
    noise = [NoiseOptions(position=0.005, yaw=0.002, linear=0.01, angular=0.005, seed=i)
             for i in range(n)]
    change = (6.0, PlantOptions(payload_mass=16.0, payload_x=0.2))
    poses = [(-1.0, 0.5, 0.2)] * n
    res = run_batch(MIXED, cfgs, initial_poses=poses, desired_speeds=1.2, duration=12.0,
                    plant_params=plants, plant_options=options, noise=noise,
                    record=range(n), plant_changes=[change])
    for i in range(n):
        trace = closed_loop.run(MIXED, cfgs[i], initial_pose=poses[i], desired_speed=1.2,
                                duration=12.0, plant_params=plants[i],
                                plant_options=options[i], noise=noise[i],
                                plant_changes=[change])
        assert_same_trace(trace, res.histories[i])
    # the laws really differ
    taus = [res.histories[i].tau[-1] for i in range(len(laws))]
    assert min(abs(a[0] - b[0]) for a, b in itertools.combinations(taus, 2)) > 1e-3


def test_one_noise_option_gives_seed_plus_index() -> None:
    noise = NoiseOptions(position=0.03, seed=40)
    res = run_batch(LINE, ControllerConfig(stop_at_end=False),
                    initial_poses=[(0.0, 1.0, 0.0)] * 2, duration=2.0, noise=noise,
                    record=[1])
    trace = closed_loop.run(LINE, ControllerConfig(stop_at_end=False),
                            initial_pose=(0.0, 1.0, 0.0), duration=2.0,
                            noise=replace(noise, seed=41))
    assert_same_trace(trace, res.histories[1])
    assert not np.allclose(res.final_state[0], res.final_state[1])   # the streams differ


def test_desired_speed_function_of_time() -> None:
    def profile(t: float) -> float:
        return 0.5 if t < 3.0 else 1.5

    res = run_batch(LINE, ControllerConfig(stop_at_end=False), initial_poses=[(0.0, 0.5, 0.0)],
                    desired_speeds=profile, duration=6.0, record=[0])
    trace = closed_loop.run(LINE, ControllerConfig(stop_at_end=False),
                            initial_pose=(0.0, 0.5, 0.0), desired_speed=profile, duration=6.0)
    assert_same_trace(trace, res.histories[0])


# --- metrics ----------------------------------------------------------------------------------

def _scalar_metrics(trace: closed_loop.Trace, tol: float = 0.05) -> tuple[float, float, float]:
    bad = np.flatnonzero(~(np.abs(trace.h1) < tol))
    last = -1 if bad.size == 0 else int(bad[-1])
    converge = math.nan if last == len(trace.t) - 1 else float(trace.t[last + 1])
    after = trace.h1[last + 1:]
    rms = math.sqrt(float(np.mean(after**2))) if after.size else math.nan
    return converge, float(np.max(np.abs(trace.tau))), rms


def test_metrics_agree_with_the_scalar_trace() -> None:
    headings = [0.0, 153.4, 90.0]
    poses = [pose_for_pl(30.0, 15.0, h) for h in headings]
    cfg = ControllerConfig(stop_at_end=False)
    res = run_batch(CIRCLE, cfg, initial_poses=poses, initial_speeds=5.0,
                    desired_speeds=1.414, duration=20.0)
    for i, pose in enumerate(poses):
        trace = closed_loop.run(CIRCLE, cfg, initial_pose=pose, initial_speed=5.0,
                                desired_speed=1.414, duration=20.0)
        converge, peak, rms = _scalar_metrics(trace)
        assert 1.0 < converge < 15.0
        assert res.converge_time[i] == pytest.approx(converge, abs=1e-12)
        assert res.peak_torque[i] == pytest.approx(peak, abs=1e-9)
        assert res.rms_cross_track[i] == pytest.approx(rms, rel=1e-9)
        assert res.final_h1[i] == pytest.approx(trace.h1[-1], abs=1e-9)
        align = np.count_nonzero(np.array(trace.regime) == Regime.ALIGN) * 0.01
        assert res.align_time[i] == pytest.approx(align, abs=1e-9)
    assert not res.failed.any()
    assert res.converged.all()


def test_failure_flags() -> None:
    """Too short to converge, still facing away from the path's direction, and a robot that
    starts on the path (converged at 0)."""
    poses = [(2.0, 1.0, math.pi), (0.0, 0.0, 0.0), (0.0, 3.0, 0.0)]
    res = run_batch(LINE, ControllerConfig(stop_at_end=False), initial_poses=poses,
                    desired_speeds=1.0, duration=0.5)
    assert res.failure[0] == FAIL_NOT_CONVERGED | FAIL_WRONG_WAY
    assert res.failure[1] == 0 and res.converge_time[1] == 0.0
    assert res.failure[2] == FAIL_NOT_CONVERGED
    assert math.isnan(res.converge_time[2]) and math.isnan(res.rms_cross_track[2])
    assert res.regime[0] == ALIGN and res.regime[1] == FOLLOW
    late = run_batch(LINE, ControllerConfig(stop_at_end=False), initial_poses=poses[2:] * 2,
                     duration=15.0, hold=6.0, record=[0])
    assert 7.0 < late.converge_time[0] < 12.0           # converged at ~9.4 s, held < 6 s
    assert late.failure[0] == FAIL_NOT_CONVERGED
    assert late.converged.sum() == 0
    trace = late.histories[0]
    assert np.all(np.abs(trace.h1[trace.t >= late.converge_time[0]]) < 0.05)
    assert np.abs(trace.h1[trace.t < late.converge_time[0]][-1]) >= 0.05
    assert set(res.columns()) >= {'converge_time', 'peak_torque', 'rms_cross_track', 'failed'}
    broken = run_batch(LINE, initial_poses=[(0.0, 0.0, 0.0)] * 2,
                       desired_speeds=[1.0, math.nan], duration=0.5)
    assert broken.failure[0] == 0
    assert broken.failure[1] & FAIL_NONFINITE
    assert broken.peak_torque[1] == 0.0             # 'invalid': zero torque throughout


# --- the controller step by step --------------------------------------------------------------

STEP_RTOL = 1e-12
"""Scalar and batch steps share their arithmetic (dpf_control.core.law.control_step, law, robust)
and differ only where libm and numpy differ by an ulp or two (the batch's sin/cos kernel, ``tanh``,
``atan2``, ``hypot``): a few 1e-15 relative at most, measured."""


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= STEP_RTOL * max(1.0, abs(b))


@pytest.mark.parametrize('mode', ['path_following', 'trajectory_tracking'])
@pytest.mark.parametrize('law', robust.LAWS)
def test_controller_step_matches_including_invalid_input(law: str, mode: str) -> None:
    """Random measurements, one robot with a NaN in between: outputs and kept state as the
    scalar controller's (which returns 'invalid' and leaves its state alone), for each law and
    mode, to a relative 1e-12 (STEP_RTOL)."""
    rng = np.random.default_rng(4)
    n = 6
    # measurements jump about at random: no re-acquisition (which the batch leaves out)
    cfg = ControllerConfig(mode=mode, relocate_distance=100.0, law=LawConfig(law=law))
    poses = np.column_stack([rng.uniform(-1, 9, n), rng.uniform(-1, 8, n),
                             rng.uniform(-3, 3, n)])
    batch = BatchController(MIXED, cfg, n)
    batch.reset(poses[:, 0], poses[:, 1], poses[:, 2])
    singles = [Controller(cfg) for _ in range(n)]
    for ctl, pose in zip(singles, poses, strict=True):
        ctl.set_path(MIXED, *pose)
    regimes = set()
    for k in range(40):
        meas = np.column_stack([poses + rng.normal(0, 0.3, (n, 3)) * k / 10,
                                rng.uniform(-1, 2, n), rng.uniform(-1, 1, n)])
        if k == 7:
            meas[2, 0] = math.nan
        desired = rng.uniform(-0.5, 2.0, n)        # negative: treated as 0 (L > -d)
        out = batch.step(0.01 * k, *meas.T, desired)
        for i, ctl in enumerate(singles):
            ref = ctl.step(0.01 * k, *meas[i], float(desired[i]))
            if k == 7 and i == 2:
                assert out.regime[i] == INVALID and ref.regime == Regime.INVALID
                assert out.tau_r[i] == 0.0 and out.tau_l[i] == 0.0 and out.failed[i]
                continue
            regimes.add(ref.regime)
            assert out.regime[i] == ref.regime
            assert out.segment[i] == ref.segment
            for name in ('tau_r', 'tau_l', 'h1', 'det_phi', 'speed_error', 'x_ref', 'y_ref'):
                got, want = float(getattr(out, name)[i]), getattr(ref, name)
                assert _close(got, want) or (math.isnan(got) and math.isnan(want)), \
                    (k, i, name, got, want)
            assert bool(out.saturated[i]) == ref.saturated
            assert bool(out.finished[i]) == ref.finished
    assert regimes == ({Regime.TRACKING} if mode == 'trajectory_tracking'
                       else {Regime.FOLLOW, Regime.ALIGN})


@pytest.mark.parametrize('mode', ['path_following', 'trajectory_tracking'])
def test_a_robot_whose_first_measurement_is_invalid_starts_its_law_later(mode: str) -> None:
    """The adaptive law's filters start at a robot's first valid measurement, in the batch as
    in the scalar controller, whatever the other robots measure then (a batch once started
    every robot's filters at the first step, valid or not)."""
    cfg = ControllerConfig(mode=mode, relocate_distance=100.0)
    assert cfg.law.adaptive
    n = 3
    poses = np.zeros((n, 3))
    batch = BatchController(MIXED, cfg, n)
    batch.reset(*poses.T)
    singles = [Controller(cfg) for _ in range(n)]
    for ctl in singles:
        ctl.set_path(MIXED, 0.0, 0.0, 0.0)
    rng = np.random.default_rng(9)
    for k in range(12):
        meas = np.zeros((n, 5))
        meas[:, 3:] = rng.uniform(-1.0, 1.0, (n, 2))
        desired = np.full(n, 1.0)
        if k == 0:
            desired[1] = math.inf          # robot 1: invalid first measurement
        out = batch.step(0.01 * k, *meas.T, desired)
        for i, ctl in enumerate(singles):
            ref = ctl.step(0.01 * k, *meas[i], float(desired[i]))
            assert out.regime[i] == ref.regime
            assert _close(float(out.tau_r[i]), ref.tau_r), (k, i, out.tau_r[i], ref.tau_r)
            assert _close(float(out.tau_l[i]), ref.tau_l), (k, i, out.tau_l[i], ref.tau_l)
            assert not ref.saturated          # the estimates are updated every step
    assert batch.law_state.theta[0][1] != cfg.model.m_c


def test_controller_rejects_bad_configs() -> None:
    with pytest.raises(ValueError, match='one mode'):
        BatchController(LINE, [ControllerConfig(), ControllerConfig(mode='trajectory_tracking')],
                        2)
    with pytest.raises(ValueError, match='expected 3'):
        BatchController(LINE, [ControllerConfig()] * 2, 3)
    with pytest.raises(ValueError, match=r'shape \(N, 3\)'):
        run_batch(LINE, initial_poses=np.zeros((2, 2)))
    with pytest.raises(ValueError, match='finite'):
        run_batch(LINE, initial_poses=[(0.0, math.nan, 0.0)])


# --- the batch plant ----------------------------------------------------------------------------

@pytest.mark.parametrize('substeps', [1, 3])
def test_batch_plant_matches_plant_for_driving_states(substeps: int) -> None:
    """Realistic speeds and yaw rates, headings of many turns, per-robot params."""
    rng = np.random.default_rng(8)
    params = [P, P.with_mass_factors(2.0, 2.0), RobotParams(d=0.0),
              RobotParams(b=0.4, d=-0.2, m_c=12.0, r=0.11)] * 3
    options = PlantOptions(wheel_friction=0.05)
    x = np.array([state_from_pose(*rng.uniform(-20, 20, 2), rng.uniform(-60, 60), p,
                                  speed=rng.uniform(-5, 5), yaw_rate=rng.uniform(-3, 3))
                  for p in params])
    batch, plants = BatchPlant(params, options), [Plant(p, options) for p in params]
    singles = [tuple(row) for row in x]
    for _ in range(100):
        tau = rng.uniform(-30.0, 30.0, (len(params), 2))
        x = batch.step(x, tau, 0.01, substeps)
        singles = [pl.step(s, tuple(t), 0.01, substeps)
                   for pl, s, t in zip(plants, singles, tau, strict=True)]
    np.testing.assert_allclose(x, np.array(singles), rtol=1e-12, atol=1e-12)
    assert x.shape == (len(params), 7)


def test_batch_plant_advance_in_place_with_given_trig() -> None:
    rng = np.random.default_rng(2)
    x = np.array([state_from_pose(0.0, 0.0, a, P, speed=1.0, yaw_rate=0.5)
                  for a in rng.uniform(-3, 3, 7)])
    tau = rng.uniform(-5, 5, (7, 2))
    plant = BatchPlant(P)
    expected = plant.step(x, tau, 0.02, 2)
    rows = np.ascontiguousarray(x.T)
    plant.advance(rows, tau[:, 0].copy(), tau[:, 1].copy(), 0.02, 2,
                  trig=(np.cos(rows[2]), np.sin(rows[2])))
    np.testing.assert_allclose(rows.T, expected, rtol=0.0, atol=1e-14)
    assert not np.array_equal(rows.T, x)


def test_batch_plant_step_chains_and_notices_edits() -> None:
    """Chained steps reuse R(phi) of the returned state (re-anchored every 32 steps); a state
    edited in place, or a copy, is stepped from scratch: all agree with fresh steps."""
    rng = np.random.default_rng(5)
    x0 = np.array([state_from_pose(0.0, 0.0, a, P, speed=2.0, yaw_rate=1.5)
                   for a in rng.uniform(-3, 3, 9)])
    tau = rng.uniform(-5, 5, (9, 2))
    chained, fresh = BatchPlant(P), BatchPlant(P)
    x = y = x0
    for k in range(80):
        x = chained.step(x, tau, 0.01)
        y = fresh.step(np.array(y), tau, 0.01)           # a copy: never the returned object
        if k == 40:
            x[:, 2] += 0.5                               # edited in place
            y = np.array(x)
        np.testing.assert_allclose(x, y, rtol=0.0, atol=1e-12)
    assert x.flags.f_contiguous and x.shape == (9, 7)
    np.testing.assert_array_equal(x0[:, 3:5], 0.0)      # the input is never modified
