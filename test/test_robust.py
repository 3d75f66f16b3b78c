"""The robust and adaptive laws (dpf_control.core.law.robust) on the pure closed loop: the targets
on "real" plants (mass error, friction, delay, noise, a payload put on while moving), the nominal
response of the paper, the building blocks, and a law switch at run time."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from dpf_control.analysis import plant_study
from dpf_control.core.law import robust
from dpf_control.core.law.controller import Controller, ControllerConfig
from dpf_control.core.law.robust import FLOAT_OPS, LawConfig, LawState
from dpf_control.core.loop import closed_loop
from dpf_control.core.paths.geometry import Arc, Line
from dpf_control.core.paths.path import GeometricPath, circle
from dpf_sim.params import PlantOptions, RobotParams

P = RobotParams()
DEFAULT = LawConfig().law
TARGET_PLANTS = [name for name in plant_study.PLANTS if name != 'nominal']


def test_the_default_law_is_a_robust_one() -> None:
    assert DEFAULT == 'adaptive_dob'
    assert ControllerConfig().law.law == DEFAULT


@pytest.mark.parametrize('plant', TARGET_PLANTS)
def test_default_law_meets_the_targets_on_each_plant(plant: str) -> None:
    """Mixed path (R = 3 m and 2 m arcs, 1 then 1.5 m/s): speed error < 1 % of v_d, |h| of the
    true P_l < 5 cm at every arc transition and < 5 mm on the steady parts, once converged."""
    path, trace = plant_study.run_case(DEFAULT, plant_study.PLANTS[plant])
    m = plant_study.path_metrics(path, trace, 1.5)
    assert m['converge_time'] < 12.0
    assert m['transition_peak'] < 0.05
    assert m['steady_peak'] < 0.005
    assert m['speed_error'] < 0.01


@pytest.mark.parametrize('plant', ['mass x3', 'viscous 0.5', 'coulomb 1'])
def test_the_paper_law_misses_them(plant: str) -> None:
    """The same measurement fails for the paper's law (so the targets test something)."""
    path, trace = plant_study.run_case('paper', plant_study.PLANTS[plant])
    m = plant_study.path_metrics(path, trace, 1.5)
    assert not (m['transition_peak'] < 0.05 and m['steady_peak'] < 0.005
                and m['speed_error'] < 0.01)


def analytic_second_order(t: np.ndarray, y0: float, yd0: float, k_p: float, k_d: float
                          ) -> np.ndarray:
    disc = math.sqrt(k_d**2 - 4 * k_p)
    s1, s2 = (-k_d + disc) / 2, (-k_d - disc) / 2
    c2 = (yd0 - s1 * y0) / (s2 - s1)
    return (y0 - c2) * np.exp(s1 * t) + c2 * np.exp(s2 * t)


@pytest.mark.parametrize('law', ['paper', 'dob', DEFAULT])
def test_nominal_plant_keeps_the_papers_response(law: str) -> None:
    """Section 3.2 (y = x, P_l from (0.8, 0.2) at rest, 1.414 m/s) on the model's own plant:
    ``h`` within 5 mm of ``h'' + k_d h' + k_p h = 0`` and the speed of ``v' = k_v (v_d - v)``."""
    cfg = ControllerConfig(stop_at_end=False, law=LawConfig(law=law))
    line = GeometricPath([Line((0.0, 0.0), (200.0, 200.0))])
    start = (0.8 - P.d, 0.2, 0.0)
    trace = closed_loop.run(line, cfg, initial_pose=start, desired_speed=1.414, duration=12.0)
    g = cfg.gains
    h0 = (0.2 - 0.8) / math.sqrt(2)
    expected = analytic_second_order(trace.t, h0, 0.0, g.k_p, g.k_d)
    assert np.max(np.abs(trace.h1 - expected)) < 0.005
    assert np.max(np.abs(trace.v - 1.414 * (1 - np.exp(-g.k_v * trace.t)))) < 0.01


