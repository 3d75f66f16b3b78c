"""Benchmarks of the pure cores: the integrator, the batch plant, the controller, sweeps.

* ``core.plant.step``: :meth:`dpf_sim.integrate.Plant.step` for one robot (RK4, one substep)
  against :func:`make_reference`, a hand-written plain-float RK4 of the same model measured in
  the same run (target: at most 2x).
* ``core.batch_plant.nN``: :meth:`~dpf_sim.integrate.BatchPlant.step` robot-steps/s for
  ``N = 1, 100, 1000, 10000`` driving robots (target: 1e7 at ``N = 10000``).
* ``core.plant.step.slip``, ``core.plant.step.slip_sliding``, ``core.batch_plant.slip.nN``,
  ``core.batch_plant.slip_sliding.nN``: the same with wheel slip on, rolling (``mu`` 1) and
  sliding (``mu`` 0.3, torques beyond traction), against slip off in the same run.
* ``core.controller.step``: :meth:`dpf_control.core.law.controller.Controller.step` per control
  step on a line-and-arc path with the default (robust) law, replaying the measurements of a
  closed-loop run (median, p99; target median <= 20 us), against the paper's law
  (``core.controller.step.paper``); ``core.batch_controller.n10000`` per robot.
* ``core.controller.step.speed_plan``: the same with a binding speed plan (15 N m motors, arcs
  of R = 0.5 and 0.6 m at 3 m/s; target median <= 20 us), baseline the same run with the plan
  off; ``core.speed_plan.plan``: planning that path once (on a path or configuration change).
* ``core.controller.step.protected``: the step given joint states (slip detection, the traction
  limit, anti-windup, the speed envelope) on a slippery-floor run (mu 0.3, 20 N m, R 0.6 m
  arcs at 2 m/s; target median <= 20 us), against the same replay on odometry alone.
* ``core.sincos.nN``, ``core.sincos_small.nN``: numpy's ``sin`` and ``cos`` (used by the batch
  plant and the batch controller) per call on ``N = 1, 1000, 10000`` angles (one robot, the
  sweep's default chunk, a large batch), against the hand-written fdlibm kernels of
  :mod:`bench.sincos_kernels` in the same run (target at 1 and 1000: numpy no slower, ratio
  <= 1). ``_small`` is for the RK4 stage angles (``|angle| <= 0.05``), against the short Taylor
  series.
* ``core.mppi.update``: one update of Nav2's MPPI (:class:`dpf_control.core.peers.mppi.Mppi`,
  one robot, Nav2's 2000 x 56 batch, noise drawn anew) with the numba kernels, replaying the
  states of a closed-loop run on the line-and-arc path update after update (median; target
  <= 5 ms), against the numpy path in the same run (the same commands, bit for bit);
  ``.numpy`` that path against one step of the default law (target <= 50 ms, real time at
  Nav2's 20 Hz); ``.cpu`` the process CPU time per update (the noise thread included),
  ``.thread`` that of the thread running the updates (the wall time with a core free for the
  noise: on a loaded machine the wall time is the CPU time stretched by the load);
  ``core.mppi.noise`` drawing one update's noise alone; ``core.mppi.batch.n8`` per robot for 8
  robots at once; ``core.mppi.first_update`` (``.cold``) a fresh process's import, path and
  first update with the kernels cached (with an empty cache) against ``DPF_NUMBA=0``.
* ``core.engine.mujoco.step``: one control period (0.01 s) of the MuJoCo engine
  (:class:`dpf_sim.mujoco_engine.MujocoEngine`, 1 ms steps, a robot driving and turning),
  against one period of the native engine with the simulator's default 2 RK4 substeps in the
  same run (target: at most 1 ms, a tenth of the period, so that realtime at 100 Hz has room).
* ``core.sweep``: :func:`dpf_control.analysis.sweep.run_sweep` runs/s (20 s at 0.01 s, 2 workers)
  and the time that makes for 10,000 runs (target <= 60 s).
* ``cluster.sweep.dask2``: the same sweep on a localhost Dask cluster of 2 workers against the
  local default (2 processes) in the same run (target: within 1.3x).
* ``core.batch_modes.<controller>.n200``: every controller of ``config/compare.yaml`` on the batch
  core (:func:`~dpf_control.core.loop.batch.run_batch`, 200 robots on two paths) per robot-step,
  against the scalar loop per step in the same run.
* ``core.sweep.100k_runs``: 100,000 runs of 20 s projected from ``core.sweep.runs_per_s``
  (target <= 60 s), against the scalar loop projected likewise.
* ``core.batch_loop.nN``: the batch closed loop with the default controller in robot-steps/s
  at ``N = 1000, 10000``, against the batch plant alone (targets for a compiled step: 5e7 at
  10,000, 3x the numpy path at 1000).
* ``compare.suite``, ``.mppi``, ``.all``: ``dpf_compare``'s whole suite on 2 workers, the
  controllers with a batch core, MPPI on the scalar core (projected) and both, against the
  scalar core (projected from a sample) in the same run (target < 15 s). Takes minutes.
"""

from __future__ import annotations

