"""The run metrics against hand-computed cases, and against the controller's own h_1."""

from __future__ import annotations

import ast
import math
from dataclasses import fields
from pathlib import Path as FsPath

import numpy as np
import pytest

from dpf_control.analysis import metrics as metrics_module
from dpf_control.analysis.metrics import (
    RunMetrics,
    Tolerances,
    compute_metrics,
    format_table,
    run_series,
)
from dpf_control.core.loop.closed_loop import run
from dpf_control.core.paths.geometry import Arc, Line
from dpf_control.core.paths.path import GeometricPath
from dpf_sim.params import RobotParams

P = RobotParams()
LINE = GeometricPath([Line((0.0, 0.0), (20.0, 0.0))])


def straight_run(t: np.ndarray, x_l: np.ndarray, h: np.ndarray, **kw: object) -> RunMetrics:
    """A run along LINE with heading 0, P_l at (x_l, h): P_o = P_l - d X."""
    n = len(t)
    v = np.gradient(x_l, t)
    return compute_metrics(t, x_l - P.d, h, np.zeros(n), v, np.zeros(n), np.zeros((n, 2)),
                           kw.pop('desired_speed', 0.5), kw.pop('path', LINE), **kw)


# --- cross-track error ---------------------------------------------------------------------

def test_exponential_decay_matches_the_analytic_times() -> None:
    h0, lam, speed, dt, duration = 0.5, 0.5, 0.5, 0.01, 20.0
    t = np.arange(0.0, duration + dt / 2, dt)
    h = h0 * np.exp(-lam * t)
    m = straight_run(t, speed * t, h, desired_speed=speed)

    t5 = math.log(h0 / 0.05) / lam  # 2 ln 10
    t1 = math.log(h0 / 0.01) / lam  # 2 ln 50
    assert m.time_to_5cm == pytest.approx(t5, abs=1e-4)
    assert m.first_within_5cm == pytest.approx(t5, abs=1e-4)
    assert m.time_to_1cm == pytest.approx(t1, abs=1e-4)
    assert m.cte_max == pytest.approx(h0)
    assert m.cte_final == pytest.approx(h0 * math.exp(-lam * duration))
    rms = h0 * math.sqrt((1 - math.exp(-2 * lam * duration)) / (2 * lam * duration))
    assert m.cte_rms == pytest.approx(rms, rel=1e-4)
    k = int(np.flatnonzero(h <= 0.05)[0])  # converged window starts at the first sample inside
    ts = t[k]
    rms_conv = h0 * math.sqrt((math.exp(-2 * lam * ts) - math.exp(-2 * lam * duration))
                              / (2 * lam * (duration - ts)))
    assert m.cte_rms_converged == pytest.approx(rms_conv, rel=1e-4)
    assert m.cte_max_converged == pytest.approx(h[k])
    assert m.sign_changes == 0
    assert m.overshoot == 0.0
    assert m.progress == pytest.approx(speed * duration)
    assert m.progress_fraction == pytest.approx(0.5)
    assert m.speed_error_rms == pytest.approx(0.0, abs=1e-9)
    assert not m.end_reached
    assert m.samples == len(t)
    assert m.duration == pytest.approx(duration)


def test_times_are_measured_from_the_first_sample() -> None:
    t = np.arange(0.0, 20.0, 0.01)
    h = 0.5 * np.exp(-0.5 * t)
    later = straight_run(t + 100.0, 0.5 * t, h)
    assert later.time_to_5cm == pytest.approx(2 * math.log(10), abs=1e-4)


def test_settling_differs_from_first_entry_and_needs_the_end_inside() -> None:
    t = np.linspace(0.0, 10.0, 1001)
    # inside 5 cm between t = 2 and 4, outside again until t = 6, inside after
    h = np.where((t >= 2) & (t < 4), 0.02, np.where(t >= 6, 0.005, 0.2))
    m = straight_run(t, 0.5 * t, h)
    assert m.first_within_5cm == pytest.approx(2.0, abs=0.011)
    assert m.time_to_5cm == pytest.approx(6.0, abs=0.011)
    assert m.time_to_1cm == pytest.approx(6.0, abs=0.011)
    leaves = straight_run(t, 0.5 * t, np.where(t < 9.5, 0.0, 0.1))
    assert math.isnan(leaves.time_to_5cm)
    assert leaves.first_within_5cm == 0.0
    never = straight_run(t, 0.5 * t, np.full_like(t, 0.3))
    assert math.isnan(never.first_within_5cm)
    assert math.isnan(never.cte_rms_converged)
    assert math.isnan(never.time_to_1cm)