def _payload_step(law: str, offset: tuple[float, float]) -> tuple[closed_loop.Trace, float]:
    """An arc of R = 3 m at 1.5 m/s; at t = 15 s a payload of +50 % of the platform mass."""
    path = circle((0.0, 3.0), 3.0, -math.pi / 2)
    t_step = 15.0
    load = PlantOptions(payload_mass=0.5 * P.m_c, payload_x=offset[0], payload_y=offset[1],
                        payload_inertia=0.5)
    cfg = ControllerConfig(stop_at_end=False, law=LawConfig(law=law))
    trace = closed_loop.run(path, cfg, initial_pose=(0.0, 0.0, 0.0), initial_speed=1.5,
                            desired_speed=1.5, duration=30.0, plant_changes=[(t_step, load)])
    return trace, t_step


def _recovery_time(trace: closed_loop.Trace, t_step: float, tol: float = 0.005) -> float:
    after = trace.t >= t_step
    out = np.flatnonzero(after & (np.abs(trace.h1) >= tol))
    return 0.0 if out.size == 0 else float(trace.t[out[-1]] - t_step)


@pytest.mark.parametrize('offset', [(P.d, 0.0), (0.6, 0.25)])
def test_payload_step_while_moving_is_recovered_within_5_mm_in_5_s(
        offset: tuple[float, float]) -> None:
    trace, t_step = _payload_step(DEFAULT, offset)
    before = (trace.t > 10.0) & (trace.t < t_step)
    assert np.max(np.abs(trace.h1[before])) < 0.005          # converged before the step
    assert np.max(np.abs(trace.tau[trace.t >= t_step])) > 0   # it did run
    assert _recovery_time(trace, t_step) < 5.0
    assert abs(np.mean(trace.v[trace.t > t_step + 5.0]) - 1.5) < 0.015


def test_payload_step_offsets_the_papers_law() -> None:
    trace, t_step = _payload_step('paper', (0.6, 0.25))
    assert _recovery_time(trace, t_step) > 5.0


# --- building blocks ------------------------------------------------------------------------

def test_observer_estimates_a_constant_disturbance() -> None:
    """``y' = w + d`` with a constant ``d``: ``d^ -> d`` and the compensated loop holds ``y``."""
    cfg = LawConfig(law='dob', dob_bandwidth=10.0)
    st = LawState(P)
    y, d, dt = 0.0, 0.7, 0.01
    for _ in range(300):
        robust.observe(st, cfg, FLOAT_OPS, dt, 0.0, y, False, True, False)
        _, c2 = robust.outer(st, cfg, FLOAT_OPS, dt, 0.0, -y, False, False, False, True)
        w = -2.0 * y + c2
        robust.remember(st, 0.0, w)
        y += dt * (w + d)
    assert st.d2 == pytest.approx(d, abs=1e-3)
    assert abs(y) < 1e-3
    # held (saturated): no update of the estimate
    robust.observe(st, cfg, FLOAT_OPS, dt, 0.0, y + 1.0, False, True, True)
    assert st.d2 == pytest.approx(d, abs=1e-3) and st.y2 == y + 1.0


def test_adaptive_torque_at_the_model_is_the_papers_computed_torque() -> None:
    from dpf_control.core.law.decoupling import ComputedTorque
    cfg = LawConfig()
    st = LawState(P)
    k = robust.adapt_constants(lambda fn: fn(cfg, P))
    for u, v, w in (((0.5, -0.3), 1.2, 0.4), ((2.0, 1.0), -0.5, -0.8)):
        ref = ComputedTorque(P).torque(u, v, w)
        got = robust.adaptive_torque(st, k, FLOAT_OPS, u[0], u[1], v, w)
        assert got == pytest.approx(ref, rel=1e-12, abs=1e-12)


def test_adaptive_estimates_stay_within_their_bounds() -> None:
    """Absurd torques (1000 N m) drive the estimates to the bounds, never past them."""
    cfg = LawConfig(adapt_gain=200.0)
    st = LawState(P)
    bounds = robust.theta_bounds(cfg, P)
    consts = robust.adapt_constants(lambda fn: fn(cfg, P))
    rng = np.random.default_rng(3)
    for k in range(500):
        v, w = float(rng.uniform(-2, 2)), float(rng.uniform(-1, 1))
        st.tau = (1000.0 * (-1) ** k, -1000.0)
        robust.adapt(st, consts, FLOAT_OPS, 0.01, v, w, False)
        for t, lo, hi in zip(st.theta, *bounds, strict=True):
            assert lo <= t <= hi
    assert any(t in (lo, hi) for t, lo, hi in zip(st.theta, *bounds, strict=True))