import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from bench import Row, per_call, percentile, sincos_kernels
from dpf_control.core.law.batch_controller import BatchController
from dpf_control.core.law.controller import Controller, ControllerConfig
from dpf_control.core.law.robust import LawConfig
from dpf_control.core.law.speed_plan import plan_speed
from dpf_control.core.law.traction import Wheels
from dpf_control.core.loop import closed_loop
from dpf_control.core.modes import make_controller
from dpf_control.core.paths.geometry import Arc, Line
from dpf_control.core.paths.path import GeometricPath
from dpf_control.core.paths.pathspec import parse_spec_text
from dpf_control.core.peers.mppi import (
    Mppi,
    Optimizer,
    PathWindow,
    local_length,
    speed_limits,
)
from dpf_control.core.peers.mppi_critics import Situation
from dpf_sim.integrate import BatchPlant, Plant
from dpf_sim.model import reduced_inertia, slip_state, state_from_pose
from dpf_sim.params import PlantOptions, RobotParams

__all__ = ['BENCHMARKS', 'make_reference']

P = RobotParams()
MIXED = GeometricPath([Line((0.0, 0.0), (5.0, 0.0)),
                       Arc((5.0, 3.0), 3.0, -math.pi / 2, math.pi / 2),
                       Line((8.0, 3.0), (8.0, 7.0)),
                       Arc((10.0, 7.0), 2.0, math.pi, -math.pi / 2)])
PERIOD = 0.01


def make_reference(p: RobotParams = P) -> Callable[..., tuple[float, ...]]:
    """A hand-written plain-float RK4 step of eq. (12), the straightforward way (a derivative
    function of the state, four stages, constants computed once): the baseline of
    ``core.plant.step``. Returns ``step(x, tau_r, tau_l, h) -> x_next``."""
    h11, h12 = reduced_inertia(p)
    det = h11 * h11 - h12 * h12
    i11, i12 = h11 / det, -h12 / det
    hr, c, d, mcd = 0.5 * p.r, p.c, p.d, p.m_c * p.d

    def step(x: tuple[float, ...], tau_r: float, tau_l: float, h: float
             ) -> tuple[float, ...]:
        def f(s: tuple[float, ...]) -> tuple[float, ...]:
            phi, nu_r, nu_l = s[2], s[5], s[6]
            v = hr * (nu_r + nu_l)
            w = c * (nu_r - nu_l)
            cs, sn = math.cos(phi), math.sin(phi)
            force = -mcd * w * w
            moment = mcd * v * w
            f_r = tau_r - (hr * force + c * moment)
            f_l = tau_l - (hr * force - c * moment)
            return (v * cs - d * w * sn, v * sn + d * w * cs, w, nu_r, nu_l,
                    i11 * f_r + i12 * f_l, i12 * f_r + i11 * f_l)

        k1 = f(x)
        k2 = f(tuple(a + 0.5 * h * b for a, b in zip(x, k1, strict=True)))
        k3 = f(tuple(a + 0.5 * h * b for a, b in zip(x, k2, strict=True)))
        k4 = f(tuple(a + h * b for a, b in zip(x, k3, strict=True)))
        return tuple(a + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
                     for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4, strict=True))

    return step


def _driving_states(n: int, seed: int = 0) -> np.ndarray:
    """``(n, 7)`` states of robots driving at 0-5 m/s and turning at up to 2 rad/s."""
    rng = np.random.default_rng(seed)
    v = rng.uniform(0.0, 5.0, n)
    w = rng.uniform(-2.0, 2.0, n)
    return np.column_stack([rng.uniform(-20, 20, n), rng.uniform(-20, 20, n),
                            rng.uniform(-math.pi, math.pi, n), np.zeros(n), np.zeros(n),
                            (v + P.b * w) / P.r, (v - P.b * w) / P.r])


def plant_rows() -> list[Row]:
    plant = Plant(P)
    x = state_from_pose(1.0, 2.0, 0.3, P, speed=1.2, yaw_rate=0.4)
    reference_step = make_reference(P)
    ours = plant.step(x, (2.0, -1.0), PERIOD)
    ref = reference_step(x, 2.0, -1.0, PERIOD)
    assert max(abs(a - b) for a, b in zip(ours, ref, strict=True)) < 1e-12

    def run_plant() -> None:
        plant.step(x, (2.0, -1.0), PERIOD)

    def run_reference() -> None:
        reference_step(x, 2.0, -1.0, PERIOD)

    number = 20_000
    ours_t, ref_t = [], []
    for _ in range(5):  # interleaved, so that load on the machine hits both alike
        ours_t += per_call(run_plant, number, 1)
        ref_t += per_call(run_reference, number, 1)
    value, baseline = statistics.median(ours_t) * 1e6, statistics.median(ref_t) * 1e6
    return [Row('core.plant.step', value, 'us', baseline, 'ratio <= 2',
                value / baseline <= 2.0, f'one robot, RK4 1 substep; median of 5 x {number}; '
                'baseline: bench.core.make_reference')]


