"""Nav2's MPPI controller (``nav2_mppi_controller``, Jazzy) for a batch of robots, and the
``mppi`` mode that runs it for one robot behind the wheel PI loop.

Model Predictive Path Integral control (Williams et al. 2016, "Aggressive driving with model
predictive path integral control"; Nav2's optimizer by Budyakov and Macenski). One update, as
``Optimizer::evalControl`` does it (robots as the leading axis ``N``; ``B`` = ``batch_size``
sequences of ``T`` = ``time_steps`` steps of ``dt`` = ``model_dt``):

1. Sample ``u_b = u + eps_b`` around the current sequence ``u = (vx_t, wz_t)``, ``eps``
   normal with standard deviations ``vx_std``, ``wz_std`` (new noise every update when
   ``regenerate_noises``, as Nav2's shipped parameters have it).
2. Motion model (differential drive, :func:`rollout`): the velocities ``v_0`` = the measured
   ``(v, w)`` and ``v_t = clamp(u_{t-1}, v_{t-1} + a_min dt, v_{t-1} + a_max dt)`` (the
   acceleration limits, mirrored when reversing; the clamped controls replace the samples, as in
   Nav2); poses by explicit Euler: ``yaw_t = yaw + sum_{k<=t} wz_k dt``,
   ``x_t = x + sum_{k<=t} vx_k cos(yaw_{k-1}) dt`` (``yaw_{-1}`` the current heading).
3. Critics (:mod:`dpf_control.core.peers.mppi_critics`): the cost ``S_b`` of each rollout.
4. Control cost and softmax: ``S_b += gamma / vx_std^2 sum_t vx_t (u_b - u)_vx,t`` (and for
   ``wz``), weights ``w_b = exp(-(S_b - min S) / lambda) / sum``, ``lambda`` = ``temperature``;
   ``u <- sum_b w_b u_b``, clipped to ``[vx_min, vx_max]``, ``|wz| <= wz_max`` and limited
   step to step by the accelerations.
5. Savitzky-Golay smoothing (:func:`savitzky_golay`) of ``u`` with the last four commands as
   its past; the command is ``u_1`` (``u_0`` with no shift), then ``u`` is shifted one step
   for the next update (warm start; the last step repeated).

The mode (:class:`Mppi`) updates at ``controller_frequency`` (Nav2's 20 Hz) and holds the
command between updates while the wheel PI runs at the control period. The path handler's part
(:class:`PathWindow`): the path sampled every ``path_resolution`` (a planner's path), the point
nearest the robot searched within ``pose_search_distance`` of the last one (the path before it
pruned, so progress only goes forward), the local path ``prune_distance`` long from there; on
a new path the sample nearest to the robot (Nav2's plan starts at the robot; a benchmark path
need not). Goal checker (Nav2's stateful ``SimpleGoalChecker``): once within
``goal_dist_tolerance`` of the end (latched) and within ``goal_yaw_tolerance`` of its heading
the command is zero; finished at rest. The goal (the checker and the critics' distance to it)
counts only once the local path reaches the path's end: Nav2 measures the straight distance
from anywhere, which on a path that comes back near its end (a closed circle) would stop the
robot there or hand over to the goal critics early. A negative desired speed runs MPPI
configured for a reversing robot: ``vx_min = v_d``, ``vx_max = -mppi.vx_min``,
PreferForwardCritic off, PathAngleCritic without directional preference (Nav2's mode 1) and the
end heading reversed. Robots draw their noise from their own generators seeded by
``(seed, robot index)``: a batch gives each robot what it gets alone.

Numbers are float32, as Nav2's (and numpy's float32 ``sin``/``cos`` are SIMD, several times
faster here than float64's). Steps 2-3 and the control cost run either as whole-array numpy
operations or as the numba kernels of :mod:`~dpf_control.core.peers.mppi_kernels` (numba
installed and ``DPF_NUMBA`` not ``0``), with the same results bit for bit; sums over the
steps (the control cost, the smoother) are taken in a fixed order for that.
"""

from __future__ import annotations

import math
import os
import threading
import weakref
from dataclasses import dataclass

import numpy as np

