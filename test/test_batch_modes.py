"""Every mode on the batch core against the scalar one, robots on different paths.

``run_batch`` robot by robot equals ``closed_loop.run`` (states and torques over a run to
:data:`RTOL` of their scale) for the velocity-level peers (Regulated Pure Pursuit with its goal,
rotate and reversing regimes, Stanley with its end stop, the wheel PI saturating) and every
law of both dynamic modes; the wheel PI's step on arrays equals its step on floats; the batch
controllers step by step equal the scalar ones, invalid input included; the path tables equal
the path's own lookups; ``dpf_compare``'s batched chunks give the rows of the scalar runs; and
MPPI, which has no batch core, runs on the scalar core in ``dpf_compare``.
"""

from __future__ import annotations

import math
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from dpf_control.analysis.benchmark import family_files
from dpf_control.analysis.compare import (
    CHUNK,
    METRICS,
    Case,
    ControllerSpec,
    batchable,
    load_cases,
    load_controllers,
    plan_chunks,
    run_all,
    run_chunk,
    run_one,
)
from dpf_control.analysis.scenario import load_runs
from dpf_control.analysis.sweep import SweepSpec, run_settings, run_sweep
from dpf_control.core.law import robust
from dpf_control.core.law.batch_controller import BatchController
from dpf_control.core.law.controller import ControllerConfig
from dpf_control.core.law.ops import ARRAY_OPS, FLOAT_OPS
from dpf_control.core.law.regime import Regime
from dpf_control.core.loop import closed_loop
from dpf_control.core.loop.batch import BATCH_MODES, make_batch_controller, run_batch
from dpf_control.core.modes import make_controller, reference_lead
from dpf_control.core.nodes.controller_params import PARAMETERS, config_from_values
from dpf_control.core.paths.geometry import Arc, Line
from dpf_control.core.paths.path import GeometricPath
from dpf_control.core.paths.pathspec import parse_spec_text
from dpf_control.core.paths.tables import PathTables
from dpf_control.core.peers.batch import BatchVelocityController
from dpf_control.core.peers.wheel_pi import pi_step
from dpf_sim.noise import NoiseOptions
from dpf_sim.params import PlantOptions, RobotParams

RTOL = 1e-12
"""Scalar and batch share their arithmetic and differ where numpy's ``hypot``, ``arctan2``,
``sin``, ``cos`` and ``tan`` differ from libm's by an ulp: over a run, a few 1e-13 of the
quantity's scale at most (measured)."""

P = RobotParams()
SHORT = parse_spec_text('start 0 0 0; line 3; arc 2 90; line 2')
TIGHT = parse_spec_text('start 0 0 0; line 3; arc 1.5 180; line 3')
BENDS = parse_spec_text('start 0 0 0; line 2; arc 0.5 90; line 2; arc -0.6 180; line 2')
BACK = parse_spec_text('start 0 0 180; line 6')
LINE = parse_spec_text('start 0 0 0; line 8')


def cfg(**values: object) -> ControllerConfig:
    """A configuration from ``dpf_controller`` parameter values (the rest: defaults)."""
    table = {k: default for k, (default, _) in PARAMETERS.items()}
    table.update(values)
    return config_from_values(table)


def scale_error(got: np.ndarray, want: np.ndarray) -> float:
    """Largest difference relative to the quantity's scale over the run (per column)."""
    got, want = np.atleast_2d(got.T).T, np.atleast_2d(want.T).T
    scale = np.maximum(1.0, np.max(np.abs(want), axis=0))
    return float(np.max(np.abs(got - want) / scale))


