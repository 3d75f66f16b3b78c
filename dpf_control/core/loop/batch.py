"""The closed loop for ``N`` robots at once in numpy: :func:`run_batch`.

:func:`run_batch` drives the batch controller of the robots' mode
(:class:`~dpf_control.core.law.batch_controller.BatchController` for the dynamic laws,
:class:`~dpf_control.core.peers.batch.BatchVelocityController` for the velocity-level peers:
:func:`make_batch_controller`) with :class:`~dpf_sim.integrate.BatchPlant` exactly as
:func:`~dpf_control.core.loop.closed_loop.run` drives one robot, and accumulates per-robot metrics
on the fly (:class:`BatchResult`). The robots may follow different paths.

No ROS here (the package's pure core).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from dpf_control.core.law.batch_controller import ALIGN, BatchController, BatchOutput
from dpf_control.core.law.controller import VELOCITY_MODES, ControllerConfig
from dpf_control.core.law.regime import Regime
from dpf_control.core.loop.closed_loop import Trace
from dpf_control.core.paths.path import GeometricPath
from dpf_control.core.peers.batch import BATCH_VELOCITY_MODES, BatchVelocityController
from dpf_sim.integrate import BatchPlant
from dpf_sim.model import SLIP_STATE_SIZE, STATE_SIZE
from dpf_sim.noise import NoiseOptions
from dpf_sim.params import PlantOptions, RobotParams

__all__ = [
    'BATCH_MODES',
    'FAIL_NONFINITE',
    'FAIL_NOT_CONVERGED',
    'FAIL_WRONG_WAY',
    'RECORD_FIELDS',
    'BatchResult',
    'make_batch_controller',
    'run_batch',
]

Array = np.ndarray
Column = float | np.ndarray
SpeedInput = float | Sequence[float] | np.ndarray | Callable[[float], 'float | np.ndarray']

BATCH_MODES = ('path_following', 'trajectory_tracking', *BATCH_VELOCITY_MODES)
"""The modes :func:`run_batch` runs."""

RECORD_FIELDS = ('x', 'y', 'yaw', 'v', 'w', 'tau_r', 'tau_l', 'h1', 'h1_dot', 'regime')
"""What ``record_fields`` may name: base_link's true pose and twist, the torques commanded and
the controller's ``h_1``, its rate and regime code."""

FAIL_NONFINITE = 1
"""Failure bit: a non-finite state or torque, or a singular decoupling matrix."""
FAIL_NOT_CONVERGED = 2
"""Failure bit: ``|h_1|`` was not below the tolerance at the end (or never after ``hold``)."""
FAIL_WRONG_WAY = 4
"""Failure bit: at the end the heading is more than ``follow_exit_angle`` from the path
direction, or the robot moves against its direction of travel (path following only)."""

@dataclass
class BatchResult:
    """Per-robot outcome of :func:`run_batch` (arrays of shape ``(N,)`` unless noted).

    Metrics, accumulated over the control steps ``t_k = k T`` (``k = 0 .. n - 1``):

    * ``converge_time``: the first ``t_k`` after which ``|h_1| < tol`` holds to the end, i.e.
      ``t_{j+1}`` for the last sample ``j`` with ``|h_1| >= tol`` (``0`` if there is none,
      ``nan`` if it is the last sample). ``h_1`` is the true cross-track distance of ``P_l`` to
      the controller's current segment (the tracking error norm for trajectory tracking); it is
      the controller's own ``h_1`` when there is no measurement noise.
    * ``peak_torque``: the largest ``max(|tau_r|, |tau_l|)`` commanded.
    * ``rms_cross_track``: ``sqrt(mean h_1^2)`` over the samples from ``converge_time`` on
      (``nan`` if not converged).
    * ``align_time``: time spent in the ``align`` regime.
    * ``failure``: bit flags :data:`FAIL_NONFINITE`, :data:`FAIL_NOT_CONVERGED` (no
      ``converge_time``, or one later than ``t_end - hold``), :data:`FAIL_WRONG_WAY`.
    """

    t_end: float
    final_state: np.ndarray       # (N, 7) true plant states at t_end; (N, 10) with slip
    segment: np.ndarray
    regime: np.ndarray            # final regime codes (Regime)
    finished: np.ndarray
    final_h1: np.ndarray
    final_speed: np.ndarray       # forward speed of P_o
    converge_time: np.ndarray
    peak_torque: np.ndarray
    rms_cross_track: np.ndarray
    align_time: np.ndarray
    failure: np.ndarray           # int bit flags
    histories: dict[int, Trace]   # recorded robots, by index
    records: dict[str, np.ndarray] = field(default_factory=dict)
    """``record_fields`` of every robot at every step, ``(steps, N)`` each."""

    @property
    def failed(self) -> np.ndarray:
        return self.failure != 0

    @property
    def converged(self) -> np.ndarray:
        return (self.failure & FAIL_NOT_CONVERGED) == 0

    def columns(self) -> dict[str, np.ndarray]:
        """The per-robot metrics as named columns (for a table)."""
        return {
            'converge_time': self.converge_time,
            'peak_torque': self.peak_torque,
            'rms_cross_track': self.rms_cross_track,
            'final_h1': self.final_h1,
            'final_speed': self.final_speed,
            'align_time': self.align_time,
            'final_segment': self.segment,
            'finished': self.finished,
            'failure': self.failure,
            'failed': self.failed,
        }


