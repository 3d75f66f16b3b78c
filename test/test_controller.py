"""Closed-loop behaviour of the core controller on the core simulator (no ROS)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dpf_control.core.law.controller import Controller, ControllerConfig, Gains
from dpf_control.core.law.regime import Regime
from dpf_control.core.law.robust import LawConfig
from dpf_control.core.loop import closed_loop
from dpf_control.core.paths.geometry import Arc, Line
from dpf_control.core.paths.path import GeometricPath
from dpf_sim.params import RobotParams

P = RobotParams()
PAPER_LAW = LawConfig(law='paper')
LINE_YX = GeometricPath([Line((0.0, 0.0), (200.0, 200.0))])            # y = x, section 3.2
CIRCLE = GeometricPath([Arc((20.0, 20.0), 10.0, 0.0, 2 * math.pi)])     # section 3.3.1, CCW


def pose_for_pl(x_l: float, y_l: float, yaw: float, L: float = 0.0) -> tuple[float, float, float]:
    """base_link pose that puts P_l at ``(x_l, y_l)``."""
    e = P.d + L
    return x_l - e * math.cos(yaw), y_l - e * math.sin(yaw), yaw


def analytic_second_order(t: np.ndarray, y0: float, yd0: float, k_p: float, k_d: float
                          ) -> np.ndarray:
    """Solution of ``y'' + k_d y' + k_p y = 0`` (distinct real roots)."""
    disc = math.sqrt(k_d**2 - 4 * k_p)
    s1, s2 = (-k_d + disc) / 2, (-k_d - disc) / 2
    c2 = (yd0 - s1 * y0) / (s2 - s1)
    c1 = y0 - c2
    return c1 * np.exp(s1 * t) + c2 * np.exp(s2 * t)


def no_stop(**kw: object) -> ControllerConfig:
    return ControllerConfig(stop_at_end=False, **kw)  # type: ignore[arg-type]


def test_line_distance_and_speed_follow_the_linear_responses() -> None:
    cfg = no_stop()
    trace = closed_loop.run(LINE_YX, cfg, initial_pose=pose_for_pl(0.8, 0.2, 0.0),
                            desired_speed=1.414, duration=8.0, period=0.001)
    g = cfg.gains
    h0 = (0.2 - 0.8) / math.sqrt(2)  # eq. (30): h_1 = (y_l - x_l)/sqrt(2)
    assert trace.h1[0] == pytest.approx(h0, abs=1e-12)
    expected = analytic_second_order(trace.t, h0, 0.0, g.k_p, g.k_d)
    assert np.max(np.abs(trace.h1 - expected)) < 2e-3
    speed = 1.414 * (1 - np.exp(-g.k_v * trace.t))
    assert np.max(np.abs(trace.v - speed)) < 2e-3
    assert set(trace.regime) == {Regime.FOLLOW}


def test_circle_distance_follows_the_linear_response_from_its_initial_rate() -> None:
    cfg = no_stop()
    trace = closed_loop.run(CIRCLE, cfg, initial_pose=pose_for_pl(30.0, 15.0, 0.0),
                            initial_speed=5.0, desired_speed=1.414, duration=8.0, period=0.001)
    g = cfg.gains
    # our sign: left of a CCW circle (inside) is positive, h = R - rho (eq. 27 negated)
    h0 = 10.0 - math.hypot(10.0, -5.0)
    assert trace.h1[0] == pytest.approx(h0, abs=1e-12)
    expected = analytic_second_order(trace.t, h0, trace.h1_dot[0], g.k_p, g.k_d)
    assert abs(trace.h1_dot[0]) > 1.0          # it starts moving away from the circle
    assert np.max(np.abs(trace.h1 - expected)) < 5e-3
    speed = 1.414 + (5.0 - 1.414) * np.exp(-g.k_v * trace.t)
    assert np.max(np.abs(trace.v - speed)) < 5e-3
    assert set(trace.regime) == {Regime.FOLLOW}


def largest_drop(v: np.ndarray) -> float:
    """Largest fall of the speed below an earlier value (0 for a non-decreasing history)."""
    return float(np.max(np.maximum.accumulate(v) - v))