def assert_same_runs(paths, configs, poses, speeds, duration, **options) -> list:
    """``run_batch`` of the robots equals ``closed_loop.run`` of each; returns the traces."""
    n = len(poses)
    plants = options.pop('plant_params', None)
    plant_options = options.pop('plant_options', None)
    noise = options.pop('noise', None)
    result = run_batch(paths, configs, initial_poses=poses, desired_speeds=speeds,
                       duration=duration, substeps=2, plant_params=plants,
                       plant_options=plant_options, noise=noise, record=range(n))
    traces = []
    for i in range(n):
        trace = closed_loop.run(
            paths[i], configs[i], initial_pose=poses[i], desired_speed=speeds[i],
            duration=duration, substeps=2, plant_params=None if plants is None else plants[i],
            plant_options=None if plant_options is None else plant_options[i],
            noise=None if noise is None else noise[i])
        batch = result.histories[i]
        for name in ('states', 'tau', 'h1', 'h1_dot'):
            err = scale_error(getattr(batch, name), getattr(trace, name))
            assert err <= RTOL, (i, name, err)
        for name in ('x_ref', 'y_ref'):
            a, b = getattr(batch, name), getattr(trace, name)
            np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=name)
            known = ~np.isnan(b)
            assert not known.any() or scale_error(a[known], b[known]) <= RTOL, (i, name)
        assert batch.regime == list(trace.regime), i
        np.testing.assert_array_equal(batch.segment, trace.segment)
        np.testing.assert_array_equal(batch.finished, trace.finished)
        traces.append(trace)
    return traces


# --- whole runs -------------------------------------------------------------------------------

def test_pure_pursuit_regimes_reversing_and_per_robot_parameters() -> None:
    """Regulated Pure Pursuit: pursuit, the goal (rotate to the end heading, then finished),
    rotate to heading (facing away), the prolonged path (no end stop), a fixed lookahead
    without rotate to heading, reversing with ``allow_reversing`` and a negative desired speed
    without it (a stop), each robot on its own path with its own gains, limits and model."""
    rpp = 'regulated_pure_pursuit'
    configs = [cfg(mode=rpp),
               cfg(mode=rpp, torque_limit=30.0),
               cfg(mode=rpp, stop_at_end=False, **{'rpp.lookahead_time': 1.0}),
               cfg(mode=rpp, **{'rpp.use_velocity_scaled_lookahead_dist': False,
                                'rpp.use_rotate_to_heading': False,
                                'wheel_pi.bandwidth': 15.0}),
               cfg(mode=rpp, L=-0.6, **{'rpp.allow_reversing': True,
                                        'rpp.use_rotate_to_heading': False}),
               cfg(mode=rpp)]
    paths = [SHORT, SHORT, TIGHT, BENDS, BACK, LINE]
    poses = [(-0.5, 0.4, 0.2), (1.0, 0.5, 3.0), (0.0, -0.3, 0.0), (0.0, 0.6, 0.5),
             (0.0, 0.3, 0.0), (0.0, 0.3, 0.0)]
    speeds = [1.0, 1.0, 1.5, 1.0, -1.0, -1.0]
    plants = [P, P, P.with_mass_factors(1.5, 1.5), P, P, P]
    options = [PlantOptions(), PlantOptions(torque_limit=30.0, wheel_friction=0.2),
               PlantOptions(), PlantOptions(command_delay=1), PlantOptions(), PlantOptions()]
    traces = assert_same_runs(paths, configs, poses, speeds, 18.0, plant_params=plants,
                              plant_options=options)
    regimes = [{r.label for r in t.regime} for t in traces]
    assert {'pursuit', 'goal', 'finished'} <= regimes[0] and traces[0].finished[-1]
    assert 'rotate' in regimes[1]
    assert traces[2].x[-1] < -2.0                          # past the end, on its prolongation
    assert regimes[3] >= {'pursuit', 'goal'}
    assert np.min(traces[4].v) < -0.9 and traces[4].finished[-1]      # backwards to the end
    assert np.max(np.abs(traces[5].v)) < 1e-9                         # a stop, not a reverse


