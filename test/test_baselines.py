"""The velocity-level peers (Regulated Pure Pursuit, Stanley, wheel PI) on simple cases.

The comparison in ``dpf_compare`` is only worth something if the peers work: each must converge
to a line from 0.5 m off at 1 m/s and follow an arc, as the literature's versions do.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dpf_control.analysis.metrics import compute_metrics
from dpf_control.core.law.batch_controller import BatchController
from dpf_control.core.law.controller import Controller, ControllerConfig
from dpf_control.core.law.regime import Regime
from dpf_control.core.loop import closed_loop
from dpf_control.core.modes import make_controller, reconfigure, reference_lead
from dpf_control.core.nodes.controller_params import DEFAULTS, config_from_values
from dpf_control.core.paths.pathspec import parse_spec_text
from dpf_control.core.peers.pure_pursuit import RegulatedPurePursuit
from dpf_control.core.peers.stanley import Stanley
from dpf_control.core.peers.velocity_params import PurePursuitParams, VelocityParams, WheelPIParams
from dpf_control.core.peers.wheel_pi import WheelPI, pi_gains
from dpf_sim.model import reduced_inertia
from dpf_sim.params import RobotParams

LINE = parse_spec_text('start 0 0 0; line 20')
LEFT_ARC = parse_spec_text('start 0 0 0; arc 4 180')
RIGHT_ARC = parse_spec_text('start 0 0 0; arc -4 180')
BASELINES = ('regulated_pure_pursuit', 'stanley')


def run_case(mode: str, path, start, speed: float = 1.0, duration: float = 25.0, **cfg):
    config = ControllerConfig(mode=mode, **cfg)
    trace = closed_loop.run(path, config, initial_pose=start, desired_speed=speed,
                            duration=duration, substeps=2)
    lead = reference_lead(config)
    metrics = compute_metrics(trace.t, trace.x, trace.y, trace.yaw, trace.v, trace.w,
                              trace.tau, speed, path, L=lead - config.model.d)
    return trace, metrics


@pytest.mark.parametrize('mode', BASELINES)
def test_converges_to_a_line_from_half_a_metre_at_1_m_s(mode: str) -> None:
    trace, m = run_case(mode, LINE, (0.0, 0.5, 0.0))
    assert m.time_to_5cm < 5.0            # settles into 5 cm quickly ...
    assert m.time_to_1cm < 8.0            # ... and into 1 cm
    assert m.cte_max_converged < 0.05
    assert m.end_reached                  # stops at the end of the path
    cruise = (trace.t > 6.0) & (trace.t < 15.0)
    assert np.max(np.abs(trace.v[cruise] - 1.0)) < 0.05   # at the desired speed meanwhile
    assert np.all(np.isfinite(trace.tau))
    assert np.max(np.abs(trace.tau)) <= 200.0 + 1e-9


@pytest.mark.parametrize('mode', BASELINES)
@pytest.mark.parametrize('path', [LEFT_ARC, RIGHT_ARC], ids=['left', 'right'])
def test_follows_an_arc(mode: str, path) -> None:
    _, m = run_case(mode, path, (0.0, 0.3, 0.0), duration=20.0)
    assert m.time_to_5cm < 6.0
    assert m.cte_max_converged < 0.05
    assert m.end_reached


def test_pure_pursuit_rotates_in_place_when_facing_away() -> None:
    trace, m = run_case('regulated_pure_pursuit', LINE, (0.0, 0.0, math.pi))
    assert trace.regime[1] == Regime.ROTATE
    turning = np.array([r == Regime.ROTATE for r in trace.regime])
    assert np.max(np.abs(trace.v[turning])) < 0.1          # turns on the spot
    assert trace.t[np.nonzero(turning)[0][-1]] < 3.0        # half a turn at about 1.8 rad/s
    assert m.end_reached


def test_pure_pursuit_lookahead_scales_with_speed_and_is_clamped() -> None:
    rpp = RegulatedPurePursuit(ControllerConfig(mode='regulated_pure_pursuit'))
    p = PurePursuitParams()
    assert rpp.lookahead(0.0) == pytest.approx(p.min_lookahead_dist)
    assert rpp.lookahead(0.8) == pytest.approx(0.8 * p.lookahead_time)
    assert rpp.lookahead(-0.8) == pytest.approx(0.8 * p.lookahead_time)
    assert rpp.lookahead(5.0) == pytest.approx(p.max_lookahead_dist)


def test_pure_pursuit_carrot_is_on_the_path_at_the_lookahead_distance() -> None:
    rpp = RegulatedPurePursuit(ControllerConfig(mode='regulated_pure_pursuit'))
    rpp.set_path(LINE, 2.0, 0.5, 0.0)
    x, y, is_end = rpp.carrot(2.0, 0.5, 2.0, 1.3)
    assert y == pytest.approx(0.0, abs=1e-12)
    assert math.hypot(x - 2.0, y - 0.5) == pytest.approx(1.3, abs=1e-4)
    assert x > 2.0 and not is_end
    x, y, is_end = rpp.carrot(19.5, 0.0, 19.5, 1.3)       # less than L_d left: the end
    assert (x, y, is_end) == (pytest.approx(20.0), pytest.approx(0.0), True)


def test_pure_pursuit_regulates_speed_on_a_tight_arc_and_near_the_end() -> None:
    tight = parse_spec_text('start 0 0 0; arc 1 270')
    trace, _ = run_case('regulated_pure_pursuit', tight, (0.0, 0.0, 0.0), speed=1.0,
                        duration=12.0)
    # R = 1 m < R_min = 1.8 m: v = v_d (1 - (1.8 - R) / 1.8) = 0.56 m/s, above min speed 0.5
    middle = (trace.t > 3.0) & (trace.t < 5.0)
    assert np.all(trace.v[middle] < 0.7)
    assert np.all(trace.v[middle] > 0.45)
    trace, _ = run_case('regulated_pure_pursuit', LINE, (0.0, 0.0, 0.0), speed=1.0)
    s_left = 20.0 - trace.x
    approach = (s_left < 1.0) & (s_left > 0.3)
    # approach scaling: v <= v_d |P_o - end| / 1.2 m (plus the wheel loop's lag)
    assert np.all(trace.v[approach] <= s_left[approach] / 1.2 + 0.1)


def test_stanley_command_is_the_steering_law() -> None:
    cfg = ControllerConfig(mode='stanley', stop_at_end=False)
    law = Stanley(cfg)
    law.set_path(LINE, 0.0, 0.5, 0.1)
    cmd = law.command(0.0, 0.5, 0.1, 0.8, 0.0, 1.0, 0.01)
    lead = cfg.model.d
    e = 0.5 + lead * math.sin(0.1)                 # front point's cross-track error
    delta = -0.1 - math.atan(2.5 * e / (1.0 + 0.8))
    assert cmd.h == pytest.approx(e)
    assert cmd.v == 1.0
    assert cmd.w == pytest.approx(1.0 * math.tan(delta) / lead)
    far = law.command(0.0, 5.0, 0.0, 1.0, 0.0, 1.0, 0.01)   # the steering angle is clamped
    assert far.w == pytest.approx(math.tan(-1.2) / lead)


def test_wheel_pi_gains_by_pole_placement_and_tracking() -> None:
    model = RobotParams()
    k_p, k_i = pi_gains(model, WheelPIParams(bandwidth=10.0, damping=1.0))
    inertia = reduced_inertia(model)[0]
    # J s^2 + K_p s + K_i = J (s + 10)^2
    assert np.allclose(np.roots([inertia, k_p, k_i]), [-10.0, -10.0], atol=1e-6)
    pi = WheelPI(model, WheelPIParams(), torque_limit=200.0)
    tau_r, tau_l, sat = pi.torques(1.0, 0.0, 0.0, 0.0, 0.0)
    assert (tau_r, tau_l, sat) == (pytest.approx(k_p / model.r), pytest.approx(k_p / model.r),
                                   False)


def test_wheel_pi_holds_its_integrators_while_saturated() -> None:
    pi = WheelPI(RobotParams(), WheelPIParams(), torque_limit=1.0)
    tau_r, tau_l, sat = pi.torques(3.0, 1.0, 0.0, 0.0, 0.01)
    assert sat and max(abs(tau_r), abs(tau_l)) == pytest.approx(1.0)
    assert pi.integral == [0.0, 0.0]
    tau_r2, _, _ = pi.torques(3.0, 1.0, 0.0, 0.0, 0.01)
    assert tau_r2 == pytest.approx(tau_r)            # no wind-up


def test_pi_loop_turns_a_velocity_command_into_that_motion() -> None:
    """Drive the plant with the PI alone: it reaches the commanded (v, w) without offset."""
    from dpf_sim.integrate import Plant
    from dpf_sim.model import forward_speed, state_from_pose, yaw_rate
    from dpf_sim.params import PlantOptions

    model = RobotParams()
    plant = Plant(model, PlantOptions(wheel_friction=0.5))
    pi = WheelPI(model, WheelPIParams(), 200.0)
    x = state_from_pose(0.0, 0.0, 0.0, model)
    for k in range(300):
        v, w = forward_speed(x[5], x[6], model), yaw_rate(x[5], x[6], model)
        tau_r, tau_l, _ = pi.torques(1.0, 0.5, v, w, 0.0 if k == 0 else 0.01)
        x = plant.step(x, (tau_r, tau_l), 0.01, 2)
    assert forward_speed(x[5], x[6], model) == pytest.approx(1.0, abs=1e-3)
    assert yaw_rate(x[5], x[6], model) == pytest.approx(0.5, abs=1e-3)


def test_modes_build_their_controllers_and_keep_the_interface() -> None:
    assert type(make_controller(ControllerConfig())) is Controller
    rpp = make_controller(ControllerConfig(mode='regulated_pure_pursuit'))
    assert type(rpp) is RegulatedPurePursuit
    assert reconfigure(rpp, ControllerConfig(mode='regulated_pure_pursuit', L=0.1)) is rpp
    other = reconfigure(rpp, ControllerConfig(mode='stanley'))
    assert type(other) is Stanley and other.path is None
    out = other.step(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    assert out.regime == Regime.IDLE and (out.tau_r, out.tau_l) == (0.0, 0.0)
    other.set_path(LINE, 0.0, 0.0, 0.0)
    bad = other.step(0.0, math.nan, 0.0, 0.0, 0.0, 0.0, 1.0)
    assert bad.regime == Regime.INVALID and (bad.tau_r, bad.tau_l) == (0.0, 0.0)


def test_dynamic_batch_core_refuses_the_velocity_modes() -> None:
    with pytest.raises(ValueError, match='BatchVelocityController'):
        BatchController(LINE, ControllerConfig(mode='stanley'), 2)


def test_parameters_reach_the_laws_and_bad_values_are_refused() -> None:
    values = dict(DEFAULTS)
    values.update({'mode': 'stanley', 'stanley.k': 1.5, 'wheel_pi.bandwidth': 20.0})
    cfg = config_from_values(values)
    assert cfg.velocity.stanley.k == 1.5 and cfg.velocity.wheel_pi.bandwidth == 20.0
    assert config_from_values({**values, 'mode': 'path_following'}).velocity == cfg.velocity
    for name, value, match in (('stanley.k', -1.0, r'stanley: k must be in \(0, 1000\]'),
                               ('rpp.lookahead_time', math.nan, 'lookahead_time must be in'),
                               ('rpp.allow_reversing', 'yes', 'true or false'),
                               ('rpp.allow_reversing', True, 'cannot both'),
                               ('stanley.max_steer', 2.0, 'max_steer must be in'),
                               ('stanley.max_steer', math.pi / 2, 'below pi/2')):
        with pytest.raises(ValueError, match=match):
            config_from_values({**values, name: value})
    assert VelocityParams().rpp.allow_reversing is False


def test_pure_pursuit_reverses_where_nav2_allows_it() -> None:
    values = dict(DEFAULTS)
    values.update({'mode': 'regulated_pure_pursuit', 'rpp.allow_reversing': True,
                   'rpp.use_rotate_to_heading': False, 'L': -0.6})
    cfg = config_from_values(values)
    back = parse_spec_text('start 0 0 180; line 10')          # the path runs behind the robot
    trace = closed_loop.run(back, cfg, initial_pose=(0.0, 0.3, 0.0), desired_speed=-1.0,
                            duration=15.0, substeps=2)
    assert np.min(trace.v) < -0.9                  # drives backwards along it
    assert abs(trace.y[-1]) < 0.05 and trace.x[-1] == pytest.approx(-10.0, abs=0.05)