def test_sign_changes_and_overshoot_of_a_damped_oscillation() -> None:
    t = np.arange(0.0, 5.0, 0.001)
    h = 0.5 * np.exp(-0.3 * t) * np.cos(math.pi * t)  # zeros at 0.5, 1.5, ..., 4.5
    m = straight_run(t, 0.5 * t, h)
    assert m.sign_changes == 5
    assert m.overshoot == pytest.approx(float(np.max(-h)), rel=1e-9)
    assert 0.3 < m.overshoot < 0.5 * math.exp(-0.3 * 0.9)


def test_chatter_inside_the_deadband_is_not_counted() -> None:
    t = np.arange(0.0, 2.0, 0.01)
    h = np.where(t < 1.0, 0.2 * (1.0 - t), 0.0) + 1e-4 * (-1.0) ** np.arange(len(t))
    m = straight_run(t, 0.5 * t, h)
    assert m.sign_changes == 0
    counted = straight_run(t, 0.5 * t, h, tolerances=Tolerances(sign_deadband=1e-5))
    assert counted.sign_changes > 50


def test_cross_track_sign_is_left_positive_and_follows_segments() -> None:
    path = GeometricPath([Line((0.0, 0.0), (5.0, 0.0)),
                          Arc.from_heading((5.0, 0.0), 0.0, 2.0, math.pi)])
    # P_l on the far side of the arc, 0.1 m outside (right of travel): (5, 4.1) heading -pi
    s = run_series([0.0, 1.0, 2.0], [1.0, 7.0, 5.0 + P.d], [0.2, 2.0 - P.d, 4.1],
                   [0.0, math.pi / 2, math.pi], 1.0, 0.0, np.zeros((3, 2)), 1.0, path)
    assert s.h[0] == pytest.approx(0.2)
    assert s.h[1] == pytest.approx(0.0, abs=1e-12)
    assert list(s.segment) == [0, 1, 1]
    assert s.h[2] == pytest.approx(-0.1)
    assert s.s[2] == pytest.approx(5.0 + math.pi * 2.0)
    assert s.cos_psi[2] == pytest.approx(1.0)


# --- speed -----------------------------------------------------------------------------------

def test_speed_error_uses_known_desired_speeds_only() -> None:
    t = np.linspace(0.0, 4.0, 401)
    desired = np.where(t < 1.0, np.nan, 1.0)
    m = straight_run(t, 0.5 * t, np.zeros_like(t), desired_speed=desired)
    assert m.speed_error_rms == pytest.approx(0.5)
    assert m.speed_error_final == pytest.approx(0.5)
    unknown = straight_run(t, 0.5 * t, np.zeros_like(t), desired_speed=math.nan)
    assert math.isnan(unknown.speed_error_rms)


# --- torques and energy ----------------------------------------------------------------------

def energy_run(t: np.ndarray, v: np.ndarray, w: np.ndarray, tau: np.ndarray,
               **kw: object) -> RunMetrics:
    n = len(t)
    return compute_metrics(t, np.zeros(n), np.zeros(n), np.zeros(n), v, w, tau, 0.0, LINE,
                           **kw)


def test_energy_of_constant_torque_and_uniform_acceleration() -> None:
    tau0, a, duration = 2.0, 0.3, 4.0
    t = np.linspace(0.0, duration, 201)
    tau = np.full((len(t), 2), tau0)
    m = energy_run(t, a * t, np.zeros_like(t), tau)
    # E = sum_i int tau0 a t / r dt = tau0 a T^2 / r (exact: rates linear, torque constant)
    assert m.energy == pytest.approx(tau0 * a * duration**2 / P.r, rel=1e-12)
    assert m.energy_positive == pytest.approx(m.energy, rel=1e-12)
    assert m.torque_peak == tau0
    assert m.torque_rms == pytest.approx(tau0)
    braking = energy_run(t, a * t, np.zeros_like(t), tau * [1.0, -1.0])
    assert braking.energy == pytest.approx(0.0, abs=1e-9)
    assert braking.energy_positive == pytest.approx(tau0 * a * duration**2 / (2 * P.r))