def test_stanley_end_stop_saturation_and_per_robot_parameters() -> None:
    """Stanley: the end stop (finished), facing away (the steering clamp), the wheel PI at the
    torque limit (anti-windup), no end stop with ``L > 0``, ``L < -d`` (no motion), a model
    mass error with friction, delay and noise: robot by robot as the scalar loop."""
    configs = [cfg(mode='stanley'), cfg(mode='stanley'),
               cfg(mode='stanley', torque_limit=20.0, **{'stanley.k': 4.0}),
               cfg(mode='stanley', stop_at_end=False, L=0.3),
               cfg(mode='stanley', L=-0.6),
               replace(cfg(mode='stanley'), model=P.with_mass_factors(0.7, 0.7))]
    paths = [SHORT, SHORT, BENDS, TIGHT, LINE, TIGHT]
    poses = [(-0.5, 0.4, 0.2), (1.0, 0.5, 3.0), (0.0, -0.3, 0.0), (0.0, -0.3, 0.0),
             (0.0, 0.3, 0.0), (0.0, 0.5, 0.0)]
    speeds = [1.0, 1.0, 2.0, 1.0, 1.0, 1.2]
    options = [PlantOptions(), PlantOptions(), PlantOptions(torque_limit=20.0), PlantOptions(),
               PlantOptions(), PlantOptions(wheel_friction=0.5, command_delay=2)]
    noise = [NoiseOptions()] * 5 + [NoiseOptions(position=0.01, yaw=0.005, linear=0.02,
                                                 angular=0.01, seed=4)]
    traces = assert_same_runs(paths, configs, poses, speeds, 16.0, plant_options=options,
                              noise=noise)
    assert traces[0].finished[-1] and Regime.FINISHED in traces[0].regime
    assert np.max(np.abs(traces[2].tau)) == pytest.approx(20.0)      # the PI saturates
    assert traces[3].x[-1] < -3.0                                    # runs on past the end
    assert np.max(np.abs(traces[4].v)) < 1e-9


def test_dynamic_laws_on_several_paths_with_their_speed_plans() -> None:
    """Path following (the default law; the speed plan binding on one path and not on the
    other, per robot) and trajectory tracking, each robot on its own path."""
    slow = cfg(torque_limit=15.0)
    paths = [BENDS, SHORT, BENDS, TIGHT]
    configs = [slow, slow, cfg(), cfg(law='paper', speed_plan=False)]
    options = [PlantOptions(torque_limit=15.0)] * 2 + [PlantOptions()] * 2
    poses = [(0.0, 0.2, 0.0), (-0.5, 0.4, 0.2), (0.0, -0.4, 0.3), (1.0, 0.5, 3.0)]
    assert_same_runs(paths, configs, poses, [3.0, 1.0, 2.0, 1.0], 12.0, plant_options=options)
    tracking = cfg(mode='trajectory_tracking')
    assert_same_runs([SHORT, TIGHT, BENDS], [tracking] * 3,
                     [(-0.5, 0.4, 0.2), (0.0, -0.3, 0.0), (0.0, 0.3, 0.0)], [1.0, 1.5, 1.0],
                     12.0)