@pytest.mark.parametrize('heading_deg', [180.0, 225.0])
def test_trajectory_tracking_stops_and_goes_path_following_does_not(heading_deg: float) -> None:
    """Section 3.2, Fig. 5: forward speed of P_o, P_l from (0.8, 0.2) at rest, y = x.

    Facing away from the direction of the line, the tracker (reference ``x_d = y_d = t``)
    first drives P_o backwards, stops and then goes forwards; path following turns first and
    its forward speed never falls.
    """
    start = pose_for_pl(0.8, 0.2, math.radians(heading_deg))
    pf = closed_loop.run(LINE_YX, no_stop(law=PAPER_LAW), initial_pose=start,
                         desired_speed=1.414, duration=15.0, period=0.01)
    tt = closed_loop.run(LINE_YX, no_stop(mode='trajectory_tracking', law=PAPER_LAW),
                         initial_pose=start,
                         desired_speed=1.414, duration=15.0, period=0.01)
    assert np.min(tt.v) < -0.1                    # goes the wrong way ...
    assert largest_drop(tt.v) > 0.1
    assert tt.v[-1] == pytest.approx(1.414, abs=1e-2)   # ... stops and goes
    assert np.min(pf.v) > -1e-3                   # never backwards
    assert largest_drop(pf.v) < 1e-2              # never decelerates
    assert pf.v[-1] == pytest.approx(1.414, abs=2e-2)
    # both reach the line
    assert abs(pf.h1[-1]) < 0.01
    assert abs(LINE_YX.closest(tt.x[-1] + P.d * math.cos(tt.yaw[-1]),
                               tt.y[-1] + P.d * math.sin(tt.yaw[-1]))[1].distance) < 0.01


def test_path_following_speed_is_first_order_from_the_paper_start() -> None:
    start = pose_for_pl(0.8, 0.2, 0.0)
    pf = closed_loop.run(LINE_YX, no_stop(), initial_pose=start, desired_speed=1.414,
                         duration=10.0, period=0.01)
    assert np.all(np.diff(pf.v) >= -1e-9)
    assert np.max(np.abs(pf.v - 1.414 * (1 - np.exp(-pf.t)))) < 0.01


def progress(path: GeometricPath, trace: closed_loop.Trace, L: float = 0.0) -> np.ndarray:
    e = P.d + L
    out = []
    index = 0
    for x, y, yaw in zip(trace.x, trace.y, trace.yaw, strict=True):
        index, proj = path.locate(x + e * math.cos(yaw), y + e * math.sin(yaw), index)
        out.append(path.offsets[index] + proj.s)
    return np.array(out)


@pytest.mark.parametrize('heading_deg', [-26.6, 153.4, 180.0 + 63.4, 90.0])
def test_circle_from_singular_and_backward_headings(heading_deg: float) -> None:
    """The paper's singular headings (-26.6, 153.4 deg), facing backwards, and facing away."""
    cfg = no_stop()
    trace = closed_loop.run(CIRCLE, cfg, initial_pose=pose_for_pl(30.0, 15.0,
                                                                  math.radians(heading_deg)),
                            initial_speed=5.0, desired_speed=1.414, duration=40.0, period=0.01)
    assert np.all(np.isfinite(trace.tau))
    assert np.max(np.abs(trace.tau)) <= cfg.torque_limit + 1e-9
    tail = trace.t > 30.0
    assert np.max(np.abs(trace.h1[tail])) < 0.05
    assert np.all(trace.v[tail] > 1.3)
    # travels counter-clockwise (the arc's direction): the angle about the centre increases
    ang = np.unwrap(np.arctan2(trace.y[tail] - 20, trace.x[tail] - 20))
    assert np.all(np.diff(ang) > 0)


def test_line_from_facing_backwards_turns_and_goes_the_right_way() -> None:
    cfg = no_stop()
    path = GeometricPath([Line((0.0, 0.0), (50.0, 0.0))])
    trace = closed_loop.run(path, cfg, initial_pose=(2.0, 1.0, math.pi), initial_speed=1.0,
                            desired_speed=1.0, duration=25.0, period=0.01)
    assert Regime.ALIGN in trace.regime
    assert np.all(np.isfinite(trace.tau))
    s = progress(path, trace)
    assert s[-1] > s[0] + 10.0
    tail = trace.t > 20.0
    assert np.max(np.abs(trace.h1[tail])) < 0.05
    assert np.all(np.abs(np.cos(trace.yaw[tail]) - 1.0) < 0.01)


def test_mixed_path_stops_at_its_end() -> None:
    segs = [Line((0.0, 0.0), (5.0, 0.0)),
            Arc((5.0, 3.0), 3.0, -math.pi / 2, math.pi / 2),
            Line((8.0, 3.0), (8.0, 7.0)),
            Arc((10.0, 7.0), 2.0, math.pi, -math.pi / 2)]
    path = GeometricPath(segs)
    cfg = ControllerConfig()
    trace = closed_loop.run(path, cfg, initial_pose=(-1.0, 0.5, 0.0), desired_speed=1.0,
                            duration=40.0, period=0.01)
    end = path.end
    pl_x = trace.x + P.d * np.cos(trace.yaw)
    pl_y = trace.y + P.d * np.sin(trace.yaw)
    assert math.hypot(pl_x[-1] - end[0], pl_y[-1] - end[1]) < 0.05
    assert abs(trace.v[-1]) < 0.01
    assert trace.finished[-1]
    assert sorted(set(trace.segment)) == [0, 1, 2, 3]
    settled = trace.t > 8.0
    assert np.max(np.abs(trace.h1[settled])) < 0.05
    # no overshoot of the end along the last segment's direction
    assert np.max(progress(path, trace)) < path.length + 0.02