def sincos_rows() -> list[Row]:
    rng = np.random.default_rng(3)
    rows = []
    for kind, peak in (('sincos', math.pi), ('sincos_small', 0.05)):
        for n in (1, 1000, 10_000):
            angle = rng.uniform(-peak, peak, n)
            s, c = np.empty(n), np.empty(n)
            work = np.empty((3, n)) if kind == 'sincos' else np.empty(n)
            kernel = getattr(sincos_kernels, kind)

            def with_numpy(a: np.ndarray = angle, s: np.ndarray = s, c: np.ndarray = c) -> None:
                np.sin(a, out=s)
                np.cos(a, out=c)

            def with_kernel(a: np.ndarray = angle, s: np.ndarray = s, c: np.ndarray = c,
                            w: np.ndarray = work, k: Callable[..., None] = kernel) -> None:
                k(a, s, c, w)

            with_kernel()
            assert np.allclose(s, np.sin(angle), rtol=0.0, atol=1e-15)
            number = {1: 2000, 1000: 200}.get(n, 20)
            ours_t, ref_t = [], []
            for _ in range(5):  # interleaved, so that load on the machine hits both alike
                ours_t += per_call(with_numpy, number, 1)
                ref_t += per_call(with_kernel, number, 1)
            value, baseline = statistics.median(ours_t) * 1e6, statistics.median(ref_t) * 1e6
            target = n <= 1000      # one robot and the sweep's chunk: where it must not lose
            rows.append(Row(f'core.{kind}.n{n}', value, 'us', baseline,
                            'ratio <= 1' if target else '', value <= baseline if target else None,
                            f'numpy sin+cos of {n} angles in +-{peak:g}; '
                            f'baseline: bench.sincos_kernels.{kind}; median of 5 x {number}'))
    return rows


def _batch_plant_rate(n: int, repeats: int = 7, options: PlantOptions | None = None,
                      torque: tuple[float, float] = (-2.0, 2.0), number: int = 0
                      ) -> tuple[float, int]:
    """Median robot-steps/s of ``BatchPlant.step`` chained over ``number`` steps."""
    plant = BatchPlant(P, options)
    x0 = _driving_states(n)
    tau = np.random.default_rng(1).uniform(*torque, (n, 2))
    number = number or {1: 300, 100: 300, 1000: 200}.get(n, 40)
    times = []
    for _ in range(repeats):
        x = x0
        start = time.perf_counter()
        for _ in range(number):
            x = plant.step(x, tau, PERIOD)
        times.append((time.perf_counter() - start) / number)
    return n / statistics.median(times), number


def batch_plant_rows() -> list[Row]:
    rows = []
    for n in (1, 100, 1000, 10_000):
        rate, number = _batch_plant_rate(n)
        target = n == 10_000
        rows.append(Row(f'core.batch_plant.n{n}', rate, 'robot-steps/s', None,
                        '>= 1e7' if target else '', (rate >= 1e7) if target else None,
                        f'RK4 1 substep, median of 7 x {number} steps'))
    return rows