def test_adaptive_estimates_approach_the_plant() -> None:
    """On a heavy plant (x3 masses) the mass estimate moves from the model towards the plant."""
    path = GeometricPath([Line((0.0, 0.0), (5.0, 0.0)),
                          Arc((5.0, 3.0), 3.0, -math.pi / 2, math.pi / 2),
                          Line((8.0, 3.0), (8.0, 30.0))])
    cfg = ControllerConfig(stop_at_end=False, law=LawConfig(law='adaptive'))
    ctl = Controller(cfg)
    plant = P.with_mass_factors(3.0, 3.0)
    from dpf_sim.integrate import Plant
    from dpf_sim.model import base_pose, forward_speed, state_from_pose, yaw_rate
    sim = Plant(plant)
    x = state_from_pose(-1.0, 0.3, 0.0, plant)
    ctl.set_path(path, -1.0, 0.3, 0.0)
    for k in range(2000):
        xo, yo, yaw = base_pose(x, plant)
        out = ctl.step(k * 0.01, xo, yo, yaw, forward_speed(x[5], x[6], plant),
                       yaw_rate(x[5], x[6], plant), 1.0 + 0.5 * (k > 1000))
        x = sim.step(x, (out.tau_r, out.tau_l), 0.01, 1)
    est = ctl.law_estimates()
    assert est['theta.m_c'] > 2.0 * P.m_c
    assert est['theta.m_c.min'] == 0.25 * P.m_c and est['theta.m_c.max'] == 4.0 * P.m_c


def test_law_config_validates() -> None:
    with pytest.raises(ValueError, match='law must be one of'):
        LawConfig(law='pid')
    with pytest.raises(ValueError, match='dob_bandwidth'):
        LawConfig(dob_bandwidth=0.0)
    with pytest.raises(ValueError, match='bound_low'):
        LawConfig(bound_low=1.5)


# --- law switch at run time -----------------------------------------------------------------

@pytest.mark.parametrize(('first', 'second'), [('paper', 'adaptive_dob'), ('paper', 'dob'),
                                               ('dob', 'adaptive_dob'), ('paper', 'integral')])
def test_law_switch_while_moving_gives_no_torque_jump(first: str, second: str) -> None:
    """Switching law on a wrong plant (masses x2, friction): the torque at the switch changes
    no more than between ordinary steps around it."""
    path = circle((0.0, 3.0), 3.0, -math.pi / 2)
    plant = P.with_mass_factors(2.0, 2.0)
    options = PlantOptions(wheel_friction=0.2, coulomb_friction=0.5)
    from dpf_sim.integrate import Plant
    from dpf_sim.model import base_pose, forward_speed, state_from_pose, yaw_rate
    sim = Plant(plant, options)
    cfg = ControllerConfig(stop_at_end=False, law=LawConfig(law=first))
    ctl = Controller(cfg)
    x = state_from_pose(0.0, 0.0, 0.0, plant, speed=1.0)
    ctl.set_path(path, 0.0, 0.0, 0.0)
    taus = []
    for k in range(1500):
        if k == 1000:
            ctl.configure(replace(cfg, law=LawConfig(law=second)))
        xo, yo, yaw = base_pose(x, plant)
        out = ctl.step(k * 0.01, xo, yo, yaw, forward_speed(x[5], x[6], plant),
                       yaw_rate(x[5], x[6], plant), 1.0)
        taus.append((out.tau_r, out.tau_l))
        x = sim.step(x, taus[-1], 0.01, 1)
    tau = np.array(taus)
    jumps = np.abs(np.diff(tau, axis=0)).max(axis=1)
    ordinary = jumps[980:999].max()
    assert jumps[999] <= max(3.0 * ordinary, 0.05)


# --- scenario files ---------------------------------------------------------------------------

