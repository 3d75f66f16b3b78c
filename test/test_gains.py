"""Gains from the robot (:mod:`dpf_control.core.law.gains`), checked against independent
computations: the linearised loop integrated numerically, the closed loop on the plant, a
Monte Carlo of the noise."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from dpf_control.core.law.controller import ControllerConfig, Gains
from dpf_control.core.law.gains import (
    NOISE_SHARE,
    PERIOD_MARGIN,
    SensorNoise,
    design_gains,
    offset_response_peak,
    resolve,
    torque_budget,
)
from dpf_control.core.law.robust import LawConfig
from dpf_control.core.loop import closed_loop
from dpf_control.core.paths.geometry import Line
from dpf_control.core.paths.path import GeometricPath
from dpf_sim.contact import contact_loads
from dpf_sim.model import reduced_inertia
from dpf_sim.params import RobotParams

P = RobotParams()
E = P.d                          # L = 0: P_l at P_c
H11, H12 = reduced_inertia(P)
LINE = GeometricPath([Line((0.0, 0.0), (500.0, 0.0))])


def design(**kw: float):
    args = dict(lead=E, torque_limit=200.0, max_speed=6.0, period=0.01)
    args.update(kw)
    return design_gains(P, **args)


def test_budget_is_the_smaller_of_motor_and_traction() -> None:
    loads = contact_loads(P)
    traction = min(loads.right, loads.left) * P.r
    assert torque_budget(P, 200.0) == pytest.approx(traction)          # 16.9 N m at mu = 1
    assert torque_budget(P, 200.0, traction_mu=0.5) == pytest.approx(0.5 * traction)
    assert torque_budget(P, 5.0) == 5.0
    assert torque_budget(P, math.inf, traction_mu=100.0) == pytest.approx(100.0 * traction)


@pytest.mark.parametrize('speed', [0.0, 1.0, 6.0])
def test_offset_peak_matches_the_integrated_linear_loop(speed: float) -> None:
    """The closed form against ``e w' + v w = h_1''`` integrated by an ODE solver."""
    omega, h0 = 4.0, 0.05

    def rhs(t: float, w: np.ndarray) -> np.ndarray:
        h_dd = h0 * omega**2 * (omega * t - 1.0) * math.exp(-omega * t)
        return np.array([(h_dd - speed * w[0]) / E])

    t = np.linspace(0.0, 3.0, 3001)
    sol = solve_ivp(rhs, (0.0, 3.0), [0.0], t_eval=t, rtol=1e-10, atol=1e-12)
    w = sol.y[0]
    h_dd = h0 * omega**2 * (omega * t - 1.0) * np.exp(-omega * t)
    w_dot = (h_dd - speed * w) / E
    c, s_x = P.c, P.m_c * P.d
    turn = (H11 - H12) * w_dot / (2 * c) + c * s_x * speed * w
    drag = 0.5 * P.r * s_x * w**2
    peak = max(np.max(abs(turn - drag)), np.max(abs(turn + drag)))
    assert offset_response_peak(P, E, omega, h0, speed) == pytest.approx(peak, rel=2e-3)


@pytest.mark.parametrize('limit', [200.0, 50.0, 20.0, 5.0])
def test_offset_response_on_the_plant_stays_within_the_share(limit: float) -> None:
    """The closed loop on the plant (the paper's law with the designed gains, no torque
    limit in the way): an offset of the design size at speed costs at most the distance
    loop's share of the budget, and uses most of it (the fastest such pole)."""
    g = design(torque_limit=limit, traction_mu=100.0, max_speed=2.0, period=0.001)
    assert g.omega_limit == 'torque'
    config = ControllerConfig(
        gains=Gains(k_p=g.k_p, k_d=g.k_d, k_v=g.k_v, speed_accel_max=g.speed_accel_max),
        law=LawConfig(law='paper'), torque_limit=1e6, speed_plan=False, stop_at_end=False,
        max_speed=2.0)
    # P_l 5 cm left of the line, heading along it, at the speed asked for
    trace = closed_loop.run(LINE, config, initial_pose=(0.0, 0.05, 0.0), initial_speed=1.0,
                            desired_speed=1.0, duration=8.0 / g.omega, period=0.001)
    share = 0.5 * 0.6 * g.budget
    peak = float(np.max(np.abs(trace.tau)))
    assert peak <= share * 1.03
    assert peak >= share * 0.9
    assert abs(trace.h1[-1]) < 0.05 * 0.05


def test_poles_shrink_with_the_torque_limit() -> None:
    omegas = [design(torque_limit=t, traction_mu=100.0, period=1e-4).omega
              for t in (200.0, 50.0, 20.0, 5.0)]
    assert all(a > b for a, b in itertools.pairwise(omegas))
    # the torque bound is omega^2 proportional to the budget (peak at t = 0 here)
    assert omegas[0] ** 2 / omegas[1] ** 2 == pytest.approx(4.0, rel=1e-6)
    a = [design(torque_limit=t, traction_mu=100.0).speed_accel_max for t in (200.0, 20.0)]
    assert a[0] == pytest.approx(10.0 * a[1])