def test_energy_of_turning_in_place_uses_the_half_track() -> None:
    tau0, omega, duration = 1.5, 0.4, 3.0
    t = np.linspace(0.0, duration, 31)
    tau = np.column_stack([np.full_like(t, tau0), np.full_like(t, -tau0)])
    m = energy_run(t, np.zeros_like(t), np.full_like(t, omega), tau)
    assert m.energy == pytest.approx(2 * tau0 * P.b * omega * duration / P.r, rel=1e-12)
    other = energy_run(t, np.zeros_like(t), np.full_like(t, omega), tau, b=0.5, r=0.1)
    assert other.energy == pytest.approx(2 * tau0 * 0.5 * omega * duration / 0.1, rel=1e-12)


def test_energy_of_a_sinusoidal_history_against_the_integral() -> None:
    t = np.linspace(0.0, 2 * math.pi, 20001)
    tau = np.column_stack([np.sin(t), np.sin(t)])
    # p = 2 sin t cos t / r = sin(2t) / r: no net work over a period, 2/r of positive work
    m = energy_run(t, np.cos(t), np.zeros_like(t), tau)
    # the torque is held over each period (zero-order hold), which differs from the integral of
    # the continuous history by -dt/2 int tau' nu dt = -dt/2 int 2 cos^2 t / r dt = -dt pi / r
    dt = t[1] - t[0]
    assert m.energy == pytest.approx(-dt * math.pi / P.r, rel=1e-3)
    assert abs(m.energy) < 1e-2
    assert m.energy_positive == pytest.approx(2.0 / P.r, rel=1e-3)
    # measured wheel rates replace the ones from v and w
    rates = np.column_stack([np.sin(t), np.sin(t)])
    measured = energy_run(t, np.cos(t), np.zeros_like(t), tau, wheel_rates=rates)
    assert measured.energy == pytest.approx(2 * math.pi, rel=1e-3)  # int 2 sin^2 = 2 pi
    assert m.torque_rms == pytest.approx(math.sqrt(0.5), rel=1e-3)


# --- singularity and the end of the path -----------------------------------------------------

def test_samples_near_the_singular_set() -> None:
    yaw = np.radians([0.0, 75.0, 85.0, 90.0, -95.0, 180.0])
    n = len(yaw)
    det = P.r * P.c * P.d * np.cos(yaw)
    m = compute_metrics(np.arange(n, dtype=float), np.zeros(n), np.full(n, 1.0), yaw,
                        np.zeros(n), np.zeros(n), np.zeros((n, 2)), 0.0, LINE,
                        det_phi=np.append(det, np.nan))
    assert m.singular_samples == 3
    assert m.singular_fraction == pytest.approx(0.5)
    assert m.det_phi_singular_samples == 3
    no_det = compute_metrics(np.arange(n, dtype=float), np.zeros(n), np.zeros(n), yaw,
                             np.zeros(n), np.zeros(n), np.zeros((n, 2)), 0.0, LINE)
    assert no_det.det_phi_singular_samples is None


@pytest.mark.parametrize(('x_end', 'y_end', 'speed', 'reached'), [
    (20.0, 0.01, 0.01, True),
    (19.9, 0.0, 0.0, False),
    (20.0, 0.0, 0.2, False),
    (20.03, 0.03, -0.04, True),
])
def test_end_reached(x_end: float, y_end: float, speed: float, reached: bool) -> None:
    t = np.array([0.0, 1.0])
    n = 2
    m = compute_metrics(t, np.array([0.0, x_end]) - P.d, np.array([0.0, y_end]), np.zeros(n),
                        np.array([0.0, speed]), np.zeros(n), np.zeros((n, 2)), 0.0, LINE)
    assert m.end_reached is reached
    assert m.end_distance == pytest.approx(math.hypot(x_end - 20.0, y_end))
    assert m.progress == pytest.approx(min(x_end, 20.0))