@pytest.mark.parametrize('mode', ['path_following', 'trajectory_tracking'])
def test_every_law_whole_runs_each_robot_on_its_own_path(mode: str) -> None:
    """Each law of ``robust.LAWS`` (one robot each, and the default law with its speed plan
    binding under a torque limit), each robot on its own path with its own plant effects
    (friction, delay, mass error, a payload off the axis, noise): states, torques, ``h_1``, the
    reference point, regimes and segments robot by robot as ``closed_loop.run``, to
    :data:`RTOL` of their scale."""
    laws = list(robust.LAWS)
    configs = [cfg(mode=mode, law=law, stop_at_end=False) for law in laws]
    configs.append(cfg(mode=mode, torque_limit=15.0))
    n = len(configs)
    paths = [BENDS, SHORT, TIGHT, LINE, BENDS, TIGHT][:n]
    poses = [(0.0, 0.3, 0.1), (-0.5, 0.4, 0.2), (0.0, -0.3, 0.0), (0.0, 0.5, -0.3),
             (0.2, -0.2, 0.4), (1.0, 0.5, 2.5)][:n]
    speeds = [1.0, 1.2, 1.5, 2.0, 0.8, 1.0][:n]
    plants = [P.with_mass_factors(1.5, 1.5), P, P.with_mass_factors(0.7, 0.7), P,
              P.with_mass_factors(2.0, 2.0), P][:n]
    options = [PlantOptions(wheel_friction=0.3), PlantOptions(command_delay=1),
               PlantOptions(coulomb_friction=0.5, payload_mass=10.0, payload_y=0.2),
               PlantOptions(wheel_friction=0.5, command_delay=2), PlantOptions(),
               PlantOptions(torque_limit=15.0)][:n]
    noise = [NoiseOptions()] * (n - 2) + [NoiseOptions(position=0.005, yaw=0.002, linear=0.01,
                                                       angular=0.005, seed=3),
                                          NoiseOptions()]
    assert len(paths) == n
    traces = assert_same_runs(paths, configs, poses, speeds, 12.0, plant_params=plants,
                              plant_options=options, noise=noise)
    taus = [t.tau for t in traces[:len(laws)]]   # the laws really differ (over the run: with
    assert min(float(np.max(np.abs(a - b))) for i, a in enumerate(taus)   # fast gains two of
               for b in taus[i + 1:]) > 1e-4                               # them end alike)


def test_wheel_pi_step_on_arrays_is_its_step_on_floats() -> None:
    """``pi_step`` with ``ARRAY_OPS`` on robots with their own gains, wheels and limits (in the
    linear range, at the limit, non-finite) equals ``pi_step`` with ``FLOAT_OPS`` robot by
    robot, to :data:`RTOL`, integrals included, over a run of steps that saturate."""
    rng = np.random.default_rng(11)
    n = 40
    k = SimpleNamespace(b=rng.uniform(0.2, 0.4, n), r=rng.uniform(0.1, 0.2, n),
                        k_p=rng.uniform(2.0, 10.0, n), k_i=rng.uniform(10.0, 60.0, n),
                        torque_limit=rng.uniform(5.0, 40.0, n))
    integral = (np.zeros(n), np.zeros(n))
    singles = [(0.0, 0.0) for _ in range(n)]
    kinds = set()
    for step in range(50):
        v_cmd, w_cmd = rng.normal(0.0, 1.5, n), rng.normal(0.0, 2.0, n)
        v, w = rng.normal(0.0, 1.0, n), rng.normal(0.0, 1.0, n)
        dt = np.where(rng.random(n) < 0.1, 0.0, 0.01)
        if step == 7:
            v_cmd[3], w[5] = math.nan, math.inf
        with np.errstate(invalid='ignore'):             # nan * scale where not finite
            tau_r, tau_l, saturated, integral = pi_step(k, ARRAY_OPS, integral, v_cmd, w_cmd,
                                                        v, w, dt)
        for i in range(n):
            ki = SimpleNamespace(**{name: float(getattr(k, name)[i]) for name in vars(k)})
            r, lf, sat, singles[i] = pi_step(ki, FLOAT_OPS, singles[i], float(v_cmd[i]),
                                             float(w_cmd[i]), float(v[i]), float(w[i]),
                                             float(dt[i]))
            for got, want in ((tau_r[i], r), (tau_l[i], lf), (integral[0][i], singles[i][0]),
                              (integral[1][i], singles[i][1])):
                assert abs(got - want) <= RTOL * max(1.0, abs(want)), (step, i, got, want)
            assert bool(saturated[i]) == bool(sat), (step, i)
            kinds.add('nonfinite' if not math.isfinite(float(v_cmd[i]) + float(w[i]))
                      else 'saturated' if sat else 'linear')
    assert kinds == {'linear', 'saturated', 'nonfinite'}