from dpf_control.core.law.controller import ControllerConfig, PreparedPlan
from dpf_control.core.law.regime import Regime
from dpf_control.core.paths.geometry import wrap_angle
from dpf_control.core.paths.path import GeometricPath
from dpf_control.core.peers.mppi_critics import (
    LocalPath,
    Needs,
    Rollouts,
    Situation,
    Terms,
    arc_lengths,
    combine,
    needs,
    rollout_terms,
)
from dpf_control.core.peers.velocity import VelocityCommand, VelocityController
from dpf_control.core.peers.velocity_params import MppiParams

DTYPE = np.float32
"""Number type of the sampled controls and rollouts (Nav2's ``float``)."""
SAVITZKY_GOLAY = np.array([-21.0, 14.0, 39.0, 54.0, 59.0, 54.0, 39.0, 14.0, -21.0]) / 231.0
"""Nav2's smoothing window: the 9-point quadratic Savitzky-Golay coefficients (the centre)."""
_STOP_SPEED = 0.01
"""Below this speed (m/s) and yaw rate (rad/s) the robot counts as at rest at the goal."""
HORIZON_MARGIN = 1.2
"""The local path is at least this many times the distance the horizon covers at vx_max."""


@dataclass(frozen=True)
class Limits:
    """Per robot ``(N,)``: the forward speed window and whether it prefers forward motion."""

    vx_max: np.ndarray
    vx_min: np.ndarray
    prefer_forward: np.ndarray


def speed_limits(v_d: np.ndarray, p: MppiParams) -> Limits:
    """``vx_max = v_d``, ``vx_min`` = ``mppi.vx_min`` for ``v_d > 0``; mirrored for a reversing
    robot (``v_d < 0``: ``[v_d, -vx_min]``, no forward preference); ``[0, 0]`` for ``v_d = 0``."""
    v_d = np.asarray(v_d, dtype=float)
    forward, back = v_d > 0.0, v_d < 0.0
    vx_max = np.where(forward, v_d, np.where(back, -p.vx_min, 0.0))
    vx_min = np.where(forward, p.vx_min, np.where(back, v_d, 0.0))
    return Limits(vx_max, vx_min, ~back)