def _robot_column(values: list[float]) -> Column:
    arr = np.asarray(values, dtype=float)
    return float(arr[0]) if len(arr) == 1 else arr


class _Noise:
    """Per-robot :class:`MeasurementNoise` streams, drawn in blocks (the same numbers)."""

    def __init__(self, options: list[NoiseOptions]) -> None:
        self.index = np.flatnonzero([o.enabled for o in options])
        chosen = [options[i] for i in self.index]
        self.position = np.array([o.position for o in chosen])
        self.yaw = np.array([o.yaw for o in chosen])
        self.linear = np.array([o.linear for o in chosen])
        self.angular = np.array([o.angular for o in chosen])
        self.any_yaw = bool(np.any(self.yaw != 0.0))
        self._rngs = [np.random.default_rng(o.seed) for o in chosen]
        self._block = max(1, min(64, 2_000_000 // max(1, 9 * len(chosen))))
        self._draws = np.empty((0, len(chosen), 9))
        self._next = 0

    @property
    def enabled(self) -> bool:
        return self.index.size > 0

    def sample(self) -> np.ndarray:
        """``(E, 9)`` standard normals: each robot's next ``standard_normal(9)``."""
        if self._next == len(self._draws):
            self._draws = np.stack([g.standard_normal((self._block, 9)) for g in self._rngs],
                                   axis=1)
            self._next = 0
        out = self._draws[self._next]
        self._next += 1
        return out


def _as_noise(noise: NoiseOptions | Sequence[NoiseOptions] | None, n: int) -> list[NoiseOptions]:
    if noise is None:
        return [NoiseOptions()] * n
    if isinstance(noise, NoiseOptions):
        return [replace(noise, seed=noise.seed + i) for i in range(n)]
    options = list(noise)
    if len(options) != n:
        raise ValueError(f'expected {n} noise options, got {len(options)}')
    return options


def make_batch_controller(path: GeometricPath | Sequence[GeometricPath],
                          configs: ControllerConfig | Sequence[ControllerConfig], size: int
                          ) -> BatchController | BatchVelocityController:
    """The batch core of the robots' mode (one mode for all): ``BatchController`` for the
    dynamic laws, ``BatchVelocityController`` for Regulated Pure Pursuit and Stanley
    (:data:`BATCH_MODES`; ``ValueError`` for a mode without a batch core)."""
    first = configs if isinstance(configs, ControllerConfig) else next(iter(configs), None)
    if first is not None and first.mode in BATCH_VELOCITY_MODES:
        return BatchVelocityController(path, configs, size)
    if first is not None and first.mode in VELOCITY_MODES:
        raise ValueError(f'mode {first.mode!r} has no batch core (yet); use closed_loop.run')
    return BatchController(path, configs, size)


def run_batch(
    path: GeometricPath | Sequence[GeometricPath],
    configs: ControllerConfig | Sequence[ControllerConfig] | None = None,
    *,
    initial_poses: np.ndarray | Sequence[Sequence[float]],
    initial_speeds: float | Sequence[float] | np.ndarray = 0.0,
    desired_speeds: SpeedInput = 1.0,
    plant_params: RobotParams | Sequence[RobotParams] | None = None,
    plant_options: PlantOptions | Sequence[PlantOptions] | None = None,
    duration: float = 10.0,
    period: float = 0.01,
    substeps: int = 1,
    noise: NoiseOptions | Sequence[NoiseOptions] | None = None,
    record: Sequence[int] = (),
    converge_tolerance: float = 0.05,
    hold: float = 0.0,
    plant_changes: Sequence[tuple[float, PlantOptions | Sequence[PlantOptions]]] = (),
    record_fields: Sequence[str] = (),
) -> BatchResult:
    """Simulate ``N`` closed loops for ``duration`` s; robot ``i`` is
    ``closed_loop.run(path[i], configs[i], plant_params=plant_params[i],
    initial_pose=initial_poses[i], initial_speed=initial_speeds[i],
    desired_speed=desired_speeds[i], noise=noise[i], ...)``.

    ``initial_poses``: ``(N, 3)`` base_link poses ``(x, y, yaw)``. ``path``, ``configs``,
    ``plant_params``: one for all or one per robot (``configs`` all of one mode);
    ``plant_params=None`` uses each robot's controller model (no modelling error), as
    ``closed_loop.run`` does. ``desired_speeds``: a
    number, ``(N,)`` numbers, or a function of ``t`` returning either. ``noise``: one
    :class:`NoiseOptions` (robot ``i`` gets ``seed + i``) or one per robot. ``record``: indices
    of robots whose full :class:`~dpf_control.core.loop.closed_loop.Trace` is kept. ``hold``: a
    robot counts as converged only if it is within ``converge_tolerance`` from ``t_end - hold`` on.
    ``plant_options``: one for all or one per robot; robot ``i`` applies its commands
    ``command_delay`` periods late. ``plant_changes``: ``(t, options)`` as in
    ``closed_loop.run`` (the delays stay those of ``plant_options``). With slip for any robot
    (``PlantOptions.slip``) the states have ten entries and the controllers measure the
    chassis twist, as in ``closed_loop.run``. ``record_fields``: names of
    :data:`RECORD_FIELDS` kept for every robot at every step (``BatchResult.records``; less
    memory than a :class:`Trace` per robot).
    """
    poses = np.asarray(initial_poses, dtype=float)
    if poses.ndim == 1:
        poses = poses[None, :]
    if poses.ndim != 2 or poses.shape[1] != 3 or len(poses) == 0:
        raise ValueError(f'initial_poses must have shape (N, 3), got {poses.shape}')
    if not np.all(np.isfinite(poses)):
        raise ValueError('initial_poses must be finite')
    n = len(poses)
    if not (math.isfinite(period) and period > 0.0):
        raise ValueError(f'period must be positive, got {period}')
    if not (math.isfinite(duration) and duration >= 0.0):
        raise ValueError(f'duration must be >= 0, got {duration}')
    if substeps < 1:
        raise ValueError(f'substeps must be >= 1, got {substeps}')
    configs = ControllerConfig() if configs is None else configs
    clist = [configs] * n if isinstance(configs, ControllerConfig) else list(configs)
    ctl = make_batch_controller(path, clist, n)
    if plant_params is None:
        plist = [cfg.model for cfg in clist]
    elif isinstance(plant_params, RobotParams):
        plist = [plant_params] * n
    else:
        plist = list(plant_params)
        if len(plist) != n:
            raise ValueError(f'expected {n} plant params, got {len(plist)}')
    uniform = all(p == plist[0] for p in plist)
    if plant_options is None or isinstance(plant_options, PlantOptions):
        olist = [plant_options or PlantOptions()] * n
    else:
        olist = list(plant_options)
        if len(olist) != n:
            raise ValueError(f'expected {n} plant options, got {len(olist)}')
    same_options = all(o == olist[0] for o in olist)
    if uniform and not same_options:
        uniform = False
        plist = [plist[0]] * n
    plant = BatchPlant(plist[0] if uniform else plist, olist[0] if same_options else olist)
    delays = np.array([o.command_delay for o in olist])
    max_delay = int(delays.max())
    # torques in flight: slot k % (max_delay + 1) holds the command of step k
    queue = np.zeros((max_delay + 1, 2, n)) if max_delay else None
    changes = sorted(plant_changes, key=lambda item: item[0])
    used = [plist[0]] if uniform else plist
    d_p = _robot_column([p.d for p in used])
    hr_p = _robot_column([0.5 * p.r for p in used])
    c_p = _robot_column([p.c for p in used])
    b_p = _robot_column([p.b for p in used])
    r_p = _robot_column([p.r for p in used])
    v0 = np.broadcast_to(np.asarray(initial_speeds, dtype=float), (n,))
    if callable(desired_speeds):
        speed_at = desired_speeds
    else:
        fixed = np.broadcast_to(np.asarray(desired_speeds, dtype=float), (n,))

        def speed_at(_t: float) -> np.ndarray:
            return fixed

    meas_noise = _Noise(_as_noise(noise, n))

    # state_from_pose(x_o, y_o, yaw, p, speed=v0); with slip the three slips, zero (rolling)
    slips = any(o.slip for o in olist) or any(
        o.slip for _, new in plant_changes
        for o in ([new] if isinstance(new, PlantOptions) else new))
    size = SLIP_STATE_SIZE if slips else STATE_SIZE
    x_o0, y_o0, yaw0 = poses[:, 0], poses[:, 1], poses[:, 2]
    rows = np.zeros((size, n)) if slips else np.empty((7, n))
    rows[0] = x_o0 + d_p * np.cos(yaw0)
    rows[1] = y_o0 + d_p * np.sin(yaw0)
    rows[2] = yaw0
    rows[3:5] = 0.0
    rows[5] = (v0 + b_p * 0.0) / r_p
    rows[6] = (v0 - b_p * 0.0) / r_p
    ctl.reset(x_o0, y_o0, yaw0)

    steps = round(duration / period) + 1
    rec = [int(i) for i in record]
    for i in rec:
        if not 0 <= i < n:
            raise ValueError(f'record index {i} out of range for {n} robots')
    hist = {name: np.empty((steps, len(rec))) for name in (
        't', 'x', 'y', 'yaw', 'v', 'w', 'tau_r', 'tau_l', 'h1', 'h1_dot', 'segment', 'det',
        'finished', 'x_ref', 'y_ref', 'regime')}
    hist_states = np.empty((steps, len(rec), size))
    inv_2b = _robot_column([1.0 / (2.0 * p.b) for p in used])
    unknown = sorted(set(record_fields) - set(RECORD_FIELDS))
    if unknown:
        raise ValueError(f'unknown record field(s) {unknown}; known: {RECORD_FIELDS}')
    records = {name: np.empty((steps, n)) for name in record_fields}

    last_bad = np.full(n, -1)
    sum_sq = np.zeros(n)
    count = np.zeros(n)
    peak = np.zeros(n)
    align_steps = np.zeros(n)
    nonfinite = np.zeros(n, dtype=bool)
    cs, sn = np.empty(n), np.empty(n)
    tracking = ctl.mode == 'trajectory_tracking'
    out: BatchOutput | None = None
    h_true = np.zeros(n)
    v = np.zeros(n)
    with np.errstate(all='ignore'):
        for k in range(steps):
            t = k * period
            while changes and changes[0][0] <= t + 1e-9:
                new = changes.pop(0)[1]
                plant.set_options(new if isinstance(new, PlantOptions) else list(new))
                if slips:   # a robot without slip from now on rolls on at its wheel rates
                    rows[7:10, [not o.slip for o in plant.option_list]] = 0.0
            phi = rows[2]
            np.sin(phi, out=sn)
            np.cos(phi, out=cs)
            x_o = rows[0] - d_p * cs
            y_o = rows[1] - d_p * sn
            if slips:   # the chassis (odometry), not the wheels (model.chassis_twist)
                v = (r_p * (rows[5] + rows[6]) + rows[7] + rows[8]) * 0.5
                w = (r_p * (rows[5] - rows[6]) + rows[7] - rows[8]) * inv_2b
            else:
                v = hr_p * (rows[5] + rows[6])
                w = c_p * (rows[5] - rows[6])
            m_x, m_y, m_yaw, m_v, m_w = x_o, y_o, phi, v, w
            trig: tuple[Array, Array] | None = (cs, sn)
            if meas_noise.enabled:
                draw = meas_noise.sample()
                idx = meas_noise.index
                m_x, m_y, m_yaw, m_v, m_w = (a.copy() for a in (x_o, y_o, phi, v, w))
                m_x[idx] = x_o[idx] + meas_noise.position * draw[:, 0]
                m_y[idx] = y_o[idx] + meas_noise.position * draw[:, 1]
                m_yaw[idx] = phi[idx] + meas_noise.yaw * draw[:, 2]
                m_v[idx] = v[idx] + meas_noise.linear * draw[:, 3]
                m_w[idx] = w[idx] + meas_noise.angular * draw[:, 4]
                if meas_noise.any_yaw:
                    trig = None
            out = ctl.step(t, m_x, m_y, m_yaw, m_v, m_w, speed_at(t), trig)
            # metrics
            if not meas_noise.enabled:
                h_true = out.h1
            else:
                e = ctl.e
                x_l, y_l = x_o + e * cs, y_o + e * sn
                if tracking:
                    h_true = np.hypot(out.x_ref - x_l, out.y_ref - y_l)
                else:
                    h_true = ctl.distance_to_path(x_l, y_l)
            bad = ~(np.abs(h_true) < converge_tolerance)
            last_bad = np.where(bad, k, last_bad)
            sum_sq = np.where(bad, 0.0, sum_sq + h_true * h_true)
            count = np.where(bad, 0.0, count + 1.0)
            np.maximum(peak, np.maximum(np.abs(out.tau_r), np.abs(out.tau_l)), out=peak)
            align_steps += out.regime == ALIGN
            nonfinite |= out.failed
            if records:
                for name, value in (('x', x_o), ('y', y_o), ('yaw', phi), ('v', v), ('w', w),
                                    ('tau_r', out.tau_r), ('tau_l', out.tau_l), ('h1', out.h1),
                                    ('h1_dot', out.h1_dot), ('regime', out.regime)):
                    if name in records:
                        records[name][k] = value
            if rec:
                for name, value in (('t', t), ('x', x_o), ('y', y_o), ('yaw', phi), ('v', v),
                                    ('w', w), ('tau_r', out.tau_r), ('tau_l', out.tau_l),
                                    ('h1', out.h1), ('h1_dot', out.h1_dot),
                                    ('segment', out.segment), ('det', out.det_phi),
                                    ('finished', out.finished), ('x_ref', out.x_ref),
                                    ('y_ref', out.y_ref), ('regime', out.regime)):
                    hist[name][k] = np.broadcast_to(value, (n,))[rec]
                hist_states[k] = rows[:, rec].T
            if k + 1 < steps:
                tau_r, tau_l = out.tau_r, out.tau_l
                if queue is not None:
                    queue[k % (max_delay + 1), 0] = tau_r
                    queue[k % (max_delay + 1), 1] = tau_l
                    src = k - delays
                    slot = src % (max_delay + 1)
                    cols = np.arange(n)
                    tau_r = np.where(src >= 0, queue[slot, 0, cols], 0.0)
                    tau_l = np.where(src >= 0, queue[slot, 1, cols], 0.0)
                plant.advance(rows, tau_r, tau_l, period, substeps, trig=(cs, sn))
    assert out is not None
    t_end = (steps - 1) * period
    final = rows.T.copy()
    nonfinite |= ~np.all(np.isfinite(final), axis=1)
    converged_at = (last_bad + 1) * period
    converge_time = np.where(last_bad < steps - 1, converged_at, math.nan)
    with np.errstate(invalid='ignore', divide='ignore'):
        rms = np.where(count > 0, np.sqrt(sum_sq / count), math.nan)
    failure = np.where(nonfinite, FAIL_NONFINITE, 0)
    late = ~(converge_time <= t_end - hold)
    failure |= np.where(late, FAIL_NOT_CONVERGED, 0)
    if not tracking:
        with np.errstate(invalid='ignore'):
            wrong = ~(out.cos_psi >= ctl.cos_exit) | (ctl.direction * v < -0.05)
        failure |= np.where(wrong, FAIL_WRONG_WAY, 0)
    histories = {}
    for j, i in enumerate(rec):
        histories[i] = Trace(
            t=hist['t'][:, j].copy(), x=hist['x'][:, j].copy(), y=hist['y'][:, j].copy(),
            yaw=hist['yaw'][:, j].copy(), v=hist['v'][:, j].copy(), w=hist['w'][:, j].copy(),
            tau=np.column_stack([hist['tau_r'][:, j], hist['tau_l'][:, j]]),
            h1=hist['h1'][:, j].copy(), h1_dot=hist['h1_dot'][:, j].copy(),
            segment=hist['segment'][:, j].astype(int), det_phi=hist['det'][:, j].copy(),
            finished=hist['finished'][:, j].astype(bool),
            regime=[Regime(int(c)) for c in hist['regime'][:, j]],
            states=hist_states[:, j].copy(), x_ref=hist['x_ref'][:, j].copy(),
            y_ref=hist['y_ref'][:, j].copy())
    return BatchResult(
        t_end=t_end, final_state=final, segment=out.segment.copy(), regime=out.regime.copy(),
        finished=out.finished.copy(), final_h1=np.asarray(h_true, dtype=float).copy(),
        final_speed=np.broadcast_to(v, (n,)).copy(), converge_time=converge_time,
        peak_torque=peak, rms_cross_track=np.where(late, math.nan, rms),
        align_time=align_steps * period, failure=failure.astype(np.int64),
        histories=histories, records=records)