def test_mppi_has_no_batch_core_and_compare_runs_it_on_the_scalar_core() -> None:
    """MPPI is not batched: the batch core refuses it, and ``dpf_compare`` plans its runs as
    scalar chunks (``CHUNK`` runs at most, never with another controller's) whose rows are
    ``run_one``'s, while the other controllers of the same comparison are batched."""
    assert 'mppi' not in BATCH_MODES
    with pytest.raises(ValueError, match='no batch core'):
        make_batch_controller(LINE, cfg(mode='mppi'), 2)
    with pytest.raises(ValueError, match='no batch core'):
        run_batch(LINE, cfg(mode='mppi'), initial_poses=[(0.0, 0.2, 0.0)], duration=0.1)
    cases = [Case('tiny', replace(run, duration=2.0)) for run in load_runs(TINY)]
    controllers = [ControllerSpec('mppi', {'mode': 'mppi'}),
                   ControllerSpec('rpp', {'mode': 'regulated_pure_pursuit'})]
    tasks = [(c, k) for c in cases for k in controllers]
    chunks = plan_chunks(tasks, scalar=CHUNK)
    mppi = [i for i, (_, k) in enumerate(tasks) if k.name == 'mppi']
    for chunk in chunks:
        names = {tasks[i][1].name for i in chunk}
        assert len(names) == 1
        if names == {'mppi'}:
            assert len(chunk) <= CHUNK and not any(batchable(*tasks[i]) for i in chunk)
        else:
            assert all(batchable(*tasks[i]) for i in chunk)
    assert sorted(i for c in chunks for i in c if tasks[i][1].name == 'mppi') == mppi
    rows = run_all(cases, controllers, workers=1)
    for row, task in zip(rows, tasks, strict=True):
        ref = run_one(task)
        assert (row['case'], row['controller']) == (ref['case'], ref['controller'])
        for key, value in ref.items():
            if key != 'wall_time':
                assert row[key] == value or _close(row[key], value), (row['controller'], key)
    # ``only``: MPPI on one case (as the demo's short benchmark does), the others on all
    some = run_all(cases, controllers, workers=1, only={'mppi': ['tiny/b']})
    assert [(r['case'], r['controller']) for r in some] == [
        (r['case'], r['controller']) for r in rows
        if r['controller'] != 'mppi' or r['case'] == 'b']
    assert [r['energy'] for r in some] == [
        r['energy'] for r in rows if r['controller'] != 'mppi' or r['case'] == 'b']


# --- step by step, invalid input included ------------------------------------------------------

@pytest.mark.parametrize('mode', ['regulated_pure_pursuit', 'stanley', 'path_following',
                                  'trajectory_tracking'])