def test_reference_point_offset_L_moves_P_l() -> None:
    t = np.array([0.0, 1.0])
    # P_o at (0, 0) heading +y: P_l = P_o + (d + L) X is (0, d + L), left of the x axis
    m = compute_metrics(t, np.zeros(2), np.zeros(2), np.full(2, math.pi / 2), np.zeros(2),
                        np.zeros(2), np.zeros((2, 2)), 0.0, LINE, L=0.5)
    assert m.cte_final == pytest.approx(P.d + 0.5)


# --- against the controller ------------------------------------------------------------------

def test_cross_track_error_equals_the_controllers_h1() -> None:
    path = GeometricPath([Line((0.0, 0.0), (4.0, 0.0)),
                          Arc.from_heading((4.0, 0.0), 0.0, 3.0, 1.5)])
    trace = run(path, initial_pose=(-0.5, 0.6, 0.2), desired_speed=1.0, duration=16.0,
                period=0.02)
    m = compute_metrics(trace.t, trace.x, trace.y, trace.yaw, trace.v, trace.w, trace.tau,
                        1.0, path, det_phi=trace.det_phi)
    series = run_series(trace.t, trace.x, trace.y, trace.yaw, trace.v, trace.w, trace.tau,
                        1.0, path)
    np.testing.assert_allclose(series.h, trace.h1, atol=1e-12)
    np.testing.assert_array_equal(series.segment, trace.segment)
    assert m.end_reached == bool(trace.finished[-1])
    assert m.end_reached
    assert m.progress == pytest.approx(path.length, abs=0.02)
    # started and ended at rest without friction: the net work is the kinetic energy, 0
    assert abs(m.energy) < 0.02 * m.energy_positive


# --- bookkeeping ------------------------------------------------------------------------------

def test_to_dict_and_tables() -> None:
    t = np.arange(0.0, 20.0, 0.01)
    m = straight_run(t, 0.5 * t, 0.5 * np.exp(-0.5 * t))
    d = m.to_dict()
    assert list(d) == [f.name for f in fields(RunMetrics)]
    assert d['sign_changes'] == 0 and d['det_phi_singular_samples'] is None
    table = format_table([('run_a', m), ('run_b', m)])
    lines = table.splitlines()
    assert 'run_a' in lines[0] and 'run_b' in lines[0]
    assert len(lines) == 2 + 26
    assert any(line.startswith('settled within 5 cm [s]') and '4.605' in line for line in lines)
    md = format_table([('run_a', m)], markdown=True).splitlines()
    assert md[0].startswith('| metric | run_a |')
    assert md[1].startswith('|---|')
    assert all(line.startswith('|') and line.endswith('|') for line in md)
    assert len(md) == len(lines)


def test_bad_inputs_are_refused() -> None:
    with pytest.raises(ValueError, match='shape'):
        compute_metrics([0.0, 1.0], [0.0], [0.0, 0.0], [0.0, 0.0], 0.0, 0.0,
                        np.zeros((2, 2)), 0.0, LINE)
    with pytest.raises(ValueError, match='increasing'):
        compute_metrics([0.0, 0.0], 0.0, 0.0, 0.0, 0.0, 0.0, np.zeros((2, 2)), 0.0, LINE)
    with pytest.raises(ValueError, match=r'\(2, 2\)'):
        compute_metrics([0.0, 1.0], 0.0, 0.0, 0.0, 0.0, 0.0, np.zeros(2), 0.0, LINE)


def _imports(module_file: str, top_level_only: bool = False) -> set[str]:
    tree = ast.parse(FsPath(module_file).read_text())
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    names: set[str] = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            names.update(alias.name.split('.')[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module.split('.')[0])
    return names


def test_the_metrics_core_is_pure() -> None:
    names = _imports(metrics_module.__file__)
    forbidden = {'rclpy', 'rosbags', 'matplotlib', 'mcap'}
    assert not names & forbidden
    assert not any(n.endswith('_msgs') for n in names)


def test_plots_import_matplotlib_lazily() -> None:
    from dpf_control.analysis import plots
    assert 'matplotlib' not in _imports(plots.__file__, top_level_only=True)
