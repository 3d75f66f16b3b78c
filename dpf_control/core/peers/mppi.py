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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dpf_control.core.law.controller import ControllerConfig, PreparedPlan
from dpf_control.core.law.regime import Regime
from dpf_control.core.paths.geometry import wrap_angle
from dpf_control.core.paths.path import GeometricPath
from dpf_control.core.peers.mppi_critics import LocalPath, Rollouts, Situation, score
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


def rollout(pose: np.ndarray, speed: np.ndarray, cvx: np.ndarray, cwz: np.ndarray,
            p: MppiParams) -> Rollouts:
    """The differential-drive motion model (step 2 of the module docstring) on sampled controls
    stored time first, ``(T, N, B)`` (each step contiguous); ``cvx``, ``cwz`` are clamped in
    place. ``pose`` ``(N, 3)``, ``speed`` ``(N, 2)``."""
    dt = p.model_dt
    t = cvx.shape[0]
    dtype = cvx.dtype
    vx = np.empty_like(cvx)
    wz = np.empty_like(cwz)
    vx[0] = speed[:, 0, None]
    wz[0] = speed[:, 1, None]
    dv_hi, dv_lo = np.full_like(vx[0], p.ax_max * dt), np.full_like(vx[0], p.ax_min * dt)
    dw = p.az_max * dt
    last_v, last_w = vx[0], wz[0]
    for j in range(t - 1):          # v_{j+1} = clamp(u_j) around v_j
        last_v = clamp_by_accel(last_v, cvx[j], dv_lo, dv_hi, out=cvx[j])
        np.maximum(cwz[j], last_w - dw, out=cwz[j])
        last_w = np.minimum(cwz[j], last_w + dw, out=cwz[j])
    vx[1:] = cvx[:-1]
    wz[1:] = cwz[:-1]
    yaw = _accumulate(wz * dtype.type(dt))
    yaw += pose[:, 2, None].astype(dtype)
    heading = np.empty_like(yaw)
    heading[0] = pose[:, 2, None]
    heading[1:] = yaw[:-1]
    step = vx * dtype.type(dt)
    x = _accumulate(step * np.cos(heading))
    x += pose[:, 0, None].astype(dtype)
    y = _accumulate(step * np.sin(heading))
    y += pose[:, 1, None].astype(dtype)
    return Rollouts(x, y, yaw, vx, wz, dt)


def softmax_weights(costs: np.ndarray, temperature: float) -> np.ndarray:
    """``exp(-(S - min S) / lambda)``, normalised over the batch (last axis)."""
    e = np.exp(-(costs - costs.min(axis=-1, keepdims=True)) / temperature)
    return e / e.sum(axis=-1, keepdims=True)


def control_cost(u: np.ndarray, samples: np.ndarray, gamma: float, std: float) -> np.ndarray:
    """Nav2's control cost ``gamma / std^2 sum_t u_t (u_b,t - u_t)``, ``(N, B)``, for the
    sequence ``u`` ``(N, T)`` and samples ``(T, N, B)``."""
    return gamma / (std * std) * np.einsum('tn,tnb->nb', u.T, samples - u.T[:, :, None])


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

    ``out_i = sum_k c_k e_{i+k}``, ``k = 0..8``, for ``i < T - 1`` over the extended sequence
    ``e = (h_0..h_3, u_0..u_{T-1}, u_{T-1} x 4)`` (the past before, the last value repeated
    after), ``c`` = :data:`SAVITZKY_GOLAY`; the last value is kept. Sequences shorter than 21
    are returned unchanged, as in Nav2.
    """
    t = seq.shape[1]
    if t - 1 < 20:
        return seq.copy()
    ext = np.concatenate([history, seq, np.repeat(seq[:, -1:], 4, axis=1)], axis=1)
    windows = np.lib.stride_tricks.sliding_window_view(ext, 9, axis=1)[:, :t - 1]
    out = seq.copy()
    out[:, :-1] = windows @ SAVITZKY_GOLAY.astype(seq.dtype)
    return out


class Optimizer:
    """Nav2's MPPI optimizer for ``n`` robots at once (module docstring, steps 1-5).

    The sampled controls and rollouts are float32, as Nav2's; sequences ``vx``, ``wz`` are
    ``(N, T)``.
    """

    def __init__(self, params: MppiParams, n: int = 1) -> None:
        self.params = params
        self.n = n
        self.reset()

    def reset(self) -> None:
        """Zero sequences and smoother history; noise generators re-seeded."""
        p, n = self.params, self.n
        self.vx = np.zeros((n, p.time_steps), dtype=DTYPE)
        self.wz = np.zeros((n, p.time_steps), dtype=DTYPE)
        self.history = np.zeros((n, 2, 4), dtype=DTYPE)
        self.rngs = [np.random.default_rng([p.seed, i]) for i in range(n)]
        self._noise = np.empty((n, 2, p.time_steps, p.batch_size), dtype=DTYPE)
        self._draw()

    def _draw(self) -> None:
        for rng, out in zip(self.rngs, self._noise, strict=True):
            rng.standard_normal(dtype=DTYPE, out=out)
        self._noise[:, 0] *= DTYPE(self.params.vx_std)
        self._noise[:, 1] *= DTYPE(self.params.wz_std)

    def noise(self) -> tuple[np.ndarray, np.ndarray]:
        """The noise of the next update, ``(T, N, B)`` for ``vx`` and ``wz``."""
        return (np.moveaxis(self._noise[:, 0], 0, 1), np.moveaxis(self._noise[:, 1], 0, 1))

    def step(self, pose: np.ndarray, speed: np.ndarray, path: LocalPath,
             situation: Situation) -> tuple[np.ndarray, np.ndarray, Rollouts]:
        """One update: ``(vx, wz)`` commands ``(N,)`` each and the last batch of rollouts."""
        p = self.params
        lim = Limits(situation.vx_max, situation.vx_min, situation.prefer_forward)
        for _ in range(p.iteration_count):
            if p.regenerate_noises:
                self._draw()
            noise_vx, noise_wz = self.noise()
            cvx = self.vx.T[:, :, None] + noise_vx                    # (T, N, B)
            cwz = self.wz.T[:, :, None] + noise_wz
            r = rollout(pose, speed, cvx, cwz, p)
            costs = score(r, path, situation, p)
            costs += control_cost(self.vx, cvx, p.gamma, p.vx_std)
            costs += control_cost(self.wz, cwz, p.gamma, p.wz_std)
            w = softmax_weights(costs, p.temperature).astype(DTYPE)
            self.vx = np.einsum('nb,tnb->nt', w, cvx)
            self.wz = np.einsum('nb,tnb->nt', w, cwz)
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
        situation = Situation(*(np.array([value], dtype=DTYPE) for value in (
            x_o, y_o, phi, lim.vx_max[0], lim.vx_min[0], ex, ey, goal_yaw(path, v_d))),
            np.array([stop]), lim.prefer_forward)
        vx, wz, r = self.optimizer.step(np.array([[x_o, y_o, phi]]), np.array([[v, w]]),
                                        local, situation)
        self.updates += 1
        self.last_rollouts = r
        return float(vx[0]), float(wz[0])