def test_controller_step_matches_including_invalid_input(mode: str) -> None:
    """Random measurements on two paths (the RPP goal and rotate regimes among them), one robot
    with a NaN in between and one with an infinite desired speed: every output as the scalar
    controller's (``invalid``, zero torque and its state kept), to :data:`RTOL`."""
    rng = np.random.default_rng(7)
    n = 8
    # measurements jump about at random: no re-acquisition (which the batch leaves out)
    config = cfg(mode=mode, relocate_distance=100.0, torque_limit=40.0)
    paths = [SHORT if i % 2 else BENDS for i in range(n)]
    ends = np.array([(*p.end, p.end_heading) for p in paths])
    # robots 0-3 at the end of their paths (the goal), 4-7 within a metre of it
    poses = ends + np.column_stack([rng.normal(0.0, 0.8, (n, 2)), rng.uniform(-3, 3, n)])
    poses[:4] = ends[:4] + rng.normal(0.0, 0.01, (4, 3)) * [1.0, 1.0, 100.0]
    lead = reference_lead(config)                # the point the law puts on the path
    poses[0] = ends[0] - [lead * math.cos(ends[0, 2]), lead * math.sin(ends[0, 2]), 0.0]
    spread = np.array([0.002] * 4 + [0.05] * 4)[:, None]
    batch = make_batch_controller(paths, config, n)
    batch.reset(*poses.T)
    singles = [make_controller(config) for _ in range(n)]
    for ctl, path, pose in zip(singles, paths, poses, strict=True):
        ctl.set_path(path, *pose)
    regimes = set()
    for k in range(60):
        meas = np.column_stack([poses + rng.normal(0.0, 1.0, (n, 3)) * spread,
                                rng.uniform(-0.3, 0.6, n), rng.uniform(-0.5, 0.5, n)])
        meas[0] = (*poses[0], 0.0, 0.0)              # at rest at the goal: finished
        desired = rng.uniform(-0.5, 1.5, n)
        if k == 9:
            meas[2, 0] = math.nan
            desired[5] = math.inf
        out = batch.step(0.01 * k, *meas.T, desired)
        for i, ctl in enumerate(singles):
            ref = ctl.step(0.01 * k, *meas[i], float(desired[i]))
            regimes.add(ref.regime.label)
            assert Regime(int(out.regime[i])) == ref.regime, (k, i)
            assert out.segment[i] == ref.segment, (k, i)
            for name in ('tau_r', 'tau_l', 'h1', 'h1_dot', 'speed_error', 'det_phi', 'x_ref',
                         'y_ref'):
                got, want = float(getattr(out, name)[i]), getattr(ref, name)
                assert (abs(got - want) <= RTOL * max(1.0, abs(want))
                        or (math.isnan(got) and math.isnan(want))), (k, i, name, got, want)
            assert bool(out.saturated[i]) == ref.saturated, (k, i)
            assert bool(out.finished[i]) == ref.finished, (k, i)
            assert bool(out.failed[i]) == (ref.regime == Regime.INVALID), (k, i)
    assert 'invalid' in regimes
    if mode == 'regulated_pure_pursuit':
        assert {'pursuit', 'rotate', 'goal', 'finished'} <= regimes
    if mode == 'stanley':
        assert {'stanley', 'finished'} <= regimes
    if mode == 'path_following':
        assert {'follow', 'align'} <= regimes


def test_batch_controllers_refuse_each_others_modes() -> None:
    with pytest.raises(ValueError, match='BatchVelocityController'):
        BatchController(LINE, cfg(mode='stanley'), 2)
    with pytest.raises(ValueError, match='BatchController'):
        BatchVelocityController(LINE, cfg(), 2)
    with pytest.raises(ValueError, match='one mode'):
        BatchVelocityController(LINE, [cfg(mode='stanley'), cfg(mode='regulated_pure_pursuit')],
                                2)
    with pytest.raises(ValueError, match='expected 3 paths'):
        BatchVelocityController([LINE, SHORT], cfg(mode='stanley'), 3)
    assert isinstance(make_batch_controller(LINE, cfg(mode='stanley'), 1),
                      BatchVelocityController)
    assert isinstance(make_batch_controller(LINE, cfg(), 1), BatchController)


# --- the path tables --------------------------------------------------------------------------

def _zigzag(count: int) -> GeometricPath:
    """A path of ``count`` segments, lines and arcs in turn (more than the padded lookup)."""
    segs: list = []
    x, y, heading = 0.0, 0.0, 0.0
    for i in range(count):
        if i % 2 == 0:
            seg = Line.from_heading((x, y), heading, 0.7)
        else:
            seg = Arc.from_heading((x, y), heading, 1.0, 0.6 if i % 4 == 1 else -0.6)
        segs.append(seg)
        x, y = seg.end
        heading = seg.end_heading
    return GeometricPath(segs)


