"""The controller for ``N`` robots at once in numpy: :class:`BatchController`.

:class:`BatchController` is :class:`~dpf_control.core.law.controller.Controller` vectorised over
robots, each on its own :class:`~dpf_control.core.paths.path.GeometricPath` or all on one:
robot ``i`` behaves as ``Controller(configs[i])`` (same formulas, evaluated in the same order,
same regime switching with hysteresis, same segment switching, end stop and torque scaling), each
with its own path, current segment, regime, desired speed, gains, ``L``, model (mass errors) and
limits.
:func:`~dpf_control.core.loop.batch.run_batch` drives it with
:class:`~dpf_sim.integrate.BatchPlant` exactly as :func:`~dpf_control.core.loop.closed_loop.run`
drives one robot. Both agree with the scalar code to rounding (a few ``1e-15`` relative in one
step, where libm and numpy differ by an ulp; about ``1e-12`` over a 20 s run).

The control law (sections 2.2-2.5) is not written here: the step calls the scalar controller's
functions (:mod:`dpf_control.core.law.control_step`, :mod:`dpf_control.core.law.decoupling`,
:mod:`dpf_control.core.law.robust`) on arrays of one value per robot, with
:data:`~dpf_control.core.law.ops.ARRAY_OPS`; what is left here is the paths as tables
(:class:`~dpf_control.core.paths.tables.PathTables`: projection, segment switching; the speed
plans), the per-robot state and invalid input. The robust and adaptive
laws are per robot too: robots without a part of a law keep its state at rest (zero disturbance and
integrals, the model's parameters) and use the paper's computed torque.

Differences from the scalar code: no re-acquisition of the path (``Controller.relocate``:
simulated robots are never moved and their time never goes back); and, for states the scalar
code does not survive, a singular decoupling matrix (``|det Phi| < 1e-12``, where
:func:`~dpf_control.core.law.decoupling.solve2_terms` raises for one robot) gives zero torque and
the robot is flagged ``failed``.

No ROS here (the package's pure core).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import fields
from types import SimpleNamespace
from typing import Any, NamedTuple

import numpy as np

from dpf_control.core.law import control_step, robust
from dpf_control.core.law.controller import VELOCITY_MODES, ControllerConfig, speed_plan_for
from dpf_control.core.law.decoupling import SOLVE_TOL, reference_point
from dpf_control.core.law.regime import Regime
from dpf_control.core.law.robust import ARRAY_OPS, LawState
from dpf_control.core.paths.path import GeometricPath
from dpf_control.core.paths.tables import PathTables
from dpf_sim.params import RobotParams

__all__ = [
    'ALIGN',
    'FINISHED',
    'FOLLOW',
    'GOAL',
    'INVALID',
    'PURSUIT',
    'ROTATE',
    'STANLEY',
    'TRACKING',
    'BatchController',
    'BatchOutput',
    'distinct_configs',
]

Array = np.ndarray
Column = float | np.ndarray

_CODES = (Regime.FOLLOW, Regime.ALIGN, Regime.TRACKING, Regime.INVALID, Regime.FINISHED,
          Regime.GOAL, Regime.ROTATE, Regime.PURSUIT, Regime.STANLEY)
FOLLOW, ALIGN, TRACKING, INVALID, FINISHED, GOAL, ROTATE, PURSUIT, STANLEY = (int(r)
                                                                             for r in _CODES)
"""The regimes a batch step reports (``BatchOutput.regime``): their codes are those of
:class:`~dpf_control.core.law.regime.Regime`, as the scalar controllers' and ``~/state``'s (the
last five are the velocity-level peers')."""


class _PlanTables:
    """Every robot's :class:`~dpf_control.core.law.speed_plan.SpeedPlan` as flat tables.

    Robots whose configuration has no binding plan get one cell per segment with
    ``v_lim = inf`` (never binding, as in ``Controller``). :meth:`lookup` is
    :meth:`SpeedPlan.lookup` term by term.
    """

    def __init__(self, start: np.ndarray, cells: np.ndarray, ds: np.ndarray,
                 inv_ds: np.ndarray, node_s: np.ndarray, x: np.ndarray, u: np.ndarray,
                 row: np.ndarray | int) -> None:
        self.start, self.cells, self.ds, self.inv_ds = start, cells, ds, inv_ds
        self.node_s, self.x, self.u, self.row = node_s, x, u, row

    @classmethod
    def build(cls, tables: PathTables, distinct: Sequence[ControllerConfig],
              index: np.ndarray | None) -> _PlanTables | None:
        """The plans of every (path, configuration) pair of the robots; ``index``: each robot's
        configuration in ``distinct`` (None: one for all)."""
        n = tables.size
        path_of = np.zeros(n, dtype=np.intp) if tables.index is None else tables.index
        config_of = np.zeros(n, dtype=np.intp) if index is None else np.asarray(index)
        pairs = sorted(set(zip(path_of.tolist(), config_of.tolist(), strict=True)))
        plans = {(p, c): speed_plan_for(tables.paths[p], distinct[c]) for p, c in pairs}
        if not any(plan is not None and plan.binds for plan in plans.values()):
            return None
        start: list[int] = []
        cells: list[int] = []
        ds: list[float] = []
        inv_ds: list[float] = []
        node_s: list[float] = []
        x: list[float] = []
        u: list[float] = []
        block = {}
        bases = np.cumsum([0] + [len(path.segments) for path in tables.paths])
        for (p, c), plan in plans.items():
            path = tables.paths[p]
            nseg = len(path.segments)
            block[p, c] = len(start) - int(bases[p])     # + a robot's row: its entry
            base = len(x)
            if plan is None or not plan.binds:
                start += [base + i for i in range(nseg)]
                cells += [1] * nseg
                ds += [seg.length for seg in path.segments]
                inv_ds += [1.0 / seg.length for seg in path.segments]
                node_s += [0.0] * nseg
                x += [math.inf] * nseg
                u += [0.0] * nseg
                continue
            start += [base + i for i in plan.start]
            cells += list(plan.cells)
            ds += list(plan.ds)
            inv_ds += list(plan.inv_ds)
            node_s += list(plan.node_s)
            x += list(plan.x)
            u += list(plan.u)
        row: np.ndarray | int
        if len(pairs) == 1:
            row = block[pairs[0]]
        else:
            row = np.array([block[p, c] for p, c in zip(path_of.tolist(), config_of.tolist(),
                                                        strict=True)], dtype=np.intp)
        return cls(np.asarray(start, dtype=np.intp), np.asarray(cells, dtype=np.intp),
                   np.asarray(ds), np.asarray(inv_ds), np.asarray(node_s), np.asarray(x),
                   np.asarray(u), row)

    def lookup(self, seg: np.ndarray, s: Column) -> tuple[np.ndarray, np.ndarray]:
        """``(v_lim, u)`` for each robot at arc length ``s`` on its segment (row) ``seg``."""
        k = self.row + seg
        n = self.cells.take(k)
        s = np.minimum(np.where(s >= 0.0, s, 0.0), n * self.ds.take(k))   # NaN (invalid): 0
        j = np.minimum((s * self.inv_ds.take(k)).astype(np.intp), n - 1)
        i = self.start.take(k) + j
        u = self.u.take(i)
        x = self.x.take(i) + 2.0 * u * (s - self.node_s.take(i))
        return np.sqrt(x), u


class BatchOutput(NamedTuple):
    """One control step for every robot: :class:`ControlOutput` as arrays."""

    tau_r: np.ndarray
    tau_l: np.ndarray
    segment: np.ndarray     # int
    h1: np.ndarray
    h1_dot: np.ndarray
    speed_error: np.ndarray
    det_phi: np.ndarray
    regime: np.ndarray      # int codes of Regime
    finished: np.ndarray
    saturated: np.ndarray
    x_ref: np.ndarray
    y_ref: np.ndarray
    failed: np.ndarray      # invalid input, singular matrix or non-finite torque
    cos_psi: np.ndarray     # path following: cos of the heading error (nan for tracking)


def distinct_configs(configs: Sequence[ControllerConfig], n: int
                     ) -> tuple[list[ControllerConfig], np.ndarray | None]:
    """The distinct configs and, if more than one, each robot's index into them."""
    if len(configs) != n:
        raise ValueError(f'expected {n} controller configs, got {len(configs)}')
    unique: dict[ControllerConfig, int] = {}
    index = [unique.setdefault(cfg, len(unique)) for cfg in configs]
    distinct = list(unique)
    return distinct, (None if len(distinct) == 1 else np.asarray(index))


def step_inputs(n: int, t: float, x_o: np.ndarray, y_o: np.ndarray, phi: np.ndarray,
                v: np.ndarray, w: np.ndarray, v_desired: np.ndarray | float
                ) -> tuple[np.ndarray, np.ndarray]:
    """``(v_desired, valid)`` of a batch step: the desired speeds as one per robot, and which
    robots have finite inputs (none when ``t`` is not finite)."""
    vdes = np.broadcast_to(np.asarray(v_desired, dtype=float), (n,))
    valid = (np.isfinite(x_o) & np.isfinite(y_o) & np.isfinite(phi) & np.isfinite(v)
             & np.isfinite(w) & np.isfinite(vdes))
    if not math.isfinite(t):
        valid[:] = False
    return vdes, valid


class BatchController:
    """:class:`~dpf_control.core.law.controller.Controller` for ``size`` robots.

    ``path``: one :class:`GeometricPath` for all robots or one per robot. ``configs``: one
    :class:`ControllerConfig` for all robots or one per robot (all with the same ``mode``, a
    dynamic one: the velocity-level peers are
    :class:`~dpf_control.core.peers.batch.BatchVelocityController`). Robot ``i`` reproduces
    ``Controller(configs[i])`` after ``set_path(path_i, *pose_i)``.
    """

    def __init__(self, path: GeometricPath | Sequence[GeometricPath],
                 configs: ControllerConfig | Sequence[ControllerConfig], size: int) -> None:
        if size < 1:
            raise ValueError(f'size must be >= 1, got {size}')
        clist = [configs] * size if isinstance(configs, ControllerConfig) else list(configs)
        distinct, index = distinct_configs(clist, size)
        modes = {cfg.mode for cfg in distinct}
        if len(modes) != 1:
            raise ValueError(f'all robots must use one mode, got {sorted(modes)}')
        self.mode = modes.pop()
        if self.mode in VELOCITY_MODES:
            raise ValueError(f'mode {self.mode!r} is a velocity-level peer: its batch core is '
                             'BatchVelocityController (dpf_control.core.peers.batch)')
        self.size = size
        self._segs = PathTables(path, size)
        self.paths = self._segs.paths
        self.path = self.paths[0] if len(self.paths) == 1 else None
        """The robots' path when they share one (else None: :attr:`paths`)."""

        def col(fn: Callable[[ControllerConfig, int], float]) -> Column:
            values = [float(fn(cfg, j)) for j, cfg in enumerate(distinct)]
            return values[0] if index is None else np.asarray(values).take(index)

        self._loop = control_step.loop_constants(lambda fn: col(lambda c, j: fn(c)))
        self.e = self._loop.e
        self.direction = self._loop.direction
        self.cos_exit = self._loop.cos_exit
        self.stop_at_end = np.asarray(col(lambda c, j: 1.0 if c.stop_at_end else 0.0)) != 0.0
        self._row = np.zeros(size, dtype=np.intp) + self._segs.base
        self.follow = np.ones(size, dtype=bool)
        self.s_ref = np.zeros(size)
        self.t_last = np.full(size, math.nan)
        self._plan = (_PlanTables.build(self._segs, distinct, index)
                      if self.mode == 'path_following' else None)
        self._law_columns(distinct, col)
        self._reset_law()

    def _law_columns(self, distinct: list[ControllerConfig],
                     col: Callable[[Callable[[ControllerConfig, int], float]], Column]) -> None:
        """The laws of :mod:`dpf_control.core.law.robust` as columns: gains, model, bounds,
        masks."""
        def mask(pred: Callable[[ControllerConfig], bool]) -> bool | np.ndarray:
            values = np.asarray(col(lambda c, j: 1.0 if pred(c) else 0.0)) != 0.0
            return bool(values) if values.ndim == 0 else (bool(values.all()) if values.all()
                                                           or not values.any() else values)
        self.law_integral = mask(lambda c: c.law.uses_integral)
        self.law_dob = mask(lambda c: c.law.uses_dob)
        self.law_adaptive = mask(lambda c: c.law.adaptive)
        self.law_any = mask(lambda c: c.law.law != 'paper') is not False
        names = [f.name for f in fields(robust.LawConfig) if f.name != 'law']
        self.law_gains = SimpleNamespace(**{
            k: col(lambda c, j, k=k: getattr(c.law, k)) for k in names})  # type: ignore[misc]  # k bound by default
        self.law_constants = robust.adapt_constants(
            lambda fn: col(lambda c, j: fn(c.law, c.model)))
        noms = [robust.nominal_theta(c.model) for c in distinct]
        self._law_nominal = tuple(col(lambda c, j, i=i: noms[j][i])  # type: ignore[misc]  # i bound by default
                                  for i in range(6))

    def _reset_law(self) -> None:
        zero = np.zeros(self.size)
        self.law_state = LawState(RobotParams(), zero)
        self.law_state.theta = tuple(zero + t for t in self._law_nominal)
        self._held = np.zeros(self.size, dtype=bool)
        self._law_t = np.full(self.size, math.nan)
        self._prev_segment = self._row.copy()
        self._prev_follow = self.follow.copy()

    @property
    def segment(self) -> np.ndarray:
        """Each robot's current segment (an index into its path's segments)."""
        return self._row - self._segs.base

    def reset(self, x_o: Array, y_o: Array, phi: Array) -> None:
        """``Controller.set_path`` for every robot: the segment where ``P_l`` takes it up."""
        n = self.size
        x_o, y_o, phi = (np.broadcast_to(np.asarray(a, dtype=float), (n,)) for a in (x_o, y_o,
                                                                                    phi))
        e = np.broadcast_to(self.e, (n,))
        sign = np.broadcast_to(self.direction, (n,))
        # P_l with math's cos and sin, as Controller.set_path computes it
        x_l = [float(x) + float(ei) * math.cos(float(p)) for x, p, ei in zip(x_o, phi, e,
                                                                              strict=True)]
        y_l = [float(y) + float(ei) * math.sin(float(p)) for y, p, ei in zip(y_o, phi, e,
                                                                              strict=True)]
        self._row = self._segs.acquire(x_l, y_l, heading=phi, direction=sign)
        self.follow = np.ones(n, dtype=bool)
        self.s_ref = np.zeros(n)
        self.t_last = np.full(n, math.nan)
        # as Controller.set_path: the law's estimates are kept, the observers restart
        self._law_t = np.full(n, math.nan)
        self._prev_segment = self._row.copy()
        self._prev_follow = self.follow.copy()

    def distance_to_path(self, x_l: Array, y_l: Array) -> np.ndarray:
        """Signed distance of the points ``(x_l, y_l)`` (one per robot) to each robot's current
        segment (the whole path when it has one segment): the true ``h_1`` of a measured step."""
        seg = None if self._segs.single else self._row
        return np.asarray(self._segs.project(x_l, y_l, seg).distance)

    # --- the control step ---------------------------------------------------------------------
    def step(self, t: float, x_o: Array, y_o: Array, phi: Array, v: Array, w: Array,
             v_desired: Array | float, trig: tuple[Array, Array] | None = None
             ) -> BatchOutput:
        """``Controller.step`` for every robot (arrays of shape ``(size,)``).

        ``trig``: ``(cos phi, sin phi)`` if the caller has them.
        """
        with np.errstate(all='ignore'):
            return self._step(t, x_o, y_o, phi, v, w, v_desired, trig)

    def _step(self, t: float, x_o: Array, y_o: Array, phi: Array, v: Array, w: Array,
              v_desired: Array | float, trig: tuple[Array, Array] | None) -> BatchOutput:
        n = self.size
        vdes, valid = step_inputs(n, t, x_o, y_o, phi, v, w, v_desired)
        if self.law_any:
            # time since each robot's last valid measurement (as Controller._t_last)
            self._law_dt = np.where(np.isnan(self._law_t), 0.0,
                                    np.maximum(0.0, t - self._law_t))
            self._law_t = np.where(valid, t, self._law_t)
            self._law_snapshot = dict(vars(self.law_state))
        if self.law_adaptive is not False:
            hold = self._held | ~valid
            if self.law_adaptive is not True:
                hold = hold | ~self.law_adaptive
            if not hold.any():
                hold = False                     # no robot held: no masking needed
            robust.adapt(self.law_state, self.law_constants, ARRAY_OPS, self._law_dt, v, w,
                         hold)
        v_d = control_step.desired_speed(self._loop, vdes, ARRAY_OPS)
        if trig is None:
            phi = np.asarray(phi, dtype=float)
            cs, sn = np.cos(phi), np.sin(phi)
        else:
            cs, sn = trig
        k = self._loop
        kin = reference_point(x_o, y_o, cs, sn, v, w, k.e, k.half_r, k.ec)
        if self.mode == 'trajectory_tracking':
            t_last = np.where(np.isnan(self.t_last), t, self.t_last)
            dt = np.maximum(0.0, t - t_last)
            self.t_last = np.where(valid, t, self.t_last)
            u0, u1, extra = self._track(valid, kin, v, v_d, dt)
        else:
            u0, u1, extra = self._follow(valid, kin, phi, cs, sn, v, w, v_d)
        return self._finish(valid, u0, u1, v, w, extra)

    def _follow(self, valid: Array, kin: tuple[Any, ...], phi: Array, cs: Array, sn: Array,
                v: Array, w: Array, v_d: Array) -> tuple[Array, Array, dict]:
        k, segs = self._loop, self._segs
        x_l, y_l = kin[0], kin[1]
        seg, proj = segs.locate(x_l, y_l, self._row)
        self._row = np.where(valid, seg, self._row)
        tx, ty, h, kappa = proj.tx, proj.ty, proj.distance, proj.curvature
        align = k.direction * (tx * cs + ty * sn)
        follow = control_step.follow_regime(k, self.follow, align, kappa, h, ARRAY_OPS)
        follow = np.where(valid, follow, self.follow)
        self.follow = follow
        stopping = self.stop_at_end & (seg == segs.last)
        remaining = segs.last_length - proj.s
        plan = None if self._plan is None else self._plan.lookup(seg, proj.s)
        law = None
        if self.law_any:
            restart = (seg != self._prev_segment) | ~self._prev_follow
            self._prev_segment = np.where(valid, seg, self._prev_segment)
            self._prev_follow = follow
            law = (self.law_state, self.law_gains, self._law_dt, self._held | ~valid, restart,
                   self.law_integral, self.law_dob)
        u0, u1, det, h_dot, v_ref = control_step.follow_accelerations(
            k, ARRAY_OPS,
            regimes=control_step.Regimes(follow, bool(follow.any()), not bool(follow.all())),
            point=kin, motion=control_step.Motion(phi, v, w, align),
            frame=control_step.PathFrame(h, kappa, tx, ty, proj.nx, proj.ny),
            speed=control_step.SpeedTarget(v_d, plan, stopping, remaining), law=law)
        finished = stopping & (np.abs(remaining) < 0.01) & (np.abs(v) < 0.01)
        extra = {'h1': h, 'h1_dot': h_dot, 'speed_error': v_ref - v,
                 'det': det, 'regime': np.where(follow, FOLLOW, ALIGN),
                 'finished': finished, 'x_ref': math.nan, 'y_ref': math.nan, 'cos_psi': align}
        return u0, u1, extra

    def _track(self, valid: Array, kin: tuple[Any, ...], v: Array, v_d: Array, dt: Array
               ) -> tuple[Array, Array, dict]:
        segs = self._segs
        x_l, y_l, vx_l, vy_l, ju, a0 = kin
        s_ref = np.minimum(segs.total, np.maximum(0.0, self.s_ref + v_d * dt))
        self.s_ref = np.where(valid, s_ref, self.s_ref)
        s = s_ref
        ref = segs.point_and_tangent(s)
        moving = (s > 0.0) & (s < segs.total)
        seg, proj = segs.locate(ref[0], ref[1], self._row)
        self._row = np.where(valid, seg, self._row)
        u0, u1, det, err = control_step.track_accelerations(
            self._loop, ARRAY_OPS, ju, a0, x_l, y_l, vx_l, vy_l, v, v_d, dt, ref,
            proj.curvature, moving, None)
        finished = (s >= segs.total) & (err < 0.01) & (np.abs(v) < 0.01)
        extra = {'h1': err, 'h1_dot': np.zeros_like(err),
                 'speed_error': np.where(moving, v_d, 0.0) - v, 'det': det,
                 'regime': np.full(err.shape, TRACKING), 'finished': finished,
                 'x_ref': ref[0], 'y_ref': ref[1], 'cos_psi': math.nan}
        return u0, u1, extra

    def _finish(self, valid: Array, u0: Array, u1: Array, v: Array, w: Array,
                extra: dict) -> BatchOutput:
        """The torques (:func:`~dpf_control.core.law.control_step.torques`) and the outputs."""
        n = self.size
        usable = np.abs(np.broadcast_to(extra['det'], (n,))) >= SOLVE_TOL   # not singular
        tau_r, tau_l, saturated, ok = control_step.torques(
            self._loop, ARRAY_OPS, u0, u1, v, w, self.law_adaptive, self.law_state,
            self.law_constants, usable)
        nonfinite = ~ok
        invalid = ~valid
        all_valid = bool(valid.all())

        def out(name: str, fill: float) -> np.ndarray:
            value = extra[name]
            if all_valid and isinstance(value, np.ndarray) and value.shape == (n,):
                return value              # a fresh array of this step
            return np.where(invalid, fill, np.broadcast_to(np.asarray(value, dtype=float), (n,)))

        tau_r = np.where(invalid, 0.0, tau_r)
        tau_l = np.where(invalid, 0.0, tau_l)
        if self.law_any:
            st = self.law_state
            st.tau = (tau_r, tau_l)
            self._held = np.where(valid, saturated, self._held)
            if not valid.all():  # invalid input leaves a robot's law state as it was
                st.sigma = None  # a cache of this step's features
                for name, old in self._law_snapshot.items():
                    if name == 'sigma':
                        continue
                    new = getattr(st, name)
                    if name == 'primed':     # a robot's filters start at its first valid one
                        primed = np.where(valid, new, old)
                        st.primed = True if primed.all() else primed
                    elif isinstance(new, tuple):
                        setattr(st, name, tuple(np.where(valid, a, b)
                                                for a, b in zip(new, old, strict=True)))
                    elif isinstance(new, np.ndarray):
                        setattr(st, name, np.where(valid, new, old))
        return BatchOutput(
            tau_r=tau_r, tau_l=tau_l, segment=self.segment,
            h1=out('h1', math.nan), h1_dot=out('h1_dot', math.nan),
            speed_error=out('speed_error', math.nan), det_phi=out('det', math.nan),
            regime=np.where(invalid, INVALID, extra['regime']),
            finished=np.where(invalid, False, extra['finished']),
            saturated=np.where(invalid, False, saturated),
            x_ref=out('x_ref', math.nan), y_ref=out('y_ref', math.nan),
            failed=invalid | (nonfinite & valid), cos_psi=out('cos_psi', math.nan))