def test_traction_binds_below_the_motor_limit() -> None:
    at_200, at_20 = design(torque_limit=200.0), design(torque_limit=20.0)
    assert at_200 == at_20                      # both limited by mu N r = 16.9 N m
    assert design(torque_limit=10.0).omega < at_20.omega


@pytest.mark.parametrize('period', [0.001, 0.01, 0.02, 0.05, 0.1])
def test_period_bound(period: float) -> None:
    g = design(torque_limit=1e4, traction_mu=100.0, period=period)
    assert g.omega * period <= PERIOD_MARGIN + 1e-12
    assert g.k_v * period <= PERIOD_MARGIN + 1e-12
    assert g.k_p == pytest.approx(g.omega**2) and g.k_d == pytest.approx(2.0 * g.omega)
    if period >= 0.02:
        assert g.omega_limit == 'period'


def test_noise_torque_stays_within_its_share() -> None:
    """Monte Carlo: the distance loop's torque from the measured noise of ``h_1`` and
    ``h_1'`` (and the speed loop's from the speed noise) has a standard deviation within
    NOISE_SHARE of the loop's share."""
    noise = SensorNoise(position=0.01, yaw=0.01, linear=0.05, angular=0.05)
    quiet, g = design(), design(noise=noise)
    assert g.omega < quiet.omega and g.omega_limit == 'noise'
    assert g.k_v < quiet.k_v and g.k_v_limit == 'noise'
    rng = np.random.default_rng(1)
    n = 200_000
    # h_1 = n . (P_o + e X - path): position noise along n and e times the yaw noise
    n_h = rng.normal(0, noise.position, n) + E * rng.normal(0, noise.yaw, n)
    # h_1' = n . P_l' = v sin(psi) + e w cos(psi) at psi = 0: e w noise and v times yaw noise
    n_hd = E * rng.normal(0, noise.angular, n) + 6.0 * rng.normal(0, noise.yaw, n)
    tau = (H11 - H12) / (2 * P.c * E) * (g.k_p * n_h + g.k_d * n_hd)
    share = 0.5 * 0.6 * g.budget
    assert np.std(tau) <= NOISE_SHARE * share * 1.02
    tau_v = (H11 + H12) / P.r * g.k_v * rng.normal(0, noise.linear, n)
    assert np.std(tau_v) == pytest.approx(NOISE_SHARE * share, rel=0.02)


def test_acceleration_from_rest_is_torque_limited() -> None:
    """From rest the speed loop accelerates at a_max (the torque share), not as
    ``k_v (v_d - v)``: the speed grows at a_max until near v_d, the wheel torque within the
    share, and 95 % of v_d comes in v_d / a_max plus a few 1 / k_v (the paper's k_v = 1: 3 s)."""
    g = design(torque_limit=20.0, traction_mu=100.0)
    config = ControllerConfig(
        gains=Gains(k_p=g.k_p, k_d=g.k_d, k_v=g.k_v, speed_accel_max=g.speed_accel_max),
        law=LawConfig(law='paper'), torque_limit=1e6, speed_plan=False, stop_at_end=False)
    trace = closed_loop.run(LINE, config, desired_speed=1.0, duration=3.0, period=0.001)
    ramp = trace.t <= 0.3
    assert np.polyfit(trace.t[ramp], trace.v[ramp], 1)[0] == pytest.approx(g.speed_accel_max,
                                                                            rel=0.01)
    assert np.max(np.abs(trace.tau)) <= 0.5 * 0.6 * g.budget * 1.001
    t95 = trace.t[np.argmax(trace.v >= 0.95)]
    assert t95 <= 1.0 / g.speed_accel_max + 0.1
    paper = ControllerConfig(law=LawConfig(law='paper'), speed_plan=False, stop_at_end=False)
    slow = closed_loop.run(LINE, paper, desired_speed=1.0, duration=3.0, period=0.001)
    assert slow.t[np.argmax(slow.v >= 0.95)] > 2.9


def test_explicit_gains_win() -> None:
    g = design()
    default = Gains()
    given = Gains(k_p=7.0)
    out = resolve(given, default, g)
    assert out.k_p == 7.0
    assert (out.k_d, out.k_v, out.speed_accel_max) == (g.k_d, g.k_v, g.speed_accel_max)
    assert out.k_heading_p == default.k_heading_p


@pytest.mark.parametrize('bad', [dict(period=0.0), dict(offset=-1.0), dict(max_speed=math.nan),
                                 dict(torque_fraction=1.5), dict(traction_mu=0.0)])
def test_bad_input_is_refused(bad: dict) -> None:
    with pytest.raises(ValueError):
        design(**bad)
    with pytest.raises(ValueError):
        SensorNoise(position=-1.0)


# --- the controller's parameters --------------------------------------------------------------

def _config(**changes: object) -> ControllerConfig:
    from dpf_control.core.nodes.controller_params import DEFAULTS, config_from_values
    values = dict(DEFAULTS)
    values.update(changes)
    return config_from_values(values)