def clamp_by_accel(last: np.ndarray, value: np.ndarray, dec: float | np.ndarray,
                   acc: float | np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Nav2's acceleration clamp: ``value`` within ``[last + dec, last + acc]`` moving forward
    (``last > 0``), ``[last - acc, last - dec]`` otherwise (``dec < 0 < acc`` per step): with
    ``s = +-1`` the direction, ``last + s clip(s (value - last), dec, acc)``. ``dec``, ``acc``
    may be arrays of ``value``'s shape (numpy's ``maximum`` against a scalar is many times
    slower on float32 here)."""
    sign = (last > 0.0).astype(value.dtype)
    sign *= 2.0
    sign -= 1.0
    step = np.subtract(value, last, out=out)
    step *= sign
    np.maximum(step, dec, out=step)
    np.minimum(step, acc, out=step)
    step *= sign
    step += last
    return step


def _accumulate(a: np.ndarray) -> np.ndarray:
    """``cumsum`` along the first axis, in place (a loop over rows: faster than numpy's
    ``cumsum`` on the first axis of ``(T, N, B)`` arrays)."""
    for j in range(1, a.shape[0]):
        a[j] += a[j - 1]
    return a


def rollout(pose: np.ndarray, speed: np.ndarray, vx: np.ndarray, wz: np.ndarray,
            p: MppiParams, heading: np.ndarray | None = None) -> Rollouts:
    """The differential-drive motion model (step 2 of the module docstring) on sampled controls
    stored time first in buffers of ``T + 1`` rows, ``(T + 1, N, B)`` (each step contiguous):
    ``vx[1:]``, ``wz[1:]`` hold the samples and are clamped in place (all but the last, which
    no step uses), row 0 is set to the measured ``speed`` ``(N, 2)``; ``heading`` (a buffer of
    the same shape, or a new one) gets the robot's heading (``pose`` ``(N, 3)``) in row 0 and
    the yaw after each step below it. The rollouts' arrays are views of the buffers: their
    velocities ``vx[:T]``, yaw ``heading[1:]``."""
    dt = p.model_dt
    t = vx.shape[0] - 1
    dtype = vx.dtype
    heading = np.empty_like(vx) if heading is None else heading
    vx[0] = speed[:, 0, None]
    wz[0] = speed[:, 1, None]
    heading[0] = pose[:, 2, None]
    dv_hi, dv_lo = np.full_like(vx[0], p.ax_max * dt), np.full_like(vx[0], p.ax_min * dt)
    dw = p.az_max * dt
    for j in range(t - 1):          # v_{j+1} = clamp(u_j) around v_j
        clamp_by_accel(vx[j], vx[j + 1], dv_lo, dv_hi, out=vx[j + 1])
        np.maximum(wz[j + 1], wz[j] - dw, out=wz[j + 1])
        np.minimum(wz[j + 1], wz[j] + dw, out=wz[j + 1])
    turned = _accumulate(wz[:t] * dtype.type(dt))
    np.add(turned, heading[0], out=heading[1:])
    step = vx[:t] * dtype.type(dt)
    x = _accumulate(step * np.cos(heading[:t]))
    x += pose[:, 0, None].astype(dtype)
    y = _accumulate(step * np.sin(heading[:t]))
    y += pose[:, 1, None].astype(dtype)
    return Rollouts(x, y, heading[1:], vx[:t], wz[:t], dt)


def softmax_weights(costs: np.ndarray, temperature: float) -> np.ndarray:
    """``exp(-(S - min S) / lambda)``, normalised over the batch (last axis)."""
    e = np.exp(-(costs - costs.min(axis=-1, keepdims=True)) / temperature)
    return e / e.sum(axis=-1, keepdims=True)


def control_sum(u: np.ndarray, samples: np.ndarray) -> np.ndarray:
    """``sum_t u_t (u_b,t - u_t)`` ``(N, B)`` for the sequence ``u`` ``(N, T)`` and samples
    ``(T, N, B)``, summed over the steps in order (numpy's sum over the first axis, as the
    critics' sums; the compiled kernel does the same)."""
    ut = u.T[:, :, None]
    return (ut * (samples - ut)).sum(axis=0)


def control_cost(u: np.ndarray, samples: np.ndarray, gamma: float, std: float) -> np.ndarray:
    """Nav2's control cost ``gamma / std^2 sum_t u_t (u_b,t - u_t)``, ``(N, B)``, for the
    sequence ``u`` ``(N, T)`` and samples ``(T, N, B)`` (:func:`control_sum`)."""
    return gamma / (std * std) * control_sum(u, samples)


def constrain_sequence(vx: np.ndarray, wz: np.ndarray, lim: Limits,
                       p: MppiParams) -> None:
    """Nav2's ``applyControlSequenceConstraints`` on ``(N, T)`` sequences, in place: clip to the
    speed window, then limit each step's change from the one before by the accelerations (a
    recursion: a loop over the steps in floats)."""
    dt = p.model_dt
    dec, acc, dw = p.ax_min * dt, p.ax_max * dt, p.az_max * dt
    for n, (v_row, w_row) in enumerate(zip(vx.tolist(), wz.tolist(), strict=True)):
        lo, hi = float(lim.vx_min[n]), float(lim.vx_max[n])
        v_last = min(max(v_row[0], lo), hi)
        w_last = min(max(w_row[0], -p.wz_max), p.wz_max)
        v_row[0], w_row[0] = v_last, w_last
        for j in range(1, len(v_row)):
            v = min(max(v_row[j], lo), hi)
            if v_last > 0.0:
                v = min(max(v, v_last + dec), v_last + acc)
            else:
                v = min(max(v, v_last - acc), v_last - dec)
            w = min(max(w_row[j], -p.wz_max), p.wz_max)
            w = min(max(w, w_last - dw), w_last + dw)
            v_row[j], w_row[j] = v_last, w_last = v, w
        vx[n], wz[n] = v_row, w_row


def savitzky_golay(seq: np.ndarray, history: np.ndarray) -> np.ndarray:
    """Nav2's ``savitskyGolayFilter`` of ``(N, T)`` sequences with ``(N, 4)`` past values.

    ``out_i = sum_k c_k e_{i+k}``, ``k = 0..8`` (summed in that order), for ``i < T - 1`` over
    the extended sequence ``e = (h_0..h_3, u_0..u_{T-1}, u_{T-1} x 4)`` (the past before, the
    last value repeated after), ``c`` = :data:`SAVITZKY_GOLAY`; the last value is kept.
    Sequences shorter than 21 are returned unchanged, as in Nav2.
    """
    t = seq.shape[1]
    if t - 1 < 20:
        return seq.copy()
    ext = np.concatenate([history, seq, np.repeat(seq[:, -1:], 4, axis=1)], axis=1)
    coefficients = SAVITZKY_GOLAY.astype(seq.dtype)
    out = seq.copy()
    smooth = out[:, :-1]
    np.multiply(ext[:, :t - 1], coefficients[0], out=smooth)
    for k in range(1, len(coefficients)):
        smooth += coefficients[k] * ext[:, k:k + t - 1]
    return out


class Optimizer:
    """Nav2's MPPI optimizer for ``n`` robots at once (module docstring, steps 1-5).

    The sampled controls and rollouts are float32, as Nav2's; sequences ``vx``, ``wz`` are
    ``(N, T)``. ``compiled``: the hot loops by the numba kernels of
    :mod:`~dpf_control.core.peers.mppi_kernels` (the same results, bit for bit) or by numpy;
    ``None`` takes :data:`~dpf_control.core.peers.mppi_kernels.ENABLED` (numba installed and
    not disabled by ``DPF_NUMBA=0``). The rollouts an update returns live in buffers that the
    next update overwrites.
    """

    def __init__(self, params: MppiParams, n: int = 1, compiled: bool | None = None) -> None:
        self.params = params
        self.n = n
        self.compiled = _use_kernels(compiled)
        self._drawing: threading.Thread | None = None
        self._failure: BaseException | None = None
        self.reset()

    def reset(self) -> None:
        """Zero sequences and smoother history; noise generators re-seeded."""
        self._finish_drawing()
        p, n = self.params, self.n
        self.vx = np.zeros((n, p.time_steps), dtype=DTYPE)
        self.wz = np.zeros((n, p.time_steps), dtype=DTYPE)
        self.history = np.zeros((n, 2, 4), dtype=DTYPE)
        self.rngs = [np.random.default_rng([p.seed, i]) for i in range(n)]
        self._noise = np.empty((n, 2, p.time_steps, p.batch_size), dtype=DTYPE)
        rows = (p.time_steps + 1, n, p.batch_size)
        self._vx, self._wz, self._heading = (np.empty(rows, dtype=DTYPE) for _ in range(3))
        if self.compiled:
            rows = (p.time_steps, n, p.batch_size)
            self._x, self._y, self._cos, self._sin = (np.empty(rows, dtype=DTYPE)
                                                      for _ in range(4))
            self._turned = np.empty(p.batch_size, dtype=DTYPE)
        self._draw()
        self._draw_ahead()

    def _fill(self, rngs: list[np.random.Generator]) -> None:
        """The noise buffer from ``rngs``, one generator per robot."""
        for rng, out in zip(rngs, self._noise, strict=True):
            rng.standard_normal(dtype=DTYPE, out=out)
        self._noise[:, 0] *= DTYPE(self.params.vx_std)
        self._noise[:, 1] *= DTYPE(self.params.wz_std)

    def _draw(self) -> None:
        """New noise now (after the one being drawn ahead, if any)."""
        self._finish_drawing()
        self._fill(self.rngs)

    def _draw_ahead(self) -> None:
        """With ``regenerate_noises``, draw the next update's noise on a thread of its own, as
        Nav2's ``NoiseGenerator`` does, while this update goes on (numpy draws without the
        GIL, the kernels run without it): called once the noise has been added to the
        sequence. Each generator still draws the same numbers in the same order."""
        if not self.params.regenerate_noises:
            return

        def fill(rngs: list[np.random.Generator]) -> None:
            try:
                self._fill(rngs)
            except BaseException as err:   # handed to the thread that waits for the noise
                self._failure = err

        self._drawing = threading.Thread(target=fill, args=(list(self.rngs),),
                                         name='mppi-noise', daemon=True)
        _DRAWING.add(self)
        self._drawing.start()

    def _finish_drawing(self) -> None:
        """Wait for the noise being drawn ahead, if any."""
        if self._drawing is None:
            return
        self._drawing.join()
        self._drawing = None
        _DRAWING.discard(self)
        failure, self._failure = self._failure, None
        if failure is not None:
            raise failure

    def noise(self) -> tuple[np.ndarray, np.ndarray]:
        """The noise of the next update, ``(T, N, B)`` for ``vx`` and ``wz``."""
        self._finish_drawing()
        return (np.moveaxis(self._noise[:, 0], 0, 1), np.moveaxis(self._noise[:, 1], 0, 1))

    def step(self, pose: np.ndarray, speed: np.ndarray, path: LocalPath,
             situation: Situation) -> tuple[np.ndarray, np.ndarray, Rollouts]:
        """One update: ``(vx, wz)`` commands ``(N,)`` each and the last batch of rollouts."""
        p = self.params
        path, situation = _float32_path(path), _float32_situation(situation)
        lim = Limits(situation.vx_max, situation.vx_min, situation.prefer_forward)
        need = needs(p, situation)
        vx, wz = self._vx, self._wz
        for _ in range(p.iteration_count):
            if self._drawing is not None:
                self._finish_drawing()
            elif p.regenerate_noises:
                self._draw()
            if self.compiled:
                r, terms, sum_vx, sum_wz = self._evaluate(pose, speed, path, situation, need)
            else:
                noise_vx, noise_wz = self.noise()
                np.add(self.vx.T[:, :, None], noise_vx, out=vx[1:])       # (T, N, B)
                np.add(self.wz.T[:, :, None], noise_wz, out=wz[1:])
                self._draw_ahead()
                r = rollout(pose, speed, vx, wz, p, self._heading)
                terms = rollout_terms(r, path, situation, p, need)
                sum_vx, sum_wz = control_sum(self.vx, vx[1:]), control_sum(self.wz, wz[1:])
            costs = combine(terms, path, situation, p)
            costs += p.gamma / (p.vx_std * p.vx_std) * sum_vx
            costs += p.gamma / (p.wz_std * p.wz_std) * sum_wz
            w = softmax_weights(costs, p.temperature).astype(DTYPE)
            self.vx = np.einsum('nb,tnb->nt', w, vx[1:])
            self.wz = np.einsum('nb,tnb->nt', w, wz[1:])
            if self.compiled:
                self._constrain(lim)
            else:
                constrain_sequence(self.vx, self.wz, lim, p)
        self.vx = savitzky_golay(self.vx, self.history[:, 0])
        self.wz = savitzky_golay(self.wz, self.history[:, 1])
        k = 1 if p.shift_control_sequence else 0
        self.history = np.concatenate(
            [self.history[:, :, 1:], np.stack([self.vx[:, k], self.wz[:, k]], axis=1)[:, :, None]],
            axis=2)
        cmd_v, cmd_w = self.vx[:, k].astype(float), self.wz[:, k].astype(float)
        if p.shift_control_sequence:
            for seq in (self.vx, self.wz):
                seq[:, :-1] = seq[:, 1:].copy()
        return cmd_v, cmd_w, r

    def _evaluate(self, pose: np.ndarray, speed: np.ndarray, path: LocalPath, s: Situation,
                  need: Needs) -> tuple[Rollouts, Terms, np.ndarray, np.ndarray]:
        """Steps 2-3 and the control cost sums by the compiled kernels (what the numpy branch
        of :meth:`step` computes, with the same bits)."""
        from dpf_control.core.peers import mppi_kernels as kernels

        p, f = self.params, DTYPE
        dt = p.model_dt
        vx, wz, heading, x, y = self._vx, self._wz, self._heading, self._x, self._y
        t = p.time_steps
        vx[0] = speed[:, 0, None]
        wz[0] = speed[:, 1, None]
        heading[0] = pose[:, 2, None]
        u_vx, u_wz = np.ascontiguousarray(self.vx), np.ascontiguousarray(self.wz)
        kernels.clamp_and_turn(u_vx, u_wz, self._noise, vx, wz, heading, self._turned,
                               f(p.ax_min * dt), f(p.ax_max * dt), f(p.az_max * dt), f(dt))
        self._draw_ahead()
        np.cos(heading[:t], out=self._cos)
        np.sin(heading[:t], out=self._sin)
        n, b = self.n, p.batch_size
        out = np.empty((7, n, b), dtype=DTYPE)
        nearest = np.empty((n, b), dtype=np.int64)
        kernels.positions_and_terms(
            vx, wz, heading, self._cos, self._sin, x, y, pose[:, 0].astype(f),
            pose[:, 1].astype(f), f(dt), u_vx, u_wz, s.vx_max, s.vx_min, s.goal_x, s.goal_y,
            s.goal_yaw, path.x, path.y, need.goal, need.goal_angle, need.twirling, *out,
            nearest)

        def align(furthest: np.ndarray, step: int) -> np.ndarray:
            term = np.empty((n, b), dtype=DTYPE)
            kernels.path_align(x, y, step, arc_lengths(path), path.x, path.y,
                               np.maximum(furthest, 1).astype(np.int64), term)
            return term

        terms = Terms(x[-1], y[-1], heading[t], out[0] if need.constraint else None,
                      out[3] if need.goal else None, out[4] if need.goal_angle else None,
                      out[1] if need.prefer_forward else None,
                      out[2] if need.twirling else None,
                      nearest if need.furthest else None, align)
        return Rollouts(x, y, heading[1:], vx[:t], wz[:t], dt), terms, out[5], out[6]

    def _constrain(self, lim: Limits) -> None:
        """:func:`constrain_sequence` by its compiled kernel."""
        from dpf_control.core.peers import mppi_kernels as kernels

        p = self.params
        dt = p.model_dt
        self.vx, self.wz = np.ascontiguousarray(self.vx), np.ascontiguousarray(self.wz)
        kernels.constrain(self.vx, self.wz, lim.vx_min, lim.vx_max, p.wz_max, p.ax_min * dt,
                          p.ax_max * dt, p.az_max * dt)


_DRAWING: weakref.WeakSet[Optimizer] = weakref.WeakSet()
"""Optimizers drawing noise on a thread: a fork waits for them (a child would otherwise copy
a half-drawn buffer and generator)."""


def _finish_all_drawing() -> None:
    for optimizer in list(_DRAWING):
        optimizer._finish_drawing()


os.register_at_fork(before=_finish_all_drawing)


def _use_kernels(compiled: bool | None) -> bool:
    """Whether an optimizer runs the compiled kernels (``None``: when they are enabled)."""
    if compiled is False:
        return False
    from dpf_control.core.peers import mppi_kernels as kernels

    if compiled and not kernels.ENABLED:
        raise ValueError('the compiled MPPI kernels need numba (not installed, or '
                         'DPF_NUMBA=0)')
    return kernels.ENABLED


def _float32_situation(s: Situation) -> Situation:
    """``s`` with its numbers float32, as the rollouts (no copy when they are)."""
    def f(a: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(a, dtype=DTYPE)
    return Situation(f(s.x), f(s.y), f(s.yaw), f(s.vx_max), f(s.vx_min), f(s.goal_x),
                     f(s.goal_y), f(s.goal_yaw), np.asarray(s.has_goal, dtype=bool),
                     np.asarray(s.prefer_forward, dtype=bool))


def _float32_path(path: LocalPath) -> LocalPath:
    """``path`` with float32 points (no copy when they are)."""
    def f(a: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(a, dtype=DTYPE)
    return LocalPath(f(path.x), f(path.y), f(path.yaw), path.count)


class PathWindow:
    """Nav2's path handler on a path sampled every ``path_resolution``, for ``n`` robots: the
    pruned start of each robot and the local path from it (module docstring)."""

    def __init__(self, path: GeometricPath, params: MppiParams, prolong: bool, n: int = 1) -> None:
        self.path = path
        self.params = params
        self.prolong = prolong
        step = params.path_resolution
        count = max(1, math.ceil(path.length / step - 1e-9))
        s = np.linspace(0.0, path.length, count + 1)
        self.x = np.array([path.point_at(v)[0] for v in s])
        self.y = np.array([path.point_at(v)[1] for v in s])
        self.yaw = np.array([path.heading_at(v) for v in s])
        self.start = np.zeros(n, dtype=int)
        self._search = max(1, math.floor(params.pose_search_distance / step + 1e-9))

    def _extend(self, points: int) -> None:
        """Prolong the samples along the end tangent to at least ``points`` (no stop at end)."""
        have = len(self.x)
        if points <= have:
            return
        step = self.params.path_resolution
        k = np.arange(1, points - have + 1) * step
        h = self.path.end_heading
        self.x = np.concatenate([self.x, self.x[have - 1] + k * math.cos(h)])
        self.y = np.concatenate([self.y, self.y[have - 1] + k * math.sin(h)])
        self.yaw = np.concatenate([self.yaw, np.full(len(k), h)])

    def locate(self, x: np.ndarray, y: np.ndarray) -> None:
        """Move each robot's start to its nearest sample within the search distance ahead."""
        idx = self.start[:, None] + np.arange(self._search + 1)
        if self.prolong:
            self._extend(int(idx.max()) + 1)
        idx = np.minimum(idx, len(self.x) - 1)
        d2 = (self.x[idx] - x[:, None]) ** 2 + (self.y[idx] - y[:, None]) ** 2
        self.start = idx[np.arange(len(idx)), np.argmin(d2, axis=1)]

    def reaches_end(self, length: np.ndarray) -> np.ndarray:
        """Whether the local path ``length`` long ends at the path's end (never when the path
        is prolonged): only then does the goal count (``(N,)``)."""
        counts = np.floor(length / self.params.path_resolution + 1e-9).astype(int) + 1
        return (self.start + counts > len(self.x) - 1) & (not self.prolong)

    def local(self, length: np.ndarray) -> LocalPath:
        """The local paths ``length`` ``(N,)`` long from each start, padded to one width."""
        step = self.params.path_resolution
        counts = np.floor(length / step + 1e-9).astype(int) + 1
        width = int(counts.max())
        if self.prolong:
            self._extend(int(self.start.max()) + width)
        last = len(self.x) - 1
        idx = self.start[:, None] + np.arange(width)
        counts = np.minimum(counts, last - self.start + 1)
        idx = np.minimum(idx, (self.start + counts - 1)[:, None])
        return LocalPath(self.x[idx].astype(DTYPE), self.y[idx].astype(DTYPE),
                         self.yaw[idx].astype(DTYPE), counts)


def goal_yaw(path: GeometricPath, v_d: float) -> float:
    """The heading to end with: the path's, reversed for a robot driving backwards along it
    (the poses of a reversing robot's path face the way the robot does)."""
    return path.end_heading + (math.pi if v_d < 0.0 else 0.0)


def local_length(p: MppiParams, vx_max: np.ndarray) -> np.ndarray:
    """``max(prune_distance, 1.2 |vx| T dt)`` with the larger speed bound (module docstring of
    :mod:`~dpf_control.core.peers.velocity_params`)."""
    return np.maximum(p.prune_distance, HORIZON_MARGIN * np.abs(vx_max) * p.time_steps
                      * p.model_dt)


class Mppi(VelocityController):
    """Nav2's MPPI for one robot (module docstring), then the wheel PI."""

    @staticmethod
    def lead_for(config: ControllerConfig) -> float:
        """MPPI steers base_link itself."""
        return 0.0

    def configure(self, config: ControllerConfig, *, replan: bool = True) -> None:
        """Replace the configuration; a change of ``mppi.*`` or ``stop_at_end`` starts the
        optimizer and the path window anew (Nav2 resets on a parameter change too)."""
        old = (self.config.velocity.mppi, self.config.stop_at_end)
        super().configure(config, replan=replan)
        if (config.velocity.mppi, config.stop_at_end) != old and self.path is not None:
            self.reset()

    def reset(self) -> None:
        p = self.config.velocity.mppi
        self.optimizer = Optimizer(p, 1)
        assert self.path is not None
        self.window = PathWindow(self.path, p, prolong=not self.config.stop_at_end)
        self._goal_xy = False
        self._goal = False
        self._done = False
        self._since: float | None = None
        self._held = (0.0, 0.0)
        self.updates = 0
        """MPPI updates since the path was set."""
        self.last_rollouts: Rollouts | None = None
        """The rollouts of the last update (in the optimizer's buffers: the next overwrites)."""

    def set_path(self, path: GeometricPath, x_o: float, y_o: float, phi: float,
                 plan: PreparedPlan | None = None) -> None:
        """Take a new path; MPPI's local path starts at the sample nearest to the robot."""
        super().set_path(path, x_o, y_o, phi)
        self.window.start[:] = np.argmin((self.window.x - x_o) ** 2 + (self.window.y - y_o) ** 2)

    def _length(self, v_d: float) -> np.ndarray:
        lim = speed_limits(np.array([v_d]), self.config.velocity.mppi)
        return local_length(self.config.velocity.mppi, np.maximum(lim.vx_max, -lim.vx_min))

    def _due(self, dt: float) -> bool:
        period = 1.0 / self.config.velocity.mppi.controller_frequency
        if self._since is None:
            self._since = 0.0
            return True
        self._since += dt
        if self._since < period - 1e-9:
            return False
        self._since = self._since - period if self._since < 2.0 * period else 0.0
        return True

    def command(self, x_o: float, y_o: float, phi: float, v: float, w: float, v_d: float,
                dt: float) -> VelocityCommand:
        cfg, p, path = self.config, self.config.velocity.mppi, self.path
        assert path is not None
        self.segment, proj = path.locate(x_o, y_o, self.segment)
        h = proj.distance
        fx, fy = proj.foot
        if self._done:
            return VelocityCommand(0.0, 0.0, h, Regime.FINISHED, True, fx, fy)
        if not self._due(dt):
            regime = Regime.GOAL if self._goal else Regime.MPPI
            return VelocityCommand(*self._held, h, regime, False, fx, fy)
        self.window.locate(np.array([x_o]), np.array([y_o]))
        in_view = cfg.stop_at_end and bool(self.window.reaches_end(self._length(v_d))[0])
        if in_view and not self._goal:
            ex, ey = path.end
            self._goal_xy = self._goal_xy or math.hypot(ex - x_o, ey - y_o) < (
                p.goal_dist_tolerance)
            self._goal = self._goal_xy and abs(wrap_angle(goal_yaw(path, v_d) - phi)) < (
                p.goal_yaw_tolerance)
        if self._goal:
            self._held = (0.0, 0.0)
            self._done = abs(v) < _STOP_SPEED and abs(w) < _STOP_SPEED
            return VelocityCommand(0.0, 0.0, h, Regime.GOAL, self._done, fx, fy)
        vx, wz = self._update(x_o, y_o, phi, v, w, v_d)
        self._held = (vx, wz)
        return VelocityCommand(vx, wz, h, Regime.MPPI, False, fx, fy)

    def _update(self, x_o: float, y_o: float, phi: float, v: float, w: float,
                v_d: float) -> tuple[float, float]:
        p, path = self.config.velocity.mppi, self.path
        assert path is not None
        lim = speed_limits(np.array([v_d]), p)
        self.window.locate(np.array([x_o]), np.array([y_o]))
        length = self._length(v_d)
        local = self.window.local(length)
        stop = self.config.stop_at_end and bool(self.window.reaches_end(length)[0])
        ex, ey = path.end
        def one(value: float) -> np.ndarray:
            return np.array([value], dtype=DTYPE)
        situation = Situation(one(x_o), one(y_o), one(phi), one(lim.vx_max[0]),
                              one(lim.vx_min[0]), one(ex), one(ey), one(goal_yaw(path, v_d)),
                              np.array([stop]), lim.prefer_forward)
        vx, wz, r = self.optimizer.step(np.array([[x_o, y_o, phi]]), np.array([[v, w]]),
                                        local, situation)
        self.updates += 1
        self.last_rollouts = r
        return float(vx[0]), float(wz[0])
