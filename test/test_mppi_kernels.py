"""MPPI's compiled kernels (:mod:`dpf_control.core.peers.mppi_kernels`) give the numpy path's
results bit for bit: each kernel on random inputs, whole updates of a batch of robots in every
gating of the critics, and closed-loop runs; the numpy path is used without numba or with
``DPF_NUMBA=0``; drawing the noise ahead on a thread changes no number."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from dpf_control.core.law.controller import ControllerConfig
from dpf_control.core.law.regime import Regime
from dpf_control.core.loop import closed_loop
from dpf_control.core.paths.pathspec import parse_spec_text
from dpf_control.core.peers import mppi as mppi_module
from dpf_control.core.peers import mppi_critics as critics
from dpf_control.core.peers import mppi_kernels as kernels
from dpf_control.core.peers.mppi import (
    Optimizer,
    PathWindow,
    constrain_sequence,
    speed_limits,
)
from dpf_control.core.peers.mppi_critics import LocalPath, Rollouts, Situation
from dpf_control.core.peers.velocity_params import MppiParams, VelocityParams

REPO = Path(__file__).resolve().parent.parent
F32 = np.float32
PATH = parse_spec_text('start 0 0 0; line 4; arc 2 90; line 3')

needs_numba = pytest.mark.skipif(not kernels.ENABLED,
                                 reason='numba not installed or DPF_NUMBA=0')


def _situation(poses: np.ndarray, v_d: np.ndarray, goal: np.ndarray, p: MppiParams,
               has_goal: bool = True) -> Situation:
    lim = speed_limits(v_d, p)
    n = len(poses)
    return Situation(*(np.asarray(a, F32) for a in (
        poses[:, 0], poses[:, 1], poses[:, 2], lim.vx_max, lim.vx_min, goal[:, 0], goal[:, 1],
        goal[:, 2])), np.full(n, has_goal), lim.prefer_forward)


def _pair(p: MppiParams, n: int, seed: int) -> tuple[Optimizer, Optimizer]:
    """A numpy and a compiled optimizer with the same random sequences and noise."""
    rng = np.random.default_rng(seed)
    pair = (Optimizer(p, n, compiled=False), Optimizer(p, n, compiled=True))
    vx = rng.uniform(-0.5, 1.5, (n, p.time_steps)).astype(F32)
    wz = rng.uniform(-1.0, 1.0, (n, p.time_steps)).astype(F32)
    for opt in pair:
        opt.vx, opt.wz = vx.copy(), wz.copy()
    return pair


def _same(a: object, b: object) -> None:
    """Equal bits (zeros of either sign aside) and dtypes, arrays or tuples of them."""
    if isinstance(a, tuple | list):
        assert len(a) == len(b)
        for u, v in zip(a, b, strict=True):
            _same(u, v)
        return
    assert isinstance(a, np.ndarray) and isinstance(b, np.ndarray)
    assert a.dtype == b.dtype and a.shape == b.shape
    assert np.array_equal(a, b), f'{np.sum(a != b)} of {a.size} differ'


def _rollouts(r: Rollouts) -> tuple[np.ndarray, ...]:
    return tuple(np.array(getattr(r, f)) for f in ('x', 'y', 'yaw', 'vx', 'wz'))


# --- the kernels on random inputs --------------------------------------------------------------

@needs_numba
@pytest.mark.parametrize('case', ['far', 'near the goal', 'reversing', 'powers 2, 3, twirling'])
def test_an_update_of_a_batch_of_robots_is_bit_for_bit_the_numpy_one(case: str) -> None:
    """Random sequences, poses, speeds and local paths for 3 robots; the goal far (the path
    critics act), near (the goal critics act too, some path critics not), a reversing robot
    (no forward preference), other powers and Twirling: commands, rollouts, the new sequences
    and every critic term agree bit for bit over three updates."""
    p = replace(MppiParams(), batch_size=257, seed=7)            # an odd batch: loop tails
    if case == 'powers 2, 3, twirling':
        p = replace(p, twirling_enabled=True, constraint_power=2, path_follow_power=3,
                    goal_power=2, path_align_offset=2)
    rng = np.random.default_rng(hash(case) % 2**32)
    n = 3
    poses = np.column_stack([rng.uniform(0.0, 4.0, n), rng.uniform(-0.3, 0.3, n),
                             rng.uniform(-0.4, 0.4, n)])
    speeds = np.column_stack([rng.uniform(-0.2, 1.2, n), rng.uniform(-0.5, 0.5, n)])
    v_d = np.array([1.0, 1.5, -1.0 if case == 'reversing' else 0.8])
    if case == 'near the goal':
        goal = np.column_stack([poses[:, 0] + [0.4, 1.5, 2.5], poses[:, 1], np.zeros(n)])
    else:
        goal = np.tile([50.0, 0.0, 0.0], (n, 1))
    situation = _situation(poses, v_d, goal, p)
    window = PathWindow(PATH, p, prolong=False, n=n)
    window.locate(poses[:, 0], poses[:, 1])
    local = window.local(np.full(n, 3.4))
    plain, compiled = _pair(p, n, 3)
    need = critics.needs(p, situation)
    if case == 'near the goal':
        assert need.goal and need.goal_angle
    for _ in range(3):
        a, b = plain.step(poses, speeds, local, situation), compiled.step(poses, speeds, local,
                                                                         situation)
        _same(a[:2], b[:2])
        _same(_rollouts(a[2]), _rollouts(b[2]))
        _same((plain.vx, plain.wz, plain.history), (compiled.vx, compiled.wz, compiled.history))
    # the terms themselves, for the next update
    plain._finish_drawing()
    compiled._finish_drawing()
    samples_vx, samples_wz = _samples(plain)
    r_np = mppi_module.rollout(poses, speeds, samples_vx, samples_wz, p)
    terms_np = critics.rollout_terms(r_np, local, situation, p, need)
    r_c, terms_c, sum_vx, sum_wz = compiled._evaluate(poses, speeds, local, situation, need)
    compiled._finish_drawing()
    _same(_rollouts(r_np), _rollouts(r_c))
    for field in ('end_x', 'end_y', 'end_yaw', 'constraint', 'goal', 'goal_angle',
                  'prefer_forward', 'twirling', 'nearest'):
        u, v = getattr(terms_np, field), getattr(terms_c, field)
        assert (u is None) == (v is None), field
        if u is not None:
            _same(np.asarray(u), np.asarray(v))
    _same(sum_vx, mppi_module.control_sum(plain.vx, samples_vx[1:]))
    _same(sum_wz, mppi_module.control_sum(plain.wz, samples_wz[1:]))
    furthest = terms_np.nearest.max(axis=-1)
    for step in (1, 3, 4):
        _same(terms_np.path_align(furthest, step), terms_c.path_align(furthest, step))


def _samples(opt: Optimizer) -> tuple[np.ndarray, np.ndarray]:
    """Fresh ``(T + 1, N, B)`` buffers with ``u + noise`` below row 0."""
    noise_vx, noise_wz = opt.noise()
    t, n, b = noise_vx.shape
    vx, wz = np.zeros((t + 1, n, b), F32), np.zeros((t + 1, n, b), F32)
    vx[1:] = opt.vx.T[:, :, None] + noise_vx
    wz[1:] = opt.wz.T[:, :, None] + noise_wz
    return vx, wz


@needs_numba
def test_path_align_kernel_on_random_paths_and_trajectories() -> None:
    """PathAlign on random wiggly paths and trajectories, every furthest point and step, local
    paths of 2 points and padded ones: the kernel gives numpy's ``searchsorted`` search."""
    rng = np.random.default_rng(11)
    n, b, t = 4, 301, 17
    for points in (2, 5, 31):
        heading = np.cumsum(rng.normal(0.0, 0.2, (n, points)), axis=1)
        px = np.cumsum(np.cos(heading) * 0.1, axis=1).astype(F32)
        py = np.cumsum(np.sin(heading) * 0.1, axis=1).astype(F32)
        count = rng.integers(1, points + 1, n)
        for i, c in enumerate(count):                             # padded with the last point
            px[i, c:], py[i, c:] = px[i, c - 1], py[i, c - 1]
        path = LocalPath(px, py, heading.astype(F32), count)
        x = (np.cumsum(rng.uniform(0.0, 0.3, (t, n, b)), axis=0)
             + rng.normal(0, 0.2, (1, n, b))).astype(F32)
        y = np.cumsum(rng.normal(0.0, 0.1, (t, n, b)), axis=0).astype(F32)
        zero = np.zeros_like(x)
        r = Rollouts(x, y, zero, zero, zero, 0.05)
        for furthest in {0, 1, points // 2, points - 1, points}:
            for step in (1, 2, 4, t):
                f = np.full(n, furthest)
                expected = critics.path_align_term(r, path, f, step)
                term = np.empty((n, b), F32)
                kernels.path_align(x, y, step, critics.arc_lengths(path), px, py,
                                   np.maximum(f, 1).astype(np.int64), term)
                _same(expected, term)


@needs_numba
def test_sequence_constraints_kernel_is_the_python_loop() -> None:
    p = MppiParams()
    rng = np.random.default_rng(5)
    n, t = 6, 56
    vx = rng.uniform(-2.0, 3.0, (n, t)).astype(F32)
    wz = rng.uniform(-4.0, 4.0, (n, t)).astype(F32)
    vx[0, :10] = 0.0                                           # at rest: the mirrored limits
    lim = speed_limits(np.array([1.0, 2.0, -1.0, 0.0, 0.5, -0.3]), p)
    lim = replace(lim, vx_max=lim.vx_max.astype(F32), vx_min=lim.vx_min.astype(F32))
    a_vx, a_wz, b_vx, b_wz = vx.copy(), wz.copy(), vx.copy(), wz.copy()
    constrain_sequence(a_vx, a_wz, lim, p)
    dt = p.model_dt
    kernels.constrain(b_vx, b_wz, lim.vx_min, lim.vx_max, p.wz_max, p.ax_min * dt,
                      p.ax_max * dt, p.az_max * dt)
    _same((a_vx, a_wz), (b_vx, b_wz))
    assert not np.array_equal(a_vx, vx)                         # it did constrain


# --- closed loop -------------------------------------------------------------------------------

@needs_numba
@pytest.mark.parametrize('case', ['line and arc', 'to the goal', 'reversing'])
def test_closed_loop_runs_are_the_same_with_and_without_numba(
        monkeypatch: pytest.MonkeyPatch, case: str) -> None:
    config = ControllerConfig(mode='mppi', velocity=VelocityParams(
        mppi=replace(MppiParams(), batch_size=500)))
    path, start, duration = {
        'line and arc': (PATH, (-0.5, 0.4, 0.2), 4.0),
        'to the goal': (parse_spec_text('start 0 0 0; line 1.5'), (0.0, 0.02, 0.0), 4.0),
        'reversing': (parse_spec_text('start 0 0 180; line 3'), (0.0, 0.2, 0.0), 3.0),
    }[case]
    kwargs = {'desired_speed': -1.0} if case == 'reversing' else {}
    monkeypatch.setattr(kernels, 'ENABLED', False)
    plain = closed_loop.run(path, config, initial_pose=start, duration=duration, **kwargs)
    monkeypatch.setattr(kernels, 'ENABLED', True)
    fast = closed_loop.run(path, config, initial_pose=start, duration=duration, **kwargs)
    for name in ('x', 'y', 'yaw', 'v', 'w', 'tau'):
        _same(np.asarray(getattr(plain, name)), np.asarray(getattr(fast, name)))
    assert list(plain.regime) == list(fast.regime)
    if case == 'to the goal':
        assert Regime.GOAL in set(plain.regime) and plain.finished[-1]
    assert np.ptp(plain.x) > 0.5                                # it drove


# --- the noise drawn ahead ---------------------------------------------------------------------

def test_drawing_the_noise_ahead_changes_no_number(monkeypatch: pytest.MonkeyPatch) -> None:
    """Updates with the next noise drawn on a thread (the default, regenerate_noises) and with
    every draw made in place give the same commands: each generator draws the same numbers
    in the same order; with two iterations per update too."""
    for p in (replace(MppiParams(), batch_size=300),
              replace(MppiParams(), batch_size=300, iteration_count=2)):
        poses = np.array([[0.5, 0.2, 0.1], [2.0, -0.1, 0.0]])
        speeds = np.array([[0.5, 0.0], [0.8, 0.1]])
        situation = _situation(poses, np.array([1.0, 1.0]), np.tile([9.0, 0.0, 0.0], (2, 1)),
                               p)
        window = PathWindow(PATH, p, prolong=False, n=2)

        def run(p: MppiParams = p, window: PathWindow = window, poses: np.ndarray = poses,
                speeds: np.ndarray = speeds, situation: Situation = situation
                ) -> list[np.ndarray]:
            opt = Optimizer(p, 2, compiled=False)
            out = []
            for k in range(4):
                window.start[:] = 0
                window.locate(poses[:, 0] + 0.1 * k, poses[:, 1])
                out.append(np.array(opt.step(poses, speeds, window.local(np.full(2, 3.4)),
                                             situation)[:2]))
            return out

        ahead = run()
        with monkeypatch.context() as m:
            m.setattr(Optimizer, '_draw_ahead', lambda self: None)
            in_place = run()
        _same(ahead, in_place)


def test_noise_of_each_update_is_the_generators_stream_in_order() -> None:
    """The noise an update uses is the next draw of the robot's generator ``(seed, i)``: the
    draw at reset, then one per update (drawn ahead or not)."""
    p = replace(MppiParams(), batch_size=50, seed=3)
    opt = Optimizer(p, 2, compiled=False)
    streams = [np.random.default_rng([3, i]) for i in range(2)]

    def expected() -> np.ndarray:
        out = np.empty((2, 2, p.time_steps, p.batch_size), F32)
        for rng, o in zip(streams, out, strict=True):
            rng.standard_normal(dtype=F32, out=o)
        out[:, 0] *= F32(p.vx_std)
        out[:, 1] *= F32(p.wz_std)
        return out

    expected()                                                     # reset's draw
    for _ in range(3):
        noise = expected()
        opt._finish_drawing()                                      # the one drawn ahead
        _same(opt._noise, noise)
        opt._draw_ahead()                                          # as an update does
    opt._finish_drawing()


# --- without numba ------------------------------------------------------------------------------

def _python(code: str, **env: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-c', code], cwd=REPO, capture_output=True,
                          text=True, timeout=300, env={**os.environ, **env})


def test_without_numba_the_numpy_path_runs() -> None:
    """numba not importable: the kernels are off, a new optimizer takes the numpy path and asks
    for the kernels with a clear error."""
    code = (
        'import sys\n'
        'sys.modules["numba"] = None\n'
        'from dataclasses import replace\n'
        'import numpy as np\n'
        'from dpf_control.core.peers import mppi_kernels, mppi\n'
        'from dpf_control.core.peers.velocity_params import MppiParams\n'
        'assert not mppi_kernels.ENABLED\n'
        'opt = mppi.Optimizer(replace(MppiParams(), batch_size=20))\n'
        'assert not opt.compiled\n'
        'try:\n'
        '    mppi.Optimizer(MppiParams(), compiled=True)\n'
        'except ValueError as err:\n'
        '    print(err)\n'
    )
    proc = _python(code)
    assert proc.returncode == 0, proc.stderr
    assert 'need numba' in proc.stdout


def test_dpf_numba_0_turns_the_kernels_off_without_importing_numba() -> None:
    code = (
        'import sys\n'
        'from dpf_control.core.law.controller import ControllerConfig\n'
        'from dpf_control.core.loop import closed_loop\n'
        'from dpf_control.core.paths.pathspec import parse_spec_text\n'
        'from dpf_control.core.peers import mppi_kernels\n'
        'assert not mppi_kernels.ENABLED\n'
        'trace = closed_loop.run(parse_spec_text("start 0 0 0; line 2"), '
        'ControllerConfig(mode="mppi"), initial_pose=(0.0, 0.1, 0.0), duration=0.3)\n'
        'assert "numba" not in sys.modules\n'
        'print(trace.x[-1])\n'
    )
    for value in ('0', 'off', 'False'):
        proc = _python(code, DPF_NUMBA=value)
        assert proc.returncode == 0, proc.stderr
        assert math.isfinite(float(proc.stdout.split()[-1]))


@needs_numba
def test_with_nowhere_to_write_the_cache_the_kernels_compile_uncached() -> None:
    """A read-only install without a writable user cache: numba finds no cache locator (it
    refuses ``cache=True`` then); the kernels are compiled without a cache, quietly."""
    code = (
        'import warnings\n'
        'warnings.simplefilter("error")\n'
        'import numba.core.caching as caching\n'
        'def refuse(self):\n'
        '    raise PermissionError("read-only")\n'
        'caching._CacheLocator.ensure_cache_path = refuse\n'
        'from dpf_control.core.peers import mppi_kernels as k\n'
        'assert k.ENABLED\n'
        'assert type(k.clamp_and_turn._cache).__name__ == "NullCache"\n'
        'print(k._maximum(1.0, 2.0))\n'
    )
    proc = _python(code)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ['2.0']