@pytest.mark.parametrize('paths', [[SHORT] * 6, [SHORT, BENDS, LINE, TIGHT, BENDS, SHORT],
                                   [_zigzag(80), SHORT, _zigzag(80), LINE, BENDS, _zigzag(80)]],
                         ids=['one path', 'padded lookup', 'bisection'])
def test_path_tables_are_the_paths_own_lookups(paths: list[GeometricPath]) -> None:
    """Point, tangent and segment at arc lengths (joints exactly too), projection, foot,
    segment switching, acquisition: as each robot's ``GeometricPath``."""
    rng = np.random.default_rng(3)
    n = len(paths)
    tables = PathTables(paths, n)
    for _ in range(30):
        s = np.array([rng.choice([rng.uniform(-1.0, p.length + 1.0),
                                  p.offsets[rng.integers(len(p.offsets))]]) for p in paths])
        px, py, tx, ty = tables.point_and_tangent(s)
        rows = tables.segment_at(np.clip(s, 0.0, [p.length for p in paths]))
        for i, path in enumerate(paths):
            assert rows[i] - tables.row(i, 0) == path.segment_index(
                min(max(float(s[i]), 0.0), path.length))
            np.testing.assert_allclose((px[i], py[i]), path.point_at(float(s[i])), rtol=0,
                                       atol=1e-12)
            np.testing.assert_allclose((tx[i], ty[i]), path.tangent_at(float(s[i])), rtol=0,
                                       atol=1e-12)
    points = np.array([p.point_at(rng.uniform(0.0, p.length)) for p in paths])
    x, y = points[:, 0] + rng.normal(0, 0.5, n), points[:, 1] + rng.normal(0, 0.5, n)
    start = np.array([tables.row(i, int(rng.integers(len(p)))) for i, p in enumerate(paths)])
    rows, proj = tables.locate(x, y, start)
    fx, fy = tables.foot(rows, proj)
    acquired = tables.acquire(x, y, heading=np.zeros(n))
    closest = tables.closest(x, y)
    for i, path in enumerate(paths):
        index, ref = path.locate(float(x[i]), float(y[i]), int(start[i] - tables.row(i, 0)))
        assert rows[i] - tables.row(i, 0) == index
        got = (proj.distance[i], proj.s[i], proj.tx[i], proj.ty[i], fx[i], fy[i])
        want = (ref.distance, ref.s, *ref.tangent, *ref.foot)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
        assert acquired[i] - tables.row(i, 0) == path.acquire(float(x[i]), float(y[i]),
                                                              heading=0.0)[0]
        assert closest[i] - tables.row(i, 0) == path.closest(float(x[i]), float(y[i]))[0]


# --- dpf_compare on the batch core ------------------------------------------------------------

TINY = {'name': 'tiny', 'path': 'start 0 0 0; line 3; arc 2 -90', 'desired_speed': 1.0,
        'duration': 12.0, 'initial': {'y': 0.3}, 'controller': {'stop_at_end': True},
        'variants': [{'name': 'a'}, {'name': 'b', 'initial': {'y': -0.2, 'yaw_deg': 20.0}},
                     {'name': 'c', 'desired_speed': [[0.0, 0.5], [3.0, 1.2]]}]}