def test_paper_scenarios_run_the_papers_law_and_real_plant_ones_compare_both() -> None:
    from dpf_control.analysis.resources import config_dir
    from dpf_control.analysis.scenario import load_runs
    from dpf_control.tools.demo import REAL_PLANT

    for file in sorted((config_dir() / 'scenarios').glob('paper_*.yaml')):
        for run in load_runs(file):
            assert run.controller.get('law') == 'paper', (file.name, run.name)
            assert run.controller.get('gains') == 'paper', (file.name, run.name)
    for name in REAL_PLANT:
        runs = {r.name: r for r in load_runs(config_dir() / 'scenarios' / f'{name}.yaml')}
        assert runs['paper'].controller['law'] == 'paper'
        assert runs['paper'].controller['gains'] == 'paper'
        assert 'gains' not in runs['robust'].controller      # the defaults: auto
        assert runs['robust'].controller['law'] == DEFAULT
        assert runs['paper'].plant == runs['robust'].plant
        assert runs['paper'].robot == runs['robust'].robot


def test_fig7_circle_offset_with_the_papers_law_goes_with_the_robust_law() -> None:
    """The circle of Fig. 7(b) (plant masses x2): the paper's law keeps its ~2.8 cm offset,
    the default law ends within 5 mm."""
    from dpf_control.analysis.resources import config_dir
    from dpf_control.analysis.scenario import load_runs

    for run in load_runs(config_dir() / 'scenarios' / 'real_plant_mass_circle.yaml'):
        from dpf_control.core.nodes.controller_params import DEFAULTS, config_from_values
        values = dict(DEFAULTS)
        values.update(run.controller)
        trace = closed_loop.run(run.path, config_from_values(values), plant_params=run.robot,
                                plant_options=run.plant, initial_pose=run.initial_pose,
                                initial_speed=run.initial_speed, desired_speed=1.414,
                                duration=40.0, substeps=2)
        tail = np.abs(trace.h1[trace.t > 30.0])
        if run.name == 'paper':
            assert 0.02 < tail.mean() < 0.035
        else:
            assert tail.max() < 0.005


def test_path_resent_while_moving_keeps_the_estimates_and_the_torque() -> None:
    """The same path sent again on a plant with friction: the observers' and the adaptive
    estimates are kept, so the torque goes on as before (no jump back to the paper's)."""
    path = circle((0.0, 3.0), 3.0, -math.pi / 2)
    options = PlantOptions(wheel_friction=0.4, coulomb_friction=0.8)
    from dpf_sim.integrate import Plant
    from dpf_sim.model import base_pose, forward_speed, state_from_pose, yaw_rate
    sim = Plant(P.with_mass_factors(2.0, 2.0), options)
    ctl = Controller(ControllerConfig(stop_at_end=False))
    x = state_from_pose(0.0, 0.0, 0.0, sim.params, speed=1.0)
    ctl.set_path(path, 0.0, 0.0, 0.0)
    taus = []
    for k in range(1200):
        xo, yo, yaw = base_pose(x, sim.params)
        if k == 1000:
            before = ctl.law_estimates()
            ctl.set_path(path, xo, yo, yaw)
            assert ctl.law_estimates() == before
        out = ctl.step(k * 0.01, xo, yo, yaw, forward_speed(x[5], x[6], sim.params),
                       yaw_rate(x[5], x[6], sim.params), 1.0)
        taus.append((out.tau_r, out.tau_l))
        x = sim.step(x, taus[-1], 0.01, 1)
    assert before['theta.m_c'] > 1.5 * P.m_c               # there is something to keep
    assert before['theta.f_v'] + before['theta.f_c'] > 0.1
    jumps = np.abs(np.diff(np.array(taus), axis=0)).max(axis=1)
    assert jumps[999] <= max(3.0 * jumps[980:999].max(), 0.01)


def test_plant_study_prints_the_comparison_table(capsys: pytest.CaptureFixture[str]) -> None:
    from dpf_control.tools.plant_study import main

    assert main(['--laws', 'paper', 'dob']) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == '| plant | paper | dob |'
    assert len(lines) == 2 + len(plant_study.PLANTS)
    mass = next(line for line in lines if line.startswith('| mass x3 |'))
    paper_cell, dob_cell = (c.strip() for c in mass.strip('|').split('|')[1:])
    assert float(paper_cell.split('/')[0]) > 50 > float(dob_cell.split('/')[0])
    with pytest.raises(SystemExit) as exc:
        main(['--laws', 'pid'])
    assert exc.value.code == 2