def test_parameters_default_to_auto_and_paper_keeps_the_papers_gains() -> None:
    auto = _config()
    g = design()
    assert (auto.gains.k_p, auto.gains.k_d, auto.gains.k_v, auto.gains.speed_accel_max) == (
        g.k_p, g.k_d, g.k_v, g.speed_accel_max)
    assert auto.gains.k_heading_p == Gains().k_heading_p
    assert _config(gains='paper').gains == Gains()
    with pytest.raises(ValueError, match='gains must be one of'):
        _config(gains='fast')


def test_explicit_parameters_win_and_changes_recompute() -> None:
    from dpf_control.core.nodes.controller_params import DEFAULTS, changed_config
    mine = _config(k_p=9.0, speed_accel_max=1.0)
    assert (mine.gains.k_p, mine.gains.speed_accel_max) == (9.0, 1.0)
    assert mine.gains.k_d == design().k_d
    # the parameter change path: a lower torque limit gives slower poles
    values = dict(DEFAULTS)
    _, before = changed_config(values, {})
    _, after = changed_config(values, {'torque_limit': 5.0})
    assert after.gains.k_p < before.gains.k_p
    assert after.gains.k_p == pytest.approx(design(torque_limit=5.0).k_p)
    _, slow = changed_config(values, {'gains.period': 0.05})
    assert slow.gains.k_d == pytest.approx(2.0 * PERIOD_MARGIN / 0.05)
    _, told = changed_config(values, {'gains.noise_position': 0.05})
    assert told.gains.k_p < before.gains.k_p


def test_a_scenario_tells_auto_its_period_and_noise() -> None:
    from dpf_control.analysis.compare import Case, ControllerSpec, case_config
    from dpf_control.analysis.scenario import load_runs
    base = {'name': 's', 'path': 'line 5', 'desired_speed': 1.0, 'duration': 2.0}
    (run,) = load_runs({**base, 'control_period': 0.04, 'noise': {'position': 0.05}})
    assert run.controller == {'gains.period': 0.04, 'gains.noise_position': 0.05}
    config = case_config(Case('s', run), ControllerSpec('default', {}))
    assert config.gains.k_d == pytest.approx(
        design(period=0.04, noise=SensorNoise(position=0.05)).k_d)
    # its own setting wins; the defaults add nothing
    (own,) = load_runs({**base, 'control_period': 0.04, 'controller': {'gains.period': 0.02}})
    assert own.controller == {'gains.period': 0.02}
    (plain,) = load_runs(base)
    assert plain.controller == {}


def test_schedule_bounds_the_distance_demand_and_keeps_the_damping_ratio() -> None:
    """Beyond the offset where ``k_p |h_1|`` reaches ``distance_accel_max`` the stiffness is
    ``distance_accel_max / |h_1|`` and ``k_d`` follows with ``zeta`` kept; within it, and
    with the paper's ``.inf``, the law is eq. (32) unchanged."""
    from dpf_control.core.law import control_step
    from dpf_control.core.law.ops import FLOAT_OPS
    g = design()
    gains = Gains(k_p=g.k_p, k_d=g.k_d, k_v=g.k_v, speed_accel_max=g.speed_accel_max,
                  distance_accel_max=g.distance_accel_max)
    k = control_step.loop_constants(lambda fn: fn(ControllerConfig(gains=gains)))
    paper = control_step.loop_constants(lambda fn: fn(ControllerConfig()))
    for h in (0.5, -2.0, 8.0):
        w1 = control_step.distance_command(k, h, 0.0, 6.0, FLOAT_OPS)
        assert w1 == pytest.approx(-math.copysign(g.distance_accel_max, h))
        k_p = g.distance_accel_max / abs(h)
        damping = control_step.distance_command(k, h, 0.1, 6.0, FLOAT_OPS) - w1
        assert damping / -0.1 == pytest.approx(2.0 * math.sqrt(k_p))     # zeta = 1 kept
    small = 0.02      # within the design offset of 5 cm
    assert control_step.distance_command(k, small, 0.1, 1.0, FLOAT_OPS) == (
        -g.k_d * 0.1 - g.k_p * small)
    assert control_step.distance_command(paper, 3.0, 0.1, 1.0, FLOAT_OPS) == (
        -2.5 * 0.1 - 1.0 * min(3.0, 2.5 * 1.0 * math.sin(math.radians(45.0))))


def test_a_robot_meeting_the_path_near_its_end_reaches_the_end() -> None:
    """3 m off a line, 1 m before its end, facing it (gains: auto): the schedule keeps the
    approach within the torque share and the robot reaches the last point and stops there."""
    config = _config()
    path = GeometricPath([Line((0.0, 0.0), (10.0, 0.0))])
    trace = closed_loop.run(path, config, initial_pose=(9.0, -3.0, math.pi / 2),
                            desired_speed=1.0, duration=30.0)
    assert trace.finished[-1]
    assert abs(trace.h1[-1]) < 0.01
    assert np.max(np.abs(trace.tau)) < config.torque_limit     # never at the limit