def _close(a: float, b: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= 1e-9 * max(1.0, abs(b))


def test_compare_chunks_give_the_scalar_rows_on_every_family() -> None:
    """A case of every family (its first, cut to 6 s so that the test stays short) and three
    short cases that reach the end (a speed schedule among them), every shipped controller with
    a batch core: the batched chunks give the scalar runs' success and metrics to 1e-9."""
    cases = [Case(c.family, replace(c.run, duration=min(c.run.duration, 6.0)))
             for c in load_cases(family_files(), limit=1)
             if c.run.engine == 'native' and not c.run.plant.slip]   # traction: scalar core
    assert len(cases) == len(family_files()) - 1
    cases += [Case('tiny', run) for run in load_runs(TINY)]
    controllers = [c for c in load_controllers() if batchable(cases[0], c)]
    assert len(controllers) == 5 and all(batchable(c, k) for c in cases for k in controllers)
    rows = run_all(cases, controllers, workers=1)
    assert len(rows) == len(cases) * len(controllers)
    successes = 0
    for row, (case, ctl) in zip(rows, [(c, k) for c in cases for k in controllers],
                                strict=True):
        ref = run_one((case, ctl))
        assert (row['family'], row['case'], row['controller']) == (
            ref['family'], ref['case'], ref['controller'])
        for key in ('success', 'converged', 'end_reached'):
            assert row[key] == ref[key], (row['case'], row['controller'], key)
        for metric in (*METRICS, 'cte_final', 'path_length', 'duration'):
            assert _close(row[metric], ref[metric]), (row['case'], row['controller'], metric,
                                                      row[metric], ref[metric])
        successes += row['success']
    assert successes >= 12                       # the tiny cases reach their end


def test_chunks_group_one_controller_by_duration_and_noisy_cases_run_alone() -> None:
    cases = [Case('tiny', run) for run in load_runs(TINY)]
    noisy = replace(cases[0].run, name='noisy', noise=NoiseOptions(position=0.2, seed=3))
    cases.append(Case('tiny', noisy))
    controllers = [ControllerSpec('rpp', {'mode': 'regulated_pure_pursuit'}),
                   ControllerSpec('dynamic', {'mode': 'path_following'})]
    tasks = [(c, k) for c in cases for k in controllers]
    chunks = plan_chunks(tasks, 2, scalar=1)
    assert sorted(i for chunk in chunks for i in chunk) == list(range(len(tasks)))
    for chunk in chunks:
        assert len(chunk) <= 2
        assert len({tasks[i][1].name for i in chunk}) == 1
    alone = [chunk for chunk in chunks if not batchable(*tasks[chunk[0]])]
    assert sorted(i for chunk in alone for i in chunk) == [6, 7]      # the noisy case
    assert all(len(chunk) == 1 for chunk in alone)
    assert not batchable(cases[0], ControllerSpec('mppi', {'mode': 'mppi'}))   # no batch core
    # a case that cannot be batched is the scalar run itself
    assert run_chunk([tasks[6]])[0]['energy'] == run_one(tasks[6])['energy']


# --- dpf_sweep on the batch core --------------------------------------------------------------

@pytest.mark.parametrize('mode', ['regulated_pure_pursuit', 'stanley'])
def test_sweep_runs_the_velocity_peers_on_the_batch_core(mode: str) -> None:
    """``run_sweep`` of a velocity-level peer: each run's metrics those of its scalar run."""
    spec = SweepSpec(path=SHORT, config=cfg(mode=mode), duration=12.0)
    runs = {'y': [0.4, -0.6, 0.0], 'heading_deg': [10.0, -30.0, 170.0],
            'desired_speed': [1.0, 1.5, 0.8], 'L': [0.0, 0.2, 0.0],
            'm_c_factor': [1.0, 1.5, 1.0]}
    table = run_sweep(spec, runs)
    for i in range(3):
        settings = run_settings(spec, runs, i)
        trace = closed_loop.run(spec.path, **settings)
        assert table['converge_time'][i] == pytest.approx(
            float(trace.t[np.flatnonzero(np.abs(trace.h1) >= 0.05)[-1] + 1]), abs=1e-12)
        assert table['peak_torque'][i] == pytest.approx(np.max(np.abs(trace.tau)), rel=1e-12)
        assert table['final_h1'][i] == pytest.approx(trace.h1[-1], abs=1e-12)
        assert table['final_speed'][i] == pytest.approx(trace.v[-1], abs=1e-12)
        assert table['final_segment'][i] == trace.segment[-1]
        assert bool(table['finished'][i]) == bool(trace.finished[-1])
    assert table['finished'][:2].all()