def slip_rows() -> list[Row]:
    """Plant steps with wheel slip, against slip off in the same run: rolling (``mu`` 1, the
    torque of ``core.plant.step``: the rolling check, then the same RK4) and sliding (``mu``
    0.3, wheels spinning and the chassis sliding sideways: the hybrid integration)."""
    off, rolling = Plant(P), Plant(P, PlantOptions(slip=True))
    sliding = Plant(P, PlantOptions(slip=True, mu=0.3))
    x = state_from_pose(1.0, 2.0, 0.3, P, speed=2.0, yaw_rate=2.0)
    x_slip = slip_state(x)
    assert rolling.step(x_slip, (2.0, -1.0), PERIOD)[:7] == off.step(x, (2.0, -1.0), PERIOD)
    x_slide = sliding.step(x_slip, (20.0, 8.0), PERIOD)
    assert all(v != 0.0 for v in x_slide[7:])

    runs = {'off': lambda: off.step(x, (2.0, -1.0), PERIOD),
            'rolling': lambda: rolling.step(x_slip, (2.0, -1.0), PERIOD),
            'sliding': lambda: sliding.step(x_slide, (20.0, 8.0), PERIOD)}
    times: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(5):  # interleaved, so that load on the machine hits all alike
        for name, run in runs.items():
            times[name] += per_call(run, 2000 if name == 'sliding' else 10_000, 1)
    us = {name: statistics.median(t) * 1e6 for name, t in times.items()}
    rows = [Row('core.plant.step.slip', us['rolling'], 'us', us['off'], '', None,
                'one robot rolling with slip on (mu 1), RK4 1 substep; baseline: slip off'),
            Row('core.plant.step.slip_sliding', us['sliding'], 'us', us['off'], '', None,
                'one robot sliding (mu 0.3, 20/8 N m: wheels spin, lateral slide); '
                'baseline: slip off')]
    for n in (1000, 10_000):
        number = 100 if n == 1000 else 20
        base, _ = _batch_plant_rate(n, 5, number=number)
        grip, _ = _batch_plant_rate(n, 5, PlantOptions(slip=True, mu=10.0), number=number)
        slide, _ = _batch_plant_rate(n, 5, PlantOptions(slip=True, mu=0.3), (10.0, 20.0),
                                     number // 4)
        rows += [Row(f'core.batch_plant.slip.n{n}', grip, 'robot-steps/s', base, '', None,
                     f'slip on, mu 10: all rolling; median of 5 x {number}; baseline: slip off'),
                 Row(f'core.batch_plant.slip_sliding.n{n}', slide, 'robot-steps/s', base, '',
                     None, f'slip on, mu 0.3, 10-20 N m: all sliding; median of 5 x '
                     f'{number // 4}; baseline: slip off')]
    return rows


def _controller_step_times(cfg: ControllerConfig) -> list[float]:
    """Wall times of ``Controller.step`` replaying a closed-loop run of ``cfg`` 3 times."""
    trace = closed_loop.run(MIXED, cfg, initial_pose=(-1.0, 0.5, 0.0), duration=20.0)
    samples = list(zip(trace.t.tolist(), trace.x.tolist(), trace.y.tolist(),
                       trace.yaw.tolist(), trace.v.tolist(), trace.w.tolist(), strict=True))
    ctl = Controller(cfg)
    clock = time.perf_counter
    times = []
    for _ in range(3):
        ctl.set_path(MIXED, -1.0, 0.5, 0.0)
        for sample in samples:
            start = clock()
            ctl.step(*sample, 1.0)
            times.append(clock() - start)
    return times


def controller_rows() -> list[Row]:
    cfg = ControllerConfig()
    paper = ControllerConfig(law=LawConfig(law='paper'))
    paper_times, times = [], []
    for _ in range(2):  # alternately, so that load affects both alike
        paper_times += _controller_step_times(paper)
        times += _controller_step_times(cfg)
    median, p99 = statistics.median(times) * 1e6, percentile(times, 99.0) * 1e6
    paper_median = statistics.median(paper_times) * 1e6
    rows = [Row('core.controller.step', median, 'us', paper_median, 'median <= 20',
                median <= 20.0, f'default law ({cfg.law.law}), line-and-arc path, {len(times)} '
                'steps replayed from 20 s runs; baseline: the paper\'s law'),
            Row('core.controller.step.p99', p99, 'us', None, '', None, '99th percentile'),
            Row('core.controller.step.paper', paper_median, 'us', None, '', None,
                "law 'paper' (the exact law of the paper), same replay")]
    n = 10_000
    rng = np.random.default_rng(2)
    batch = BatchController(MIXED, cfg, n)
    poses = np.column_stack([rng.uniform(-1, 9, n), rng.uniform(-1, 8, n),
                             rng.uniform(-3, 3, n)])
    batch.reset(*poses.T)
    v, w = rng.uniform(0, 2, n), rng.uniform(-1, 1, n)

    def step() -> None:
        batch.step(0.0, poses[:, 0], poses[:, 1], poses[:, 2], v, w, 1.0)

    per_robot = statistics.median(per_call(step, 10, 5)) / n * 1e6
    rows.append(Row('core.batch_controller.n10000', per_robot, 'us/robot', median, '', None,
                    'BatchController.step for 10,000 robots on the line-and-arc path, per '
                    'robot; baseline: the scalar step'))
    return rows


def _mppi_replay(compiled: bool, samples: list[tuple[float, ...]]
                 ) -> tuple[list[float], float, float, list[tuple[float, float]]]:
    """Wall times of ``Mppi._update`` replaying ``samples`` one after the other (the noise of
    each update drawn ahead during the one before, as in a run), the CPU time per update of the
    process (all threads) and of the thread that runs the updates, and the commands."""
    cfg = ControllerConfig(mode='mppi')
    ctl = make_controller(cfg)
    assert isinstance(ctl, Mppi)
    ctl.set_path(MIXED, -1.0, 0.5, 0.0)
    ctl.optimizer = Optimizer(cfg.velocity.mppi, 1, compiled=compiled)
    ctl._update(*samples[0], 1.0)             # first call: compiled code loaded
    ctl.set_path(MIXED, -1.0, 0.5, 0.0)
    ctl.optimizer = Optimizer(cfg.velocity.mppi, 1, compiled=compiled)
    times, commands = [], []
    cpu, own = time.process_time(), time.thread_time()
    for sample in samples:
        start = time.perf_counter()
        commands.append(ctl._update(*sample, 1.0))
        times.append(time.perf_counter() - start)
    count = len(samples)
    return (times, (time.process_time() - cpu) / count, (time.thread_time() - own) / count,
            commands)


def _mppi_batch(compiled: bool, n: int, updates: int = 6) -> float:
    """Seconds per robot of one update of ``n`` robots at once (Optimizer.step and the path
    window), robots spread along the line-and-arc path."""
    p = ControllerConfig(mode='mppi').velocity.mppi
    rng = np.random.default_rng(4)
    s = rng.uniform(0.0, MIXED.length - 4.0, n)
    points = np.array([MIXED.point_at(v) for v in s])
    heading = np.array([MIXED.heading_at(v) for v in s])
    poses = np.column_stack([points + rng.normal(0.0, 0.2, (n, 2)), heading])
    speeds = np.column_stack([rng.uniform(0.5, 1.0, n), np.zeros(n)])
    lim = speed_limits(np.ones(n), p)
    ex, ey = MIXED.end
    f = np.float32
    situation = Situation(*(np.asarray(a, f) for a in (
        poses[:, 0], poses[:, 1], poses[:, 2], lim.vx_max, lim.vx_min, np.full(n, ex),
        np.full(n, ey), np.full(n, MIXED.end_heading))), np.ones(n, bool), lim.prefer_forward)
    opt = Optimizer(p, n, compiled=compiled)
    window = PathWindow(MIXED, p, prolong=False, n=n)
    length = local_length(p, lim.vx_max)
    times = []
    for _ in range(updates + 1):
        start = time.perf_counter()
        window.locate(poses[:, 0], poses[:, 1])
        opt.step(poses, speeds, window.local(length), situation)
        times.append(time.perf_counter() - start)
    return statistics.median(times[1:]) / n


_FIRST_UPDATE = """
import time
start = time.perf_counter()
from dpf_control.core.law.controller import ControllerConfig
from dpf_control.core.modes import make_controller
from dpf_control.core.paths.pathspec import parse_spec_text
ctl = make_controller(ControllerConfig(mode='mppi'))
ctl.set_path(parse_spec_text('start 0 0 0; line 5; arc 3 90'), -1.0, 0.5, 0.0)
ctl._update(-1.0, 0.5, 0.0, 0.0, 0.0, 1.0)
print(time.perf_counter() - start, ctl.optimizer.compiled)
"""


def _first_update(**env: str) -> float:
    """Seconds from a fresh process's first import to the end of its first MPPI update."""
    proc = subprocess.run([sys.executable, '-c', _FIRST_UPDATE], capture_output=True,
                          text=True, timeout=600, env={**os.environ, **env},
                          cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr)
    seconds, compiled = proc.stdout.split()
    assert compiled == str(env.get('DPF_NUMBA') != '0')
    return float(seconds)


def mppi_rows() -> list[Row]:
    from dpf_control.core.peers import mppi_kernels

    cfg = ControllerConfig(mode='mppi')
    p = cfg.velocity.mppi
    trace = closed_loop.run(MIXED, cfg, initial_pose=(-1.0, 0.5, 0.0), duration=6.0)
    stride = round(1.0 / (p.controller_frequency * PERIOD))
    samples = list(zip(trace.x.tolist(), trace.y.tolist(), trace.yaw.tolist(),
                       trace.v.tolist(), trace.w.tolist(), strict=True))[::stride]
    law = statistics.median(_controller_step_times(ControllerConfig())) * 1e3
    batch = f'one robot, {p.batch_size} x {p.time_steps} rollouts'
    if not mppi_kernels.ENABLED:
        times, _, _, _ = _mppi_replay(False, samples)
        median = statistics.median(times) * 1e3
        return [Row('core.mppi.update', median, 'ms', law, '<= 5', median <= 5.0,
                    f'numpy path only (numba not installed or DPF_NUMBA=0); {batch}; '
                    'baseline: one step of the default law')]
    walls: dict[bool, list[float]] = {False: [], True: []}
    cpus: dict[bool, list[float]] = {False: [], True: []}
    owns: dict[bool, list[float]] = {False: [], True: []}
    for _ in range(3):              # alternately, so that load on the machine hits both alike
        outs = {}
        for compiled in (True, False):
            times, cpu, own, outs[compiled] = _mppi_replay(compiled, samples)
            walls[compiled] += times
            cpus[compiled].append(cpu)
            owns[compiled].append(own)
        assert outs[True] == outs[False]                 # the same commands, bit for bit
    fast, slow = (statistics.median(walls[c]) * 1e3 for c in (True, False))
    p99 = percentile(walls[True], 99.0) * 1e3
    cpu_fast, cpu_slow = (statistics.median(cpus[c]) * 1e3 for c in (True, False))
    own_fast, own_slow = (statistics.median(owns[c]) * 1e3 for c in (True, False))
    opt = Optimizer(p, 1, compiled=False)
    opt._finish_drawing()
    noise = statistics.median(per_call(lambda: opt._fill(opt.rngs), 5, 5)) * 1e3
    rows = [Row('core.mppi.update', fast, 'ms', slow, '<= 5', fast <= 5.0,
                f'{batch}, numba kernels, {len(samples)} updates x 3 replayed from a 6 s run, '
                f'one after the other (p99 {p99:.1f} ms); baseline: the numpy path, same '
                'replay, the same commands bit for bit'),
            Row('core.mppi.update.numpy', slow, 'ms', law, '<= 50', slow <= 50.0,
                f'{batch}, numpy path; baseline: one step of the default law'),
            Row('core.mppi.update.cpu', cpu_fast, 'ms', cpu_slow, '', None,
                'process CPU time per update (the noise thread included), numba kernels; '
                'baseline: the numpy path'),
            Row('core.mppi.update.thread', own_fast, 'ms', own_slow, '', None,
                'CPU time per update of the thread that runs it (the noise drawn on another: '
                'the wall time when a core is free for that), numba kernels; baseline: the '
                'numpy path'),
            Row('core.mppi.noise', noise, 'ms', fast, '', None,
                f'drawing one update\'s noise alone (2 x {p.time_steps} x {p.batch_size} '
                'float32 normals, the seeded stream); baseline: core.mppi.update')]
    n = 8
    per_robot = {c: _mppi_batch(c, n) * 1e3 for c in (True, False)}
    rows.append(Row(f'core.mppi.batch.n{n}', per_robot[True], 'ms/robot', per_robot[False], '',
                    None, f'one update of {n} robots at once (Optimizer.step), per robot, '
                    'numba kernels; baseline: the numpy path'))
    with tempfile.TemporaryDirectory() as cache:
        cold = _first_update(NUMBA_CACHE_DIR=cache)
        warm = _first_update(NUMBA_CACHE_DIR=cache)
    plain = _first_update(DPF_NUMBA='0')
    rows += [Row('core.mppi.first_update', warm, 's', plain, '', None,
                 'fresh process: import, path, first update with the kernels cached on disk '
                 '(import numba, load); baseline: the same with DPF_NUMBA=0'),
             Row('core.mppi.first_update.cold', cold, 's', plain, '', None,
                 'the same with an empty cache (compiling the kernels, once per install)')]
    return rows


def engine_rows() -> list[Row]:
    from dpf_sim.engines import make_engine

    options = PlantOptions(torque_limit=20.0)
    try:
        engines = {name: make_engine(name, P, options, substeps=2)
                   for name in ('mujoco', 'native')}
    except ImportError as err:
        return [Row('core.engine.mujoco.step', math.nan, 'us', None, '', None, str(err))]
    number, times = 200, {name: [] for name in engines}
    for _ in range(5):  # interleaved, so that load on the machine hits both alike
        for name, engine in engines.items():
            engine.reset(0.0, 0.0, 0.0, speed=1.0)

            def step(engine=engine) -> None:
                engine.step(1.0, 0.6, PERIOD)

            times[name] += per_call(step, number, 1)
    value = statistics.median(times['mujoco']) * 1e6
    baseline = statistics.median(times['native']) * 1e6
    return [Row('core.engine.mujoco.step', value, 'us', baseline, '<= 1000', value <= 1000.0,
                f'one {PERIOD} s period, 1 ms MuJoCo steps, driving and turning; median of '
                f'5 x {number}; baseline: the native engine, 2 RK4 substeps')]


def _circle_sweep() -> tuple[Any, dict[str, Any], int]:
    """The sweep of ``core.sweep`` and ``cluster.sweep``: 40 headings x 50 initial speeds,
    20 s each at 0.01 s, from the paper's start on its circle."""
    from dpf_control.analysis.sweep import SweepSpec, grid
    from dpf_control.core.paths.pathspec import parse_spec_text

    spec = SweepSpec(path=parse_spec_text('start 20 10 0; arc 10 360'),
                     config=ControllerConfig(stop_at_end=False), duration=20.0,
                     period=PERIOD, place='reference')
    runs = grid({'heading_deg': np.linspace(-180.0, 180.0, 40, endpoint=False).tolist(),
                 'initial_speed': np.linspace(0.0, 5.0, 50).tolist()})
    count = len(runs['heading_deg'])
    runs.update(x=[30.0] * count, y=[15.0] * count, desired_speed=[1.414] * count)
    return spec, runs, count


def sweep_rows() -> list[Row]:
    from dpf_control.analysis.sweep import run_sweep

    spec, runs, count = _circle_sweep()
    workers = min(2, os.cpu_count() or 1)
    start = time.perf_counter()
    table = run_sweep(spec, runs, workers=workers, chunk=500)
    wall = time.perf_counter() - start
    rate = count / wall
    projected = 10_000 / rate
    failed = int(table['failed'].sum())
    note = (f'{count} runs of 20 s at {PERIOD} s on the paper circle, {workers} workers, '
            f'{wall:.2f} s; {failed} failed')
    from dpf_control.analysis.sweep import run_settings

    scalar = []
    for i in (0, count // 2):      # the scalar loop on two of the runs, for the baseline
        start = time.perf_counter()
        closed_loop.run(spec.path, **run_settings(spec, runs, i))
        scalar.append(time.perf_counter() - start)
    scalar_100k = 100_000 * statistics.mean(scalar) / workers
    projected_100k = 100_000 / rate
    return [Row('core.sweep.runs_per_s', rate, 'runs/s', None, '', None, note),
            Row('core.sweep.10k_runs', projected, 's', None, '<= 60', projected <= 60.0,
                'projected from core.sweep.runs_per_s'),
            Row('core.sweep.100k_runs', projected_100k, 's', scalar_100k, '<= 60',
                projected_100k <= 60.0,
                f'projected from core.sweep.runs_per_s ({count} runs measured); baseline: the '
                f'scalar loop (closed_loop.run, 2 of the runs) x 100,000 / {workers} workers')]


def cluster_rows() -> list[Row]:
    """``cluster.sweep.dask2``: the sweep of ``core.sweep`` on a Dask cluster of 2 worker
    processes (one thread each) on this machine, reached at its ``tcp://127.0.0.1`` address as
    ``dpf_sweep --scheduler`` does (connecting included), against the local default (2 forked
    processes) in the same run; alternated twice, medians (target: ratio <= 1.3)."""
    from distributed import LocalCluster

    from dpf_control.analysis.executor import DaskExecutor, LocalExecutor
    from dpf_control.analysis.sweep import run_sweep

    spec, runs, count = _circle_sweep()
    walls: dict[str, list[float]] = {'local': [], 'dask': []}
    tables = {}
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host='127.0.0.1',
                      dashboard_address=None) as cluster:
        for _ in range(2):
            for kind in ('local', 'dask'):
                start = time.perf_counter()
                executor = (DaskExecutor(cluster.scheduler_address) if kind == 'dask'
                            else LocalExecutor(2))
                try:
                    tables[kind] = run_sweep(spec, runs, chunk=500, executor=executor)
                finally:
                    executor.close()
                walls[kind].append(time.perf_counter() - start)
    same = all(np.array_equal(tables['local'][k], tables['dask'][k], equal_nan=True)
               for k in tables['local'])
    local, dask = (statistics.median(walls[k]) for k in ('local', 'dask'))
    ratio = dask / local
    return [Row('cluster.sweep.dask2', dask, 's', local, 'ratio <= 1.3', ratio <= 1.3,
                f'{count} runs in 4 chunks: 2 Dask workers (LocalCluster, 127.0.0.1) against '
                f'2 local processes (baseline); walls local '
                f'{", ".join(f"{w:.1f}" for w in walls["local"])}, dask '
                f'{", ".join(f"{w:.1f}" for w in walls["dask"])} s; tables equal: {same}')]


def speed_plan_rows() -> list[Row]:
    path = parse_spec_text('start 0 0 0; line 6; arc 0.5 90; line 6; arc -0.6 180; line 6')
    medians = {}
    for on in (True, False):
        cfg = ControllerConfig(torque_limit=15.0, speed_plan=on)
        trace = closed_loop.run(path, cfg, plant_options=PlantOptions(torque_limit=15.0),
                                desired_speed=3.0, duration=20.0)
        samples = list(zip(trace.t.tolist(), trace.x.tolist(), trace.y.tolist(),
                           trace.yaw.tolist(), trace.v.tolist(), trace.w.tolist(), strict=True))
        ctl = Controller(cfg)
        times = []
        for _ in range(3):
            ctl.set_path(path, 0.0, 0.0, 0.0)
            for sample in samples:
                start = time.perf_counter()
                ctl.step(*sample, 3.0)
                times.append(time.perf_counter() - start)
        medians[on] = statistics.median(times) * 1e6
    tm = ControllerConfig(torque_limit=15.0).torque_model()
    plan_s = statistics.median(per_call(lambda: plan_speed(path, tm), 3, 3))
    return [Row('core.controller.step.speed_plan', medians[True], 'us', medians[False],
                'median <= 20', medians[True] <= 20.0,
                '15 N m, R 0.5/0.6 m arcs at 3 m/s, plan binding; baseline: plan off'),
            Row('core.speed_plan.plan', plan_s * 1e3, 'ms', None, '', None,
                f'plan_speed for that {path.length:.1f} m path, 0.05 m grid (per path change)')]


BATCH_MODES = {'dynamic': {'mode': 'path_following', 'law': 'paper', 'speed_plan': False},
               'robust': {'mode': 'path_following'},
               'tracking': {'mode': 'trajectory_tracking', 'law': 'paper'},
               'rpp': {'mode': 'regulated_pure_pursuit'}, 'stanley': {'mode': 'stanley'}}
"""The controllers of config/compare.yaml, by their names there."""


def batch_mode_rows() -> list[Row]:
    """Every mode on the batch core (``run_batch``, 200 robots on two line-and-arc paths,
    starts up to 1 m off) per robot-step, against the scalar loop (``closed_loop.run``) per
    step in the same run."""
    from dpf_control.core.loop.batch import run_batch
    from dpf_control.core.nodes.controller_params import PARAMETERS, config_from_values

    paths = [MIXED, parse_spec_text('start 0 0 0; line 3; arc 1.5 180; line 3; arc -1.5 180')]
    n, duration = 200, 3.0
    steps = round(duration / PERIOD) + 1
    rng = np.random.default_rng(5)
    poses = np.column_stack([rng.uniform(-1, 1, n), rng.uniform(-1, 1, n),
                             rng.uniform(-0.5, 0.5, n)])
    rows = []
    for name, overrides in BATCH_MODES.items():
        values = {k: default for k, (default, _) in PARAMETERS.items()}
        values.update(overrides)
        cfg = config_from_values(values)
        scalar, batch = [], []
        for _ in range(3):  # alternately, so that load affects both alike
            start = time.perf_counter()
            closed_loop.run(MIXED, cfg, initial_pose=(0.0, 0.5, 0.0), duration=duration)
            scalar.append((time.perf_counter() - start) / steps)
            start = time.perf_counter()
            run_batch([paths[i % 2] for i in range(n)], cfg, initial_poses=poses,
                      duration=duration)
            batch.append((time.perf_counter() - start) / steps / n)
        value, baseline = statistics.median(batch) * 1e6, statistics.median(scalar) * 1e6
        rows.append(Row(f'core.batch_modes.{name}.n{n}', value, 'us/robot-step', baseline, '',
                        None, f'{cfg.mode} on the batch core, {n} robots, {duration:g} s; '
                        'baseline: the scalar loop per step; median of 3'))
    return rows


def _loop_rate(n: int, steps: tuple[int, int]) -> float:
    """Robot-steps/s of ``run_batch`` with the default controller for ``n`` robots on the
    line-and-arc path (starts up to 0.5 m off, 1.5 m/s): the difference of two durations, so
    that the set-up (tables, speed plan) is not counted."""
    from dpf_control.core.loop.batch import run_batch

    rng = np.random.default_rng(2)
    poses = np.column_stack([rng.uniform(-0.5, 0.5, n), rng.uniform(-0.5, 0.5, n),
                             rng.uniform(-0.3, 0.3, n)])
    walls = []
    for count in steps:
        start = time.perf_counter()
        run_batch(MIXED, ControllerConfig(), initial_poses=poses, desired_speeds=1.5,
                  duration=count * PERIOD)
        walls.append(time.perf_counter() - start)
    return n * (steps[1] - steps[0]) / max(walls[1] - walls[0], 1e-9)


def batch_loop_rows() -> list[Row]:
    """``core.batch_loop.nN``: the batch closed loop (``run_batch``: the batch plant, 2 RK4
    substeps, and the default controller, ``adaptive_dob`` with the speed plan) in
    robot-steps/s for ``N = 1000, 10000``, against the batch plant alone (1 substep) in the same
    run (targets: >= 5e7 at N = 10000 and >= 3x the numpy path at N = 1000, both for a compiled
    step: this is the numpy path)."""
    rows = []
    for n, steps in ((1000, (20, 220)), (10_000, (5, 65))):   # the set-up: 0.3 ms a robot
        rates = [_loop_rate(n, steps) for _ in range(3)]
        plant, _ = _batch_plant_rate(n, repeats=3)
        rate = statistics.median(rates)
        target = '>= 5e7' if n == 10_000 else '>= 3x numpy'
        rows.append(Row(f'core.batch_loop.n{n}', rate, 'robot-steps/s', plant, target,
                        rate >= 5e7 if n == 10_000 else False,
                        f'numpy path (nothing compiled), median of 3, {steps[1] - steps[0]} '
                        'steps; baseline: core.batch_plant alone (1 substep)'))
    return rows


def _suite_tasks(with_mppi: bool) -> tuple[list[Any], list[Any]]:
    from dpf_control.analysis.benchmark import family_files
    from dpf_control.analysis.compare import load_cases, load_controllers

    cases = load_cases(family_files())
    controllers = [c for c in load_controllers() if (c.name == 'mppi') == with_mppi]
    return cases, controllers


def suite_rows() -> list[Row]:
    """``compare.suite``: ``dpf_compare``'s whole suite (``config/benchmark``, 282 cases) x the
    controllers of ``config/compare.yaml`` with a batch core, 2 worker processes, wall time
    (target < 15 s), against the scalar core for the same runs in the same run (projected:
    every 47th run on the scalar core in this process, per simulated step, x the suite's steps
    / 2 workers). ``compare.suite.mppi``: MPPI (scalar core) on the suite, projected from 3 of
    its cases cut to 8 s; ``compare.suite.all``: both (the whole ``config/compare.yaml``).
    Takes minutes."""
    from dataclasses import replace

    from dpf_control.analysis.compare import Case, run_all, run_one

    cases, controllers = _suite_tasks(False)
    workers = 2
    tasks = [(c, k) for c in cases for k in controllers]

    def steps(task: Any) -> int:
        return round(task[0].run.duration / task[0].run.control_period) + 1

    total = sum(steps(t) for t in tasks)
    sample = tasks[::47]
    start = time.perf_counter()
    for task in sample:
        run_one(task)
    per_step = (time.perf_counter() - start) / sum(steps(t) for t in sample)
    scalar = per_step * total / workers
    before = os.times()
    start = time.perf_counter()
    rows = run_all(cases, controllers, workers=workers)
    wall = time.perf_counter() - start
    after = os.times()
    cpu = (after.children_user + after.children_system
           - before.children_user - before.children_system)
    mppi_cases, (mppi,) = _suite_tasks(True)
    picked = [Case(c.family, replace(c.run, duration=8.0)) for c in mppi_cases[::100]]
    start = time.perf_counter()
    for case in picked:
        run_one((case, mppi))
    mppi_step = (time.perf_counter() - start) / sum(steps((c, mppi)) for c in picked)
    mppi_wall = mppi_step * sum(steps((c, mppi)) for c in mppi_cases) / workers
    names = ', '.join(c.name for c in controllers)
    return [Row('compare.suite', wall, 's', scalar, '< 15', wall < 15.0,
                f'{len(rows)} runs ({names}) on the batch core, {workers} workers, CPU '
                f'{cpu:.0f} s; baseline: the scalar core projected from {len(sample)} runs'),
            Row('compare.suite.mppi', mppi_wall, 's', None, '', None,
                f'MPPI on the scalar core, {len(mppi_cases)} runs, projected from '
                f'{len(picked)} cases cut to 8 s, {workers} workers'),
            Row('compare.suite.all', wall + mppi_wall, 's', scalar + mppi_wall, '< 15',
                wall + mppi_wall < 15.0, 'compare.suite + compare.suite.mppi (baseline: the '
                'scalar projection + compare.suite.mppi)')]


def protection_rows() -> list[Row]:
    """``core.controller.step.protected``: the step given joint states (slip detection,
    traction limit, anti-windup, the envelope) against the step on odometry alone, the same
    replay in the same run."""
    path = parse_spec_text('start 0 0 0; line 6; arc 0.6 90; line 3; arc -0.6 90; line 6')
    cfg = ControllerConfig(torque_limit=20.0, stop_at_end=True)
    trace = closed_loop.run(path, cfg, plant_options=PlantOptions(slip=True, mu=0.3,
                                                                  torque_limit=20.0),
                            desired_speed=2.0, duration=20.0, initial_pose=(0.0, 0.3, 0.0),
                            engine='native')
    assert trace.effort is not None
    st, effort = trace.states.tolist(), trace.effort.tolist()   # floats, as a node has them
    samples = list(zip(trace.t.tolist(), trace.x.tolist(), trace.y.tolist(),
                       trace.yaw.tolist(), trace.v.tolist(), trace.w.tolist(), strict=True))
    wheels = [Wheels(st[k][5], st[k][6], effort[k][0], effort[k][1], st[k][9])
              for k in range(len(samples))]
    times: dict[bool, list[float]] = {True: [], False: []}
    for _ in range(3):
        for guarded in (True, False):   # alternately, so that load affects both alike
            ctl = Controller(cfg)
            ctl.set_path(path, 0.0, 0.3, 0.0)
            clock = time.perf_counter
            for sample, wheel in zip(samples, wheels, strict=True):
                given = wheel if guarded else None
                start = clock()
                ctl.step(*sample, 2.0, wheels=given)
                times[guarded].append(clock() - start)
    on, off = (statistics.median(times[g]) * 1e6 for g in (True, False))
    slipping = int((trace.slip_speed() > 0.05).sum())
    return [Row('core.controller.step.protected', on, 'us', off, 'median <= 20', on <= 20.0,
                f'given joint states: slip detection, traction limit, anti-windup, envelope '
                f'(mu 0.3, 20 N m, R 0.6 m arcs at 2 m/s, {slipping} of {len(samples)} steps '
                'slipping); baseline: the same replay on odometry alone')]


BENCHMARKS = (plant_rows, sincos_rows, batch_plant_rows, slip_rows, controller_rows,
              speed_plan_rows, protection_rows, mppi_rows, engine_rows, sweep_rows, cluster_rows,
              batch_mode_rows, batch_loop_rows, suite_rows)
