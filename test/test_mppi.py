"""Nav2's MPPI (mode ``mppi``): the simple cases of the other peers, reproducibility, the batch
of robots, each critic against a hand computation, the smoother against scipy, the optimizer's
softmax step and motion model against their equations."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.signal import savgol_coeffs

from dpf_control.analysis.metrics import compute_metrics
from dpf_control.core.law.controller import ControllerConfig
from dpf_control.core.law.regime import Regime
from dpf_control.core.loop import closed_loop
from dpf_control.core.modes import make_controller, reference_lead
from dpf_control.core.nodes.controller_params import DEFAULTS as DEFAULT_VALUES
from dpf_control.core.nodes.controller_params import config_from_values
from dpf_control.core.paths.pathspec import parse_spec_text
from dpf_control.core.peers import mppi_critics as critics
from dpf_control.core.peers.mppi import (
    SAVITZKY_GOLAY,
    Mppi,
    Optimizer,
    PathWindow,
    constrain_sequence,
    control_cost,
    rollout,
    savitzky_golay,
    softmax_weights,
    speed_limits,
)
from dpf_control.core.peers.mppi_critics import LocalPath, Rollouts, Situation
from dpf_control.core.peers.velocity_params import MppiParams, VelocityParams

LINE = parse_spec_text('start 0 0 0; line 20')
LEFT_ARC = parse_spec_text('start 0 0 0; arc 4 180')
RIGHT_ARC = parse_spec_text('start 0 0 0; arc -4 180')
DEFAULTS = MppiParams()


def mppi_config(**mppi: object) -> ControllerConfig:
    return ControllerConfig(mode='mppi', velocity=VelocityParams(
        mppi=replace(DEFAULTS, **mppi)))  # type: ignore[arg-type]


def run_case(path, start, speed: float = 1.0, duration: float = 25.0,
             config: ControllerConfig | None = None):
    config = config or ControllerConfig(mode='mppi')
    trace = closed_loop.run(path, config, initial_pose=start, desired_speed=speed,
                            duration=duration, substeps=2)
    metrics = compute_metrics(trace.t, trace.x, trace.y, trace.yaw, trace.v, trace.w,
                              trace.tau, speed, path, L=reference_lead(config) - config.model.d)
    return trace, metrics


# --- simple cases, as for pure pursuit and Stanley (test_baselines) ---------------------------

def test_converges_to_a_line_from_half_a_metre_at_1_m_s_and_stops_at_the_end() -> None:
    trace, m = run_case(LINE, (0.0, 0.5, 0.0))
    assert m.time_to_5cm < 5.0
    assert m.time_to_1cm < 8.0
    settled = (trace.t > 6.0) & (trace.t < 15.0)
    assert np.max(np.abs(trace.h1[settled])) < 0.01          # within 1 cm once settled
    assert np.max(np.abs(trace.v[settled] - 1.0)) < 0.05     # at the desired speed meanwhile
    assert m.end_reached and m.end_distance < 0.05           # stops within 5 cm of the end
    assert trace.finished[-1] and trace.regime[-1] == Regime.FINISHED
    assert np.all(np.isfinite(trace.tau)) and np.max(np.abs(trace.tau)) <= 200.0


@pytest.mark.parametrize('path', [LEFT_ARC, RIGHT_ARC], ids=['left', 'right'])
def test_follows_an_arc(path) -> None:
    trace, m = run_case(path, (0.0, 0.3, 0.0), duration=20.0)
    assert m.time_to_5cm < 6.0
    on_arc = (trace.t > 4.0) & (trace.t < 10.0)
    assert np.max(np.abs(trace.h1[on_arc])) < 0.03
    assert m.end_reached


def test_reverses_along_a_path_behind_as_nav2_allows() -> None:
    back = parse_spec_text('start 0 0 180; line 10')          # the path runs behind the robot
    trace, m = run_case(back, (0.0, 0.3, 0.0), speed=-1.0, duration=20.0)
    assert np.min(trace.v) < -0.9                             # drives backwards along it
    assert abs(trace.yaw[-1]) < 0.3                           # without turning round
    assert math.hypot(trace.x[-1] + 10.0, trace.y[-1]) < 0.05 and m.end_reached


def test_drives_on_past_the_end_of_a_path_not_to_stop_at() -> None:
    short = parse_spec_text('start 0 0 0; line 3')
    config = replace(ControllerConfig(mode='mppi'), stop_at_end=False)
    trace = closed_loop.run(short, config, initial_pose=(0.0, 0.2, 0.0), duration=7.0)
    assert trace.x[-1] > 5.0 and abs(trace.y[-1]) < 0.05     # along the end tangent
    assert abs(trace.v[-1] - 1.0) < 0.05 and not trace.finished.any()


def test_a_new_configuration_restarts_the_optimizer_only_when_mppi_changes() -> None:
    ctl = make_controller(ControllerConfig(mode='mppi'))
    ctl.set_path(LINE, 0.0, 0.2, 0.0)
    ctl.step(0.0, 0.0, 0.2, 0.0, 0.0, 0.0, 1.0)
    optimizer = ctl.optimizer
    ctl.configure(replace(ctl.config, torque_limit=100.0))
    assert ctl.optimizer is optimizer and ctl.updates == 1
    ctl.configure(mppi_config(batch_size=100))
    assert ctl.optimizer is not optimizer and ctl.optimizer.params.batch_size == 100
    assert ctl.updates == 0


def test_goes_round_a_path_that_ends_near_its_start() -> None:
    loop = parse_spec_text('start 0 0 0; arc 1.5 340')        # its end 0.52 m from the start
    trace, m = run_case(loop, (0.0, 0.0, 0.0), duration=16.0)
    assert np.max(trace.y) > 2.9                               # over the top of the circle
    assert np.max(np.abs(trace.h1[trace.t > 3.0])) < 0.05
    assert m.end_reached and trace.finished[-1]


def test_runs_are_reproducible_with_a_seed() -> None:
    def run(seed: int):
        return closed_loop.run(LINE, mppi_config(seed=seed), initial_pose=(0.0, 0.5, 0.0),
                               duration=2.0)

    a, b, c = run(3), run(3), run(4)
    assert np.array_equal(a.tau, b.tau) and np.array_equal(a.x, b.x)
    assert not np.array_equal(a.tau, c.tau)


def test_updates_at_the_controller_frequency_and_holds_the_command() -> None:
    ctl = make_controller(ControllerConfig(mode='mppi'))
    assert type(ctl) is Mppi and reference_lead(ctl.config) == 0.0
    ctl.set_path(LINE, 0.0, 0.2, 0.0)
    commands = []
    for k in range(100):                          # 1 s at the 100 Hz control period
        ctl.step(0.01 * k, 0.01 * k, 0.2, 0.0, 0.5, 0.0, 1.0)
        commands.append(ctl._held)
    assert ctl.updates == 20                      # Nav2's 20 Hz
    changes = [k for k in range(1, 100) if commands[k] != commands[k - 1]]
    assert all(k % 5 == 0 for k in changes)       # the command changes only at updates


def test_parameters_reach_the_law_and_bad_values_are_refused() -> None:
    values = dict(DEFAULT_VALUES)
    values.update({'mode': 'mppi', 'mppi.batch_size': 500, 'mppi.temperature': 0.5})
    cfg = config_from_values(values)
    assert cfg.velocity.mppi.batch_size == 500 and cfg.velocity.mppi.temperature == 0.5
    for name, value, match in (('mppi.batch_size', 0, r'batch_size must be in \[1, 100000\]'),
                               ('mppi.batch_size', 2.5, 'whole number'),
                               ('mppi.vx_min', 0.5, r'vx_min must be in \[-100, 0\]'),
                               ('mppi.ax_min', 0.0, 'negative'),
                               ('mppi.temperature', math.nan, 'temperature must be in'),
                               ('mppi.controller_frequency', 10.0, 'model_dt'),
                               ('mppi.regenerate_noises', 1, 'true or false')):
        with pytest.raises(ValueError, match=match):
            config_from_values({**values, name: value})
    assert not replace(DEFAULTS, controller_frequency=30.0).shift_control_sequence
    assert DEFAULTS.shift_control_sequence


# --- the batch of robots ------------------------------------------------------------------------

def _situation(poses: np.ndarray, v_d: np.ndarray, end=(20.0, 0.0, 0.0)) -> Situation:
    lim = speed_limits(v_d, DEFAULTS)
    n = len(poses)
    f = np.float32
    return Situation(poses[:, 0].astype(f), poses[:, 1].astype(f), poses[:, 2].astype(f),
                     lim.vx_max.astype(f), lim.vx_min.astype(f), np.full(n, end[0], f),
                     np.full(n, end[1], f), np.full(n, end[2], f), np.ones(n, bool),
                     lim.prefer_forward)


def test_a_batch_of_robots_gives_each_what_it_gets_alone() -> None:
    p = replace(DEFAULTS, batch_size=300)
    poses = np.array([[1.0, 0.4, 0.1], [6.0, -0.3, -0.2], [18.5, 0.05, 0.0]])
    speeds = np.array([[0.5, 0.0], [1.0, 0.1], [0.8, 0.0]])
    v_d = np.array([1.0, 1.5, 1.0])

    def run(idx: list[int]):
        opt = Optimizer(p, len(idx))
        opt.rngs = [np.random.default_rng([p.seed, i]) for i in idx]   # robot i's own stream
        opt._draw()
        window = PathWindow(LINE, p, prolong=False, n=len(idx))
        out = []
        for _ in range(3):
            window.locate(poses[idx, 0], poses[idx, 1])
            local = window.local(np.full(len(idx), 4.0))
            out.append(opt.step(poses[idx], speeds[idx], local, _situation(poses[idx],
                                                                          v_d[idx]))[:2])
        return np.array(out)                                    # (3 updates, 2, n)

    together = run([0, 1, 2])
    for i in range(3):
        np.testing.assert_allclose(together[:, :, i], run([i])[:, :, 0], atol=1e-5)


# --- motion model, softmax, smoother --------------------------------------------------------

def test_motion_model_integrates_the_clamped_controls_by_euler_steps() -> None:
    p = replace(DEFAULTS, time_steps=4, model_dt=0.1, ax_max=1.0, ax_min=-2.0, az_max=1.0,
                controller_frequency=10.0)
    # buffers of T + 1 rows (T, N, B = 4, 1, 1): row 0 for the speed, the samples below it
    cvx = np.array([[[0.0]], [[0.5]], [[0.2]], [[-0.5]], [[9.0]]], dtype=np.float32)
    cwz = np.array([[[0.0]], [[2.0]], [[0.0]], [[0.0]], [[9.0]]], dtype=np.float32)
    r = rollout(np.array([[1.0, 2.0, 0.3]]), np.array([[0.4, 0.0]]), cvx, cwz, p)
    # v: 0.4 -> u_0 = 0.5 (+0.1 allowed) -> u_1 = 0.2 (-0.2 allowed: 0.3) -> u_2 = -0.5 (0.1)
    assert r.vx[:, 0, 0] == pytest.approx([0.4, 0.5, 0.3, 0.1])
    assert r.wz[:, 0, 0] == pytest.approx([0.0, 0.1, 0.0, 0.0])      # |dw| <= 0.1 per step
    assert cvx[1:4, 0, 0] == pytest.approx([0.5, 0.3, 0.1])       # samples clamped in place
    assert cvx[4, 0, 0] == 9.0                                    # the last one is never used
    x, y, yaw = 1.0, 2.0, 0.3
    for k in range(4):
        x += r.vx[k, 0, 0] * math.cos(yaw) * 0.1
        y += r.vx[k, 0, 0] * math.sin(yaw) * 0.1
        yaw += r.wz[k, 0, 0] * 0.1
        assert (r.x[k, 0, 0], r.y[k, 0, 0], r.yaw[k, 0, 0]) == (
            pytest.approx(x), pytest.approx(y), pytest.approx(yaw))
    # reversing: the limits mirror (accelerate backwards at ax_max, brake at ax_min)
    back = rollout(np.zeros((1, 3)), np.array([[-0.4, 0.0]]),
                   np.full((5, 1, 1), -2.0, np.float32), np.zeros((5, 1, 1), np.float32), p)
    assert back.vx[:, 0, 0] == pytest.approx([-0.4, -0.5, -0.6, -0.7])


def test_softmax_and_control_cost_are_nav2s() -> None:
    costs = np.array([[3.0, 1.0, 2.0]])
    w = softmax_weights(costs, 0.3)
    e = np.exp(-(costs - 1.0) / 0.3)
    assert w == pytest.approx(e / e.sum())
    assert softmax_weights(costs, 1e-4)[0] == pytest.approx([0.0, 1.0, 0.0])   # greedy
    u = np.array([[0.5, 1.0]])
    samples = np.array([[[0.7, 0.5]], [[0.8, 1.2]]])                           # (T, N, B)
    expected = [0.015 / 0.16 * (0.5 * 0.2 + 1.0 * -0.2), 0.015 / 0.16 * (0.0 + 1.0 * 0.2)]
    assert control_cost(u, samples, 0.015, 0.4)[0] == pytest.approx(expected)


def test_sequence_constraints_clip_and_limit_the_steps() -> None:
    vx = np.array([[0.2, 3.0, 3.0, -3.0]])
    wz = np.array([[0.0, 5.0, 5.0, 5.0]])
    lim = speed_limits(np.array([1.0]), DEFAULTS)
    constrain_sequence(vx, wz, lim, DEFAULTS)
    dv, dw = 6.0 * 0.05, 3.5 * 0.05
    assert vx[0] == pytest.approx([0.2, 0.2 + dv, 0.2 + 2 * dv, 0.2 + dv])   # clip 1, -0.7
    assert wz[0] == pytest.approx([0.0, dw, 2 * dw, 3 * dw])
    assert lim.vx_max[0] == 1.0 and lim.vx_min[0] == pytest.approx(-0.7)
    back = speed_limits(np.array([-1.0, 0.0]), DEFAULTS)
    assert list(back.vx_min) == [-1.0, 0.0] and back.vx_max == pytest.approx([0.7, 0.0])
    assert list(back.prefer_forward) == [False, True]


def test_smoother_is_the_9_point_quadratic_savitzky_golay_filter() -> None:
    np.testing.assert_allclose(SAVITZKY_GOLAY, savgol_coeffs(9, 2), atol=1e-12)
    rng = np.random.default_rng(1)
    seq, hist = rng.normal(size=(2, 30)), rng.normal(size=(2, 4))
    out = savitzky_golay(seq, hist)
    for n in range(2):
        ext = np.concatenate([hist[n], seq[n], np.full(4, seq[n, -1])])
        expected = np.correlate(ext, savgol_coeffs(9, 2), mode='valid')[:29]
        assert out[n, :-1] == pytest.approx(expected)
        assert out[n, -1] == seq[n, -1]
    # a quadratic is kept where the window lies on it (past and future on the parabola)
    k = np.arange(-4, 30)
    quad = 0.3 + 0.1 * k - 0.01 * k * k
    smooth = savitzky_golay(quad[None, 4:], quad[None, :4])
    assert smooth[0, :25] == pytest.approx(quad[4:29])
    short = rng.normal(size=(1, 20))                          # under 21 steps: unchanged
    assert np.array_equal(savitzky_golay(short, hist[:1]), short)


# --- the critics on a tiny batch, against hand computations ---------------------------------

def _tiny() -> tuple[Rollouts, LocalPath]:
    """Two robots, two trajectories of three steps (dt 0.5), a five-point path (spacing 0.5)."""
    x = np.array([[[0.5, 1.0, 1.5], [0.4, 0.6, 0.7]], [[0.0, 0.0, 0.0], [-0.5, -1.0, -1.5]]])
    y = np.array([[[0.1, 0.2, 0.3], [0.0, -0.2, -0.5]], [[0.5, 1.0, 1.5], [0.0, 0.0, 0.0]]])
    yaw = np.array([[[0.1, 0.2, 0.3], [-0.3, -0.8, -1.2]], [[1.6, 1.6, 1.6], [3.1, -3.1, 3.0]]])
    vx = np.array([[[0.8, 1.0, 1.2], [0.6, -0.4, 0.2]], [[1.0, 1.0, 1.0], [-1.0, -1.0, -1.0]]])
    wz = np.array([[[0.2, 0.2, 0.2], [-0.6, -1.0, -0.8]], [[0.0, 0.0, 0.0], [0.1, -0.1, 0.0]]])
    r = Rollouts(*(np.moveaxis(a, -1, 0) for a in (x, y, yaw, vx, wz)), 0.5)   # (T, N, B)
    px = np.array([[0.0, 0.5, 1.0, 1.5, 1.5], [0.0, 0.0, 0.0, 0.0, 0.0]])
    py = np.array([[0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.5, 1.0, 1.5, 2.0]])
    pyaw = np.array([[0.0] * 5, [math.pi / 2] * 5])
    return r, LocalPath(px, py, pyaw, np.array([4, 5]))       # robot 0 padded to 5 points


def test_constraint_critic() -> None:
    r, _ = _tiny()
    term = critics.constraint_term(r, np.array([1.0, 0.5]), np.array([-0.35, -0.35]))
    # robot 0: 0.2 over at step 3; the second: 0.05 under at step 2; robot 1: 0.5 over x 3,
    # the second 0.65 under x 3; times dt 0.5
    assert term == pytest.approx(np.array([[0.1, 0.025], [0.75, 0.975]]))
    assert critics.weighted(term, 4.0, 2) == pytest.approx((4.0 * term) ** 2)


def test_goal_and_goal_angle_critics() -> None:
    r, _ = _tiny()
    goal = critics.goal_term(r, np.array([1.5, 0.0]), np.array([0.0, 2.0]))
    expected = [[np.mean([math.hypot(1.0, 0.1), math.hypot(0.5, 0.2), 0.3]),
                 np.mean([math.hypot(1.1, 0.0), math.hypot(0.9, 0.2), math.hypot(0.8, 0.5)])],
                [np.mean([1.5, 1.0, 0.5]), np.mean([math.hypot(0.5, 2), math.hypot(1, 2),
                                                    math.hypot(1.5, 2)])]]
    assert goal == pytest.approx(np.array(expected))
    angle = critics.goal_angle_term(r, np.array([0.0, math.pi / 2]))
    d = math.pi / 2
    assert angle == pytest.approx(np.array([
        [0.2, np.mean([0.3, 0.8, 1.2])],
        [np.mean([1.6 - d] * 3), np.mean([3.1 - d, 2 * math.pi - 3.1 - d, 3.0 - d])]]))


def test_prefer_forward_and_twirling_critics() -> None:
    r, _ = _tiny()
    assert critics.prefer_forward_term(r) == pytest.approx(np.array([[0.0, 0.2], [0.0, 1.5]]))
    assert critics.twirling_term(r) == pytest.approx(np.array([[0.2, 0.8], [0.0, 0.2 / 3]]))


def _nav2_furthest(r: Rollouts, path: LocalPath, n: int) -> int:
    """``findPathFurthestReachedPoint`` as Nav2 (Jazzy) writes it, on robot ``n``'s real
    points."""
    best = 0
    for b in range(r.x.shape[2]):
        dists = [(path.x[n, j] - r.x[-1, n, b]) ** 2 + (path.y[n, j] - r.y[-1, n, b]) ** 2
                 for j in range(path.count[n])]
        best = max(best, best + int(np.argmin(dists[best:])))
    return best


def test_furthest_reached_point_and_path_follow_critic() -> None:
    r, path = _tiny()
    furthest = critics.furthest_reached(r, path)
    # robot 0: end points (1.5, 0.3) -> point 3 and (0.7, -0.5) -> 1; robot 1: (0, 1.5) -> 3
    assert list(furthest) == [3, 3]
    assert list(furthest) == [_nav2_furthest(r, path, n) for n in range(2)]
    follow = critics.path_follow_term(r.x[-1], r.y[-1], path, furthest, 1)
    # target min(3 + 1, count - 1): robot 0 point 3 (1.5, 0), robot 1 point 4 (0, 2)
    assert follow == pytest.approx(np.array([[0.3, math.hypot(0.8, 0.5)],
                                             [0.5, math.hypot(1.5, 2.0)]]))


def test_path_angle_critic_and_when_it_acts() -> None:
    r, path = _tiny()
    furthest = np.array([1, 1])
    tx, ty = critics.path_angle_target(path, furthest, 2)           # points 3
    assert (list(tx), list(ty)) == ([1.5, 0.0], [0.0, 1.5])
    end = (r.x[-1], r.y[-1], r.yaw[-1])
    forward = critics.path_angle_term(*end, tx, ty, np.array([True, True]))
    bearing = [[math.atan2(-0.3, 0.0), math.atan2(0.5, 0.8)], [0.0, math.atan2(1.5, 1.5)]]
    final = [[0.3, -1.2], [1.6, 3.0]]
    hand = np.abs(np.remainder(np.array(bearing) - final + math.pi, 2 * math.pi) - math.pi)
    assert forward == pytest.approx(hand)
    either = critics.path_angle_term(*end, tx, ty, np.array([False, False]))
    assert either == pytest.approx(np.minimum(hand, math.pi - hand))
    pose = dict(vx_max=np.ones(2), vx_min=-np.ones(2), goal_x=np.zeros(2), goal_y=np.zeros(2),
                goal_yaw=np.zeros(2), has_goal=np.zeros(2, bool))
    s = Situation(np.zeros(2), np.zeros(2), np.array([0.0, -math.pi / 2]),
                  prefer_forward=np.array([True, True]), **pose)
    # robot 0 faces its target (angle 0), robot 1 faces away from it (pi)
    assert list(critics.path_angle_active(s, tx, ty, 1.0)) == [False, True]
    s = replace(s, prefer_forward=np.array([True, False]))
    assert list(critics.path_angle_active(s, tx, ty, 1.0)) == [False, False]   # reversed: 0


def _nav2_path_align(r: Rollouts, path: LocalPath, furthest: int, step: int, n: int,
                     b: int) -> float:
    """``PathAlignCritic::score`` for one trajectory as Nav2 (Jazzy) writes it (every point
    valid, no path orientations), ``findClosestPathPt`` included."""
    vec = [0.0] * furthest
    for i in range(1, furthest):
        vec[i] = vec[i - 1] + math.hypot(path.x[n, i] - path.x[n, i - 1],
                                         path.y[n, i] - path.y[n, i - 1])

    def closest(dist: float, init: int) -> int:
        distim1 = vec[init] if init != 0 else 0.0
        for i in range(init + 1, len(vec)):
            if vec[i] > dist:
                return i - 1 if dist - distim1 < vec[i] - dist else i
            distim1 = vec[i]
        return len(vec) - 1

    xs, ys = r.x[::step, n, b], r.y[::step, n, b]
    total, travelled, pt = 0.0, 0.0, 0
    for k in range(1, len(xs)):
        travelled += math.hypot(xs[k] - xs[k - 1], ys[k] - ys[k - 1])
        pt = closest(travelled, pt)
        total += math.hypot(path.x[n, pt] - xs[k], path.y[n, pt] - ys[k])
    return total / (len(xs) - 1)


def test_path_align_critic_against_nav2s_loop() -> None:
    r, path = _tiny()
    term = critics.path_align_term(r, path, np.array([4, 4]), 1)
    # robot 0, trajectory 0: travelled 0.51, 1.02 -> points 1, 2 at (0.5, 0), (1, 0)
    assert term[0, 0] == pytest.approx((math.hypot(0.5, 0.2) + math.hypot(0.5, 0.3)) / 2)
    rng = np.random.default_rng(5)
    n, b, t, pts = 3, 40, 13, 30
    heading = np.cumsum(rng.normal(0.0, 0.1, (n, pts)), axis=1)
    px, py = np.cumsum(np.cos(heading) * 0.1, axis=1), np.cumsum(np.sin(heading) * 0.1, axis=1)
    path = LocalPath(px, py, heading, np.full(n, pts))
    x = np.cumsum(rng.uniform(0.0, 0.3, (n, b, t)), axis=2) + rng.normal(0, 0.2, (n, b, 1))
    y = np.cumsum(rng.normal(0.0, 0.1, (n, b, t)), axis=2)
    x, y = np.moveaxis(x, -1, 0), np.moveaxis(y, -1, 0)
    zero = np.zeros_like(x)
    r = Rollouts(x, y, zero, zero, zero, 0.05)
    for furthest in (2, 11, 30):
        for step in (1, 4):
            term = critics.path_align_term(r, path, np.full(n, furthest), step)
            hand = [[_nav2_path_align(r, path, furthest, step, i, j) for j in range(b)]
                    for i in range(n)]
            assert term == pytest.approx(np.array(hand))


def test_critics_act_where_nav2_gates_them() -> None:
    p = replace(DEFAULTS, batch_size=4)
    r, path = _tiny()
    far = _situation(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]), np.array([1.0, 1.0]),
                     end=(50.0, 0.0, 0.0))
    near = replace(far, goal_x=np.array([0.5, 0.5]), goal_y=np.zeros(2))     # 0.5 m: all goal
    only = dict(goal_angle_weight=0.0, path_align_weight=0.0, path_follow_weight=0.0,
                path_angle_weight=0.0, prefer_forward_weight=0.0, constraint_weight=0.0)
    goal = replace(p, **only)
    assert np.all(critics.score(r, path, far, goal) == 0.0)                 # beyond 2.8 m
    assert critics.score(r, path, near, goal) == pytest.approx(
        5.0 * critics.goal_term(r, near.goal_x, near.goal_y))
    follow = replace(p, **{**only, 'goal_weight': 0.0, 'path_follow_weight': 5.0})
    furthest = critics.furthest_reached(r, path)
    assert critics.score(r, path, far, follow) == pytest.approx(
        5.0 * critics.path_follow_term(r.x[-1], r.y[-1], path, furthest, 5))
    assert np.all(critics.score(r, path, near, follow) == 0.0)               # within 2.8 m
    forward = replace(p, **{**only, 'goal_weight': 0.0, 'prefer_forward_weight': 5.0})
    assert critics.score(r, path, far, forward) == pytest.approx(
        5.0 * critics.prefer_forward_term(r))
    reverse = replace(far, prefer_forward=np.array([False, False]))
    assert np.all(critics.score(r, path, reverse, forward) == 0.0)
    align = replace(p, **{**only, 'goal_weight': 0.0, 'path_align_weight': 14.0,
                          'path_align_offset': 3, 'path_align_point_step': 1})
    assert critics.score(r, path, far, align) == pytest.approx(
        14.0 * critics.path_align_term(r, path, furthest, 1))
    late = replace(align, path_align_offset=4)                                # furthest 3 < 4
    assert np.all(critics.score(r, path, far, late) == 0.0)
    twirl = replace(p, **{**only, 'goal_weight': 0.0, 'twirling_enabled': True})
    assert critics.score(r, path, far, twirl) == pytest.approx(
        10.0 * critics.twirling_term(r))
    assert np.all(critics.score(r, path, far, replace(twirl, twirling_enabled=False)) == 0.0)


def test_path_window_prunes_and_pads_the_local_path() -> None:
    p = DEFAULTS
    window = PathWindow(LINE, p, prolong=False, n=2)
    assert window.x[1] - window.x[0] == pytest.approx(0.1) and window.x[-1] == 20.0
    window.locate(np.array([2.04, 19.0]), np.array([0.3, 0.0]))
    assert list(window.start) == [20, 30]         # searched within 3 m: robot 1 not yet there
    window.locate(np.array([2.04, 19.0]), np.array([0.3, 0.0]))
    assert list(window.start) == [20, 60]
    local = window.local(np.array([3.4, 3.4]))
    assert list(local.count) == [35, 35] and local.x[0, 0] == pytest.approx(2.0)
    window.start = np.array([20, 190])
    local = window.local(np.array([3.4, 3.4]))
    assert list(local.count) == [35, 11] and np.all(local.x[1, 10:] == 20.0)   # padded
    assert list(window.reaches_end(np.array([3.4, 3.4]))) == [False, True]
    window.locate(np.array([1.0, 10.0]), np.array([0.0, 0.0]))
    assert list(window.start) == [20, 190]                                      # no way back
    open_end = PathWindow(LINE, p, prolong=True)
    open_end.start = np.array([195])
    local = open_end.local(np.array([3.4]))
    assert local.count[0] == 35 and local.x[0, -1] == pytest.approx(22.9, abs=1e-5)
    assert not open_end.reaches_end(np.array([3.4]))[0]


def test_path_align_has_no_cost_without_points_after_the_first() -> None:
    """A point step at or beyond the horizon leaves no trajectory point to compare: Nav2 scores
    0 (its ``num_samples > 0`` check), not the NaN of an empty mean."""
    r, path = _tiny()
    for step in (3, 4):
        assert np.array_equal(critics.path_align_term(r, path, np.array([4, 4]), step),
                              np.zeros((2, 2)))