def test_reverse_motion_with_l_behind_p_o() -> None:
    L = -0.8  # L < -d: P_l behind the axle
    cfg = no_stop(L=L)
    path = GeometricPath([Line((0.0, 0.0), (-40.0, 0.0))])   # travelled in -x, robot faces +x
    trace = closed_loop.run(path, cfg, initial_pose=(0.0, 0.5, 0.0), desired_speed=-1.0,
                            duration=20.0, period=0.01)
    assert np.all(np.isfinite(trace.tau))
    assert trace.v[-1] == pytest.approx(-1.0, abs=0.01)
    assert abs(trace.h1[-1]) < 0.01
    assert np.cos(trace.yaw[-1]) > 0.99             # still facing +x: driving backwards


def test_l_equal_minus_d_is_refused() -> None:
    with pytest.raises(ValueError, match='singular'):
        ControllerConfig(L=-P.d)
    with pytest.raises(ValueError, match='gain k_p'):
        Gains(k_p=0.0)
    with pytest.raises(ValueError, match='mode'):
        ControllerConfig(mode='pure_pursuit')


def test_torque_limit_and_max_speed_are_respected() -> None:
    cfg = no_stop(torque_limit=3.0, max_speed=1.0)
    trace = closed_loop.run(CIRCLE, cfg, initial_pose=pose_for_pl(30.0, 15.0, 0.0),
                            initial_speed=0.0, desired_speed=4.0, duration=30.0, period=0.01)
    assert np.max(np.abs(trace.tau)) <= 3.0 + 1e-9
    assert trace.v[-1] == pytest.approx(1.0, abs=0.02)


def test_modelling_error_line_converges_circle_keeps_small_offset() -> None:
    """Section 3.3.2 with the paper's law: plant masses twice the model's."""
    plant = P.with_mass_factors(2.0, 2.0)
    line = closed_loop.run(LINE_YX, no_stop(law=PAPER_LAW), plant_params=plant,
                           initial_pose=pose_for_pl(0.8, 0.2, 0.0), desired_speed=1.414,
                           duration=20.0, period=0.01)
    assert abs(line.h1[-1]) < 0.01
    circle = closed_loop.run(CIRCLE, no_stop(law=PAPER_LAW), plant_params=plant,
                             initial_pose=pose_for_pl(30.0, 15.0, 0.0), initial_speed=5.0,
                             desired_speed=1.414, duration=60.0, period=0.01)
    tail = circle.h1[circle.t > 40.0]
    assert 1e-4 < np.mean(np.abs(tail)) < 0.1       # a small constant offset
    assert np.ptp(tail) < 0.01


def test_idle_without_path_and_no_nan_on_bad_measurement() -> None:
    ctl = Controller()
    out = ctl.step(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    assert out.regime == Regime.IDLE and out.tau_r == 0.0 and out.tau_l == 0.0
    ctl.set_path(LINE_YX, 0.0, 0.0, 0.0)
    for bad in range(7):                 # NaN or inf in each of t, x, y, phi, v, w, v_d
        args = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
        args[bad] = math.nan if bad % 2 else -math.inf
        out = ctl.step(*args)
        assert (out.tau_r, out.tau_l) == (0.0, 0.0) and out.regime == Regime.INVALID, bad
        assert not out.saturated and not out.finished, bad
    out = ctl.step(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)     # a good measurement: control again
    assert out.regime != Regime.INVALID and (out.tau_r, out.tau_l) != (0.0, 0.0)


def test_nan_in_one_torque_gives_zero_torques(monkeypatch) -> None:
    from dpf_control.core.law import control_step
    ctl = Controller(ControllerConfig(law=PAPER_LAW))
    ctl.set_path(LINE_YX, 0.0, 0.0, 0.0)
    monkeypatch.setattr(control_step, 'computed_torque', lambda *_args: (1.0, math.nan))
    out = ctl.step(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    assert (out.tau_r, out.tau_l) == (0.0, 0.0) and out.saturated


def test_a_singular_decoupling_matrix_gives_zero_torque_not_an_exception(monkeypatch) -> None:
    from dpf_control.core.law import control_step
    from dpf_control.core.law.decoupling import SingularError

    def singular(*_args, **_kw):
        raise SingularError('det = 0')

    monkeypatch.setattr(control_step, 'solve2_terms', singular)
    ctl = Controller()
    ctl.set_path(LINE_YX, 0.0, 0.0, 0.0)
    out = ctl.step(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    assert (out.tau_r, out.tau_l) == (0.0, 0.0) and out.regime == Regime.SINGULAR
