"""The torque-limited speed plan: its bounds against the model's torques, the plan itself, and
the closed loop it gives on tight arcs with weak motors (scalar, batch)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dpf_control.core.law.controller import Controller, ControllerConfig, speed_plan_for
from dpf_control.core.law.speed_plan import (
    TorqueModel,
    jump_speed_limit,
    plan_speed,
    steady_speed_limit,
)
from dpf_control.core.loop import closed_loop
from dpf_control.core.loop.batch import run_batch
from dpf_control.core.paths.geometry import Line
from dpf_control.core.paths.path import GeometricPath, circle
from dpf_control.core.paths.pathspec import parse_spec_text
from dpf_sim.model import reduced_bias, wheel_rates
from dpf_sim.params import PlantOptions, RobotParams

P = RobotParams()
E = P.d   # L = 0
# 6 m lines between tight arcs: a left R = 0.5 m quarter turn, a right R = 0.6 m half turn
TIGHT = parse_spec_text('start 0 0 0; line 6; arc 0.5 90; line 6; arc -0.6 180; line 6')
# an S-bend of two R = 0.5 m arcs (a curvature jump of 4 1/m), then a line and a R = 0.6 arc
S_BEND = parse_spec_text('start 0 0 0; line 6; arc 0.5 90; arc -0.5 90; line 6; arc 0.6 90; '
                         'line 6')


def steady_torque(v: float, k: float, p: RobotParams = P, e: float = E) -> np.ndarray:
    """Wheel torques for steady turning of P_l = P_o + e X on a circle of curvature k at
    forward speed v: the rigid body turns about a centre sqrt(R^2 - e^2) beside P_o, so
    w = v / sqrt(R^2 - e^2), and tau = C(nu) (no acceleration) from dpf_sim.model."""
    radius = 1.0 / abs(k)
    w = math.copysign(v / math.sqrt(radius**2 - e**2), k)
    return np.array(reduced_bias(*wheel_rates(v, w, p), p))


# --- the bounds against the model ------------------------------------------------------------

@pytest.mark.parametrize('radius', [0.5, 0.6, 1.0, 1.5, -0.5])
@pytest.mark.parametrize('limit', [15.0, 20.0])
def test_steady_arc_bound_is_where_the_turning_torque_meets_the_budget(radius, limit) -> None:
    tm = TorqueModel(P, E, limit, margin=0.8)
    v = steady_speed_limit(1.0 / radius, tm)
    assert v < tm.max_speed
    assert np.max(np.abs(steady_torque(v, 1.0 / radius))) == pytest.approx(0.8 * limit,
                                                                          rel=1e-9)


def test_predicted_torques_are_the_commanded_ones_through_jumps() -> None:
    """At constant speed through line -> R 0.5 left -> R 0.5 right -> line (no torque limit),
    the plan's torque model (nominal heading transient after each curvature jump, alpha x)
    predicts what the controller commands, step by step, jumps included."""
    path = parse_spec_text('start 0 0 0; line 3; arc 0.5 180; arc -0.5 90; line 3')
    cfg = ControllerConfig(torque_limit=math.inf, speed_plan=False, stop_at_end=False)
    trace = closed_loop.run(path, cfg, initial_speed=1.0, desired_speed=1.0, duration=6.0)
    tm = TorqueModel(P, E, 15.0)
    plan = plan_speed(path, tm, resolution=0.005)
    steps = 0
    ctl = Controller(cfg)
    ctl.set_path(path, 0.0, 0.0, 0.0)
    for i in range(len(trace.t)):
        seg = int(trace.segment[i])
        x_l, y_l = (trace.x[i] + E * math.cos(trace.yaw[i]),
                    trace.y[i] + E * math.sin(trace.yaw[i]))
        s = path.segments[seg].project(x_l, y_l).s
        if not (0.0 <= s <= path.segments[seg].length) or trace.t[i] < 0.5 or seg == 3:
            continue
        j = plan.start[seg] + min(int(s * plan.inv_ds[seg]), plan.cells[seg] - 1)
        # the node at or before s; interpolate psi to s
        frac = (s - plan.node_s[j]) * plan.inv_ds[seg]
        psi = plan.psi[j] + frac * (plan.psi[j + 1] - plan.psi[j])
        pred = tm.torques(np.array([psi]), np.array([plan.curvature[j]]),
                          np.array([trace.v[i]]), np.array([0.0]))[:, 0]
        # a few per cent off after a jump: P_l passes the joint within a control period and
        # the distance loop corrects the millimetres this costs (not in the nominal motion)
        assert pred == pytest.approx(trace.tau[i], abs=0.1 + 0.06 * np.max(np.abs(pred)))
        steps += 1
    assert steps > 300
    # the largest torque is right after the jump to the opposite arc, as jump_speed_limit says
    peak = np.max(np.abs(trace.tau), axis=1)
    jump = int(np.argmax(trace.segment == 2))
    assert abs(int(np.argmax(peak)) - jump) <= 2
    # with the speed scaled so the jump needs exactly the budget, the peak is the budget
    v = jump_speed_limit(2.0, -2.0, tm)
    # (the first step after the joint comes up to one period late: a few per cent less)
    assert v * v * peak[jump] == pytest.approx(tm.budget, rel=0.05)


def test_jump_bound_below_the_steady_bound_and_symmetric_in_direction() -> None:
    tm = TorqueModel(P, E, 15.0)
    entry, exit_, reverse = (jump_speed_limit(0.0, 2.0, tm), jump_speed_limit(2.0, 0.0, tm),
                             jump_speed_limit(2.0, -2.0, tm))
    assert reverse < exit_ < entry < steady_speed_limit(2.0, tm)
    assert jump_speed_limit(0.0, -2.0, tm) == pytest.approx(entry, rel=1e-12)


def test_friction_costs_speed_on_a_line() -> None:
    """Viscous wheel friction f_v: cruising needs f_v v / r per wheel, so v <= T r / f_v."""
    line = GeometricPath([Line((0.0, 0.0), (20.0, 0.0))])
    tm = TorqueModel(P, E, 15.0, margin=0.8, viscous_friction=1.0)
    plan = plan_speed(line, tm)
    assert plan.binds
    assert plan.at(10.0) == pytest.approx(12.0 * P.r / 1.0, rel=1e-4)

def test_coulomb_friction_costs_speed_on_an_arc() -> None:
    """Steady on a R = 0.5 m circle with Coulomb friction f_c: the inner (left) wheel runs
    backwards, its friction adds to the turning torque: v^2 |tau_l(1 m/s)| + f_c = T."""
    ring = circle((0.0, 0.0), 0.5)
    tm = TorqueModel(P, E, 15.0, margin=0.8, coulomb_friction=2.0)
    per_unit = abs(steady_torque(1.0, 2.0)[1])
    assert plan_speed(ring, tm).at(2.5) == pytest.approx(math.sqrt((12.0 - 2.0) / per_unit),
                                                          rel=1e-5)


# --- the plan --------------------------------------------------------------------------------

def test_plan_brakes_before_the_arc_and_speeds_up_after_it() -> None:
    tm = TorqueModel(P, E, 15.0, margin=0.8)
    plan = plan_speed(TIGHT, tm)
    arc_start, arc_end = TIGHT.offsets[1], TIGHT.offsets[2]
    entry = plan.at(arc_start)
    assert entry <= jump_speed_limit(0.0, 2.0, tm) + 1e-9
    # braking starts well before the arc; on the arc never above its steady bound
    assert plan.at(arc_start - 2.0) > 2.0 * entry
    s = plan.global_s()
    on_arc = (s > arc_start) & (s < arc_end)
    assert np.all(plan.speed()[on_arc] <= steady_speed_limit(2.0, tm) + 1e-9)
    # back up on the 6 m line between the arcs, above 3 m/s (which the test cases use)
    assert plan.at(0.5 * (TIGHT.offsets[2] + TIGHT.offsets[3])) > 4.0
    # every cell keeps the predicted torques in the budget at both of its ends
    x, u = np.asarray(plan.x), np.asarray(plan.u)
    cell = np.diff(s) > 0.0
    for end in (0, 1):
        nodes = np.flatnonzero(cell) + end
        tau = tm.torques(np.asarray(plan.psi)[nodes], np.asarray(plan.curvature)[nodes],
                         np.sqrt(x[nodes]), u[np.flatnonzero(cell)])
        assert np.max(np.abs(tau)) <= tm.budget * (1.0 + 1e-6)


def test_capping_commutes_with_the_plan() -> None:
    """The plan for a cap v_d is min(v_d, v_lim): a speed change needs no new plan."""
    fast = plan_speed(S_BEND, TorqueModel(P, E, 15.0, max_speed=6.0))
    slow = plan_speed(S_BEND, TorqueModel(P, E, 15.0, max_speed=2.0))
    np.testing.assert_allclose(slow.speed(), np.minimum(2.0, fast.speed()), rtol=1e-9)


def test_paper_paths_at_the_default_limit_do_not_bind() -> None:
    cfg = ControllerConfig()
    for path in (circle((20.0, 20.0), 10.0), GeometricPath([Line((0.0, 0.0), (50.0, 0.0))]),
                 parse_spec_text('start 0 0 0; line 5; arc 3 90; line 4; arc -2 90; line 3; '
                                 'arc 2 -180')):
        plan = speed_plan_for(path, cfg)
        assert plan is not None and not plan.binds


def test_bad_parameters_are_refused() -> None:
    for bad in (0.0, 1.5, math.nan):
        with pytest.raises(ValueError, match='speed_plan_margin'):
            ControllerConfig(speed_plan_margin=bad)
        with pytest.raises(ValueError, match='margin'):
            TorqueModel(P, E, 15.0, margin=bad)
    with pytest.raises(ValueError, match='speed_plan_resolution'):
        ControllerConfig(speed_plan_resolution=0.0)
    with pytest.raises(ValueError, match='resolution'):
        plan_speed(TIGHT, TorqueModel(P, E, 15.0), resolution=-1.0)


def test_plan_follows_configuration_changes() -> None:
    ctl = Controller(ControllerConfig(torque_limit=15.0))
    ctl.set_path(TIGHT, 0.0, 0.0, 0.0)
    first = ctl.speed_plan
    assert first is not None and first.binds
    ctl.configure(ctl.config.with_values(gains=ctl.config.gains))   # nothing the plan uses
    assert ctl.speed_plan is first
    ctl.configure(ctl.config.with_values(torque_limit=30.0))
    assert ctl.speed_plan is not first
    assert ctl.speed_plan.at(TIGHT.offsets[1]) > first.at(TIGHT.offsets[1])
    ctl.configure(ctl.config.with_values(speed_plan=False))
    assert ctl.speed_plan is None


# --- the closed loop -------------------------------------------------------------------------

def lines_longer_than(path: GeometricPath, length: float) -> list[int]:
    """Lines longer than ``length`` but the last (the end stop, critically damped with
    ``k_stop = 1``, peaks at about 2.2 m/s over 6 m whatever the plan)."""
    return [i for i, seg in enumerate(path.segments[:-1])
            if isinstance(seg, Line) and seg.length > length]


def closed_loop_figures(path: GeometricPath, v_d: float, limit: float, *, speed_plan: bool = True,
                        initial_pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
                        initial_speed: float | None = None) -> dict[str, float]:
    """Cross-track error after convergence, share of saturated steps, and the lowest top speed
    over the lines longer than 5 m (each line's highest speed; not the last, it ends in the stop);
    the plant saturates at the controller's limit. The robot starts at ``v_d`` unless told
    (from rest, the first-order speed loop ``k_v = 1`` needs more than the first line)."""
    cfg = ControllerConfig(torque_limit=limit, speed_plan=speed_plan)
    duration = 2.0 * path.length / v_d + 10.0
    trace = closed_loop.run(path, cfg, plant_options=PlantOptions(torque_limit=limit),
                            initial_pose=initial_pose, desired_speed=v_d, duration=duration,
                            initial_speed=v_d if initial_speed is None else initial_speed)
    assert trace.finished[-1]
    x_l = trace.x + E * np.cos(trace.yaw)
    y_l = trace.y + E * np.sin(trace.yaw)
    dist = np.array([abs(path.closest(x, y)[1].distance) for x, y in zip(x_l, y_l, strict=True)])
    converged = int(np.argmax(dist < 0.01))
    peak = np.max(np.abs(trace.tau), axis=1)
    top = min(float(np.max(trace.v[trace.segment == i])) for i in lines_longer_than(path, 5.0))
    return {'cross_track': float(np.max(dist[converged:])),
            'saturated': float(np.mean(peak >= limit * (1.0 - 1e-9))),
            'top_line_speed': top}


CASES = [(path, v_d, limit) for path in ('TIGHT', 'S_BEND') for v_d in (2.0, 3.0)
         for limit in (15.0, 20.0)]


@pytest.mark.parametrize(('name', 'v_d', 'limit'), CASES)
def test_tight_arcs_with_weak_motors_stay_on_the_path(name, v_d, limit) -> None:
    path = {'TIGHT': TIGHT, 'S_BEND': S_BEND}[name]
    got = closed_loop_figures(path, v_d, limit)
    print(f'{name} v_d={v_d} limit={limit}: {got}')
    assert got['cross_track'] < 0.05
    assert got['saturated'] < 0.01
    assert got['top_line_speed'] >= 0.95 * v_d


def test_without_the_plan_the_same_robot_leaves_the_path() -> None:
    got = closed_loop_figures(TIGHT, 3.0, 15.0, speed_plan=False)
    assert got['cross_track'] > 0.3
    assert got['saturated'] > 0.01


def test_converges_from_an_offset_start() -> None:
    got = closed_loop_figures(TIGHT, 3.0, 15.0, initial_pose=(-1.0, 0.4, 0.2), initial_speed=0.0)
    assert got['cross_track'] < 0.05 and got['saturated'] < 0.01


def test_speed_slows_before_the_arc_not_in_it() -> None:
    """Entering the R = 0.5 arc at the jump bound: the speed is down when P_l gets there."""
    cfg = ControllerConfig(torque_limit=15.0)
    trace = closed_loop.run(TIGHT, cfg, plant_options=PlantOptions(torque_limit=15.0),
                            desired_speed=3.0, duration=8.0)
    first = int(np.argmax(trace.segment == 1))
    assert trace.v[first] <= 1.02 * jump_speed_limit(0.0, 2.0, cfg.torque_model())
    assert np.max(trace.v[:first]) > 2.5


def test_reverse_travel_is_planned_too() -> None:
    """L < -d: P_l behind, driving backwards through the tight path."""
    cfg = ControllerConfig(torque_limit=20.0, L=-0.7)
    path = parse_spec_text('start 0 0 0; line 6; arc 0.6 90; line 6')
    trace = closed_loop.run(path, cfg, plant_options=PlantOptions(torque_limit=20.0),
                            initial_pose=(-0.4, 0.0, math.pi), desired_speed=-2.0,
                            duration=20.0)
    assert trace.finished[-1]
    assert np.max(np.abs(trace.h1[trace.t > 1.0])) < 0.05
    assert np.mean(np.max(np.abs(trace.tau), axis=1) >= 20.0 * (1 - 1e-9)) < 0.01
    assert speed_plan_for(path, cfg).binds


def test_batch_equals_scalar_with_binding_plans() -> None:
    """Per-robot limits, L (forward and reverse), plan on and off: run_batch robot by robot is
    closed_loop.run."""
    cfgs = [ControllerConfig(torque_limit=15.0), ControllerConfig(torque_limit=20.0, L=0.2),
            ControllerConfig(torque_limit=15.0, speed_plan=False), ControllerConfig(),
            ControllerConfig(torque_limit=15.0, L=-0.7), ControllerConfig(torque_limit=15.0)]
    poses = [(0.0, 0.0, 0.0), (0.0, 0.3, 0.0), (1.0, -0.2, 0.1), (0.0, 0.0, 0.0),
             (-0.4, 0.0, math.pi), (0.0, 0.0, 0.0)]
    speeds = [3.0, 2.0, 2.0, 3.0, -1.5, 1.5]
    start = [0.0, 0.0, 0.0, 0.0, 0.0, 4.0]     # the last one above v_d and the plan
    options = PlantOptions(torque_limit=15.0)
    result = run_batch(TIGHT, cfgs, initial_poses=poses, desired_speeds=speeds, duration=15.0,
                       initial_speeds=start, plant_options=options, record=range(len(cfgs)))
    for i, cfg in enumerate(cfgs):
        trace = closed_loop.run(TIGHT, cfg, initial_pose=poses[i], desired_speed=speeds[i],
                                initial_speed=start[i], duration=15.0, plant_options=options)
        batch = result.histories[i]
        np.testing.assert_allclose(batch.states, trace.states, rtol=0.0, atol=1e-9)
        np.testing.assert_allclose(batch.tau, trace.tau, rtol=0.0, atol=1e-9)
        assert batch.regime == trace.regime


def run_with_curvature_heuristic(path: GeometricPath, v_d: float, limit: float, r_min: float
                                 ) -> dict[str, float]:
    """Nav2 Regulated Pure Pursuit's speed rule on this controller (plan off): below the
    radius ``r_min`` the speed is ``v_d R / r_min``, ``R`` the radius at the look-ahead point
    (``1.5 s`` of travel, clamped to 0.3-0.9 m, Nav2's defaults)."""
    from dpf_sim.integrate import Plant
    from dpf_sim.model import base_pose, forward_speed, state_from_pose, yaw_rate

    ctl = Controller(ControllerConfig(torque_limit=limit, speed_plan=False))
    plant = Plant(P, PlantOptions(torque_limit=limit))
    x = state_from_pose(0.0, 0.0, 0.0, P, speed=v_d)
    ctl.set_path(path, 0.0, 0.0, 0.0)
    seg, dist, saturated = 0, [], []
    for k in range(4000):
        x_o, y_o, yaw = base_pose(x, P)
        v, w = forward_speed(x[5], x[6], P), yaw_rate(x[5], x[6], P)
        x_l, y_l = x_o + E * math.cos(yaw), y_o + E * math.sin(yaw)
        seg, proj = path.locate(x_l, y_l, seg)
        ahead = min(max(abs(v) * 1.5, 0.3), 0.9)
        kappa = abs(path.curvature_at(min(path.global_s(seg, proj) + ahead, path.length)))
        speed = v_d * min(1.0, 1.0 / (kappa * r_min)) if kappa > 0.0 else v_d
        out = ctl.step(k * 0.01, x_o, y_o, yaw, v, w, speed)
        dist.append(abs(path.closest(x_l, y_l)[1].distance))
        saturated.append(max(abs(out.tau_r), abs(out.tau_l)) >= limit * (1.0 - 1e-9))
        if out.finished:
            break
        x = plant.step(x, (out.tau_r, out.tau_l), 0.01)
    return {'cross_track': max(dist), 'saturated': float(np.mean(saturated))}


@pytest.mark.parametrize('r_min', [0.9, 4.0])
def test_a_curvature_heuristic_does_not_keep_the_torques_in_the_limit(r_min) -> None:
    """With Nav2's default r_min = 0.9 m, or a far more cautious 4 m, the heuristic slows
    down too late and too little for a given torque: the robot leaves the path."""
    got = run_with_curvature_heuristic(TIGHT, 3.0, 15.0, r_min)
    print(f'curvature heuristic r_min = {r_min}: {got}')
    assert got['cross_track'] > 0.3
    assert got['saturated'] > 0.01


def test_a_speed_change_while_moving_needs_no_new_plan() -> None:
    """v_d from 1.5 to 3 m/s while braking for the first arc, then down to 2 on the middle
    line: the same plan is kept and still holds the path and the torque."""
    cfg = ControllerConfig(torque_limit=15.0)
    limit = PlantOptions(torque_limit=15.0)
    trace = closed_loop.run(TIGHT, cfg, plant_options=limit, initial_speed=1.5,
                            desired_speed=lambda t: 1.5 if t < 2.5 else (3.0 if t < 6.0 else 2.0),
                            duration=20.0)
    assert trace.finished[-1]
    assert np.max(np.abs(trace.h1)) < 0.02
    assert not np.any(np.max(np.abs(trace.tau), axis=1) >= 15.0 * (1.0 - 1e-9))
