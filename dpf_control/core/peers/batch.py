"""The velocity-level peers for ``N`` robots at once in numpy: :class:`BatchVelocityController`.

:class:`BatchVelocityController` is
:class:`~dpf_control.core.peers.pure_pursuit.RegulatedPurePursuit` or
:class:`~dpf_control.core.peers.stanley.Stanley` (behind the wheel-velocity PI of
:mod:`~dpf_control.core.peers.wheel_pi`) vectorised over robots, each on its own path or all on
one: robot ``i`` behaves as ``make_controller(configs[i])`` after ``set_path(path_i, *pose_i)``,
with its own segment, carrot search, goal and rotate regimes, end stop, integrators, gains,
limits and model. :func:`~dpf_control.core.loop.batch.run_batch` drives it as it drives
:class:`~dpf_control.core.law.batch_controller.BatchController`.

The laws are not written here: the step calls the scalar classes' functions
(:func:`~dpf_control.core.peers.pure_pursuit.carrot_point`,
:func:`~dpf_control.core.peers.pure_pursuit.rpp_command`,
:func:`~dpf_control.core.peers.stanley.stanley_command`,
:func:`~dpf_control.core.peers.wheel_pi.pi_step`) on arrays of one value per robot with
:data:`~dpf_control.core.law.ops.ARRAY_OPS`; what is left here is the paths as tables
(:class:`~dpf_control.core.paths.tables.PathTables`), the per-robot state between steps
(:class:`~dpf_control.core.peers.velocity.VelocityController`'s: the last time and cross-track
error, the integrators, the goal latches) and invalid input (zero torque, state kept, as the
scalar controller's ``invalid`` answer). The two agree to rounding (numpy's ``hypot``,
``arctan2``, ``sin``, ``cos``, ``tan`` against libm's: an ulp in a step).

Differences from the scalar classes: no re-acquisition of the path (simulated robots are never
moved and their time never goes back); ``failed`` marks invalid input and a non-finite
velocity command.

No ROS here (the package's pure core).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import fields
from types import SimpleNamespace
from typing import Any

import numpy as np

from dpf_control.core.law.batch_controller import (
    FINISHED,
    INVALID,
    STANLEY,
    BatchOutput,
    distinct_configs,
    step_inputs,
)
from dpf_control.core.law.controller import VELOCITY_MODES, ControllerConfig
from dpf_control.core.law.ops import ARRAY_OPS
from dpf_control.core.paths.path import GeometricPath
from dpf_control.core.paths.tables import PathTables
from dpf_control.core.peers.pure_pursuit import carrot_point, lookahead_distance, rpp_command
from dpf_control.core.peers.stanley import stanley_command
from dpf_control.core.peers.wheel_pi import pi_gains, pi_step

__all__ = ['BATCH_VELOCITY_MODES', 'BatchVelocityController']

BATCH_VELOCITY_MODES = ('regulated_pure_pursuit', 'stanley')
"""The velocity-level modes with a batch core here."""

Array = np.ndarray


def _columns(objects: Sequence[Any], index: np.ndarray | None) -> SimpleNamespace:
    """The fields of parameter dataclasses (one per distinct configuration) as columns: a plain
    value where all robots have the same, else one per robot."""
    out = {}
    for f in fields(objects[0]):
        values = [getattr(o, f.name) for o in objects]
        if index is None or all(v == values[0] for v in values):
            out[f.name] = values[0]
        else:
            out[f.name] = np.asarray(values).take(index)
    return SimpleNamespace(**out)


class BatchVelocityController:
    """Regulated Pure Pursuit or Stanley, with the wheel PI, for ``size`` robots.

    ``path``: one :class:`GeometricPath` for all robots or one per robot; ``configs``: one
    :class:`ControllerConfig` or one per robot, all of one velocity-level ``mode``. The
    interface is :class:`~dpf_control.core.law.batch_controller.BatchController`'s.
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
        if self.mode not in VELOCITY_MODES:
            raise ValueError(f'mode {self.mode!r} is not a velocity-level peer: its batch core '
                             'is BatchController (dpf_control.core.law.batch_controller)')
        if self.mode not in BATCH_VELOCITY_MODES:
            raise ValueError(f'mode {self.mode!r} has no batch core (yet); use closed_loop.run')
        self.size = size
        self._segs = PathTables(path, size)
        self.paths = self._segs.paths
        self.path = self.paths[0] if len(self.paths) == 1 else None

        def col(values: Sequence[float]) -> float | np.ndarray:
            return values[0] if index is None else np.asarray(values, dtype=float).take(index)

        rpp = self.mode == 'regulated_pure_pursuit'
        self.rpp = _columns([c.velocity.rpp for c in distinct], index)
        self.stanley = _columns([c.velocity.stanley for c in distinct], index)
        gains = [pi_gains(c.model, c.velocity.wheel_pi) for c in distinct]
        self.pi = SimpleNamespace(
            b=col([c.model.b for c in distinct]), r=col([c.model.r for c in distinct]),
            k_p=col([g[0] for g in gains]), k_i=col([g[1] for g in gains]),
            torque_limit=col([c.torque_limit for c in distinct]))
        self.max_speed = col([c.max_speed for c in distinct])
        stop = [c.stop_at_end for c in distinct]
        self.stop_at_end: bool | np.ndarray = (
            stop[0] if index is None or all(s == stop[0] for s in stop)
            else np.asarray(stop).take(index))
        self.lead = col([0.0 if rpp else c.model.d + c.L for c in distinct])
        """Distance ahead of base_link of the point the law puts on the path (m)."""
        self.e = self.lead
        self.direction = col([float(c.direction) for c in distinct])
        self.cos_exit = col([math.cos(c.follow_exit_angle) for c in distinct])
        # the prolongation of the path beyond its end, with math's cos and sin as the scalar
        ends = [(math.cos(p.end_heading), math.sin(p.end_heading)) for p in self.paths]
        which = self._segs.index
        self._end_cos = ends[0][0] if which is None else np.array([e[0] for e in ends])[which]
        self._end_sin = ends[0][1] if which is None else np.array([e[1] for e in ends])[which]
        self.reset(np.zeros(size), np.zeros(size), np.zeros(size))

    @property
    def segment(self) -> np.ndarray:
        """Each robot's current segment (an index into its path's segments)."""
        return self._row - self._segs.base

    def reset(self, x_o: Array, y_o: Array, phi: Array) -> None:
        """``set_path`` for every robot: the segment nearest to the steered point; the
        integrators, the last time and error and the goal latches forgotten."""
        n = self.size
        x_o, y_o, phi = (np.broadcast_to(np.asarray(a, dtype=float), (n,)) for a in (x_o, y_o,
                                                                                    phi))
        lead = np.broadcast_to(self.lead, (n,))
        x = [float(a) + float(e) * math.cos(float(p)) for a, p, e in zip(x_o, phi, lead,
                                                                          strict=True)]
        y = [float(b) + float(e) * math.sin(float(p)) for b, p, e in zip(y_o, phi, lead,
                                                                          strict=True)]
        self._row = self._segs.closest(x, y)
        self._t_last = np.full(n, math.nan)
        self._h_last = np.full(n, math.nan)
        self._integral = (np.zeros(n), np.zeros(n))
        self._goal_xy = np.zeros(n, dtype=bool)
        self._done = np.zeros(n, dtype=bool)

    def distance_to_path(self, x_l: Array, y_l: Array) -> np.ndarray:
        """Signed distance of the points ``(x_l, y_l)`` to each robot's current segment."""
        seg = None if self._segs.single else self._row
        return np.asarray(self._segs.project(x_l, y_l, seg).distance)

    # --- the control step ---------------------------------------------------------------------
    def step(self, t: float, x_o: Array, y_o: Array, phi: Array, v: Array, w: Array,
             v_desired: Array | float, trig: tuple[Array, Array] | None = None
             ) -> BatchOutput:
        """``step`` of the scalar controller for every robot (arrays of shape ``(size,)``).

        ``trig``: ``(cos phi, sin phi)`` if the caller has them.
        """
        with np.errstate(all='ignore'):
            return self._step(t, x_o, y_o, phi, v, w, v_desired, trig)

    def _step(self, t: float, x_o: Array, y_o: Array, phi: Array, v: Array, w: Array,
              v_desired: Array | float, trig: tuple[Array, Array] | None) -> BatchOutput:
        n = self.size
        vdes, valid = step_inputs(n, t, x_o, y_o, phi, v, w, v_desired)
        v_d = np.maximum(-self.max_speed, np.minimum(self.max_speed, vdes))
        dt = np.where(np.isnan(self._t_last), 0.0, np.maximum(0.0, t - self._t_last))
        self._t_last = np.where(valid, t, self._t_last)
        if trig is None:
            phi = np.asarray(phi, dtype=float)
            cs, sn = np.cos(phi), np.sin(phi)
        else:
            cs, sn = trig
        done = self._done
        if self.mode == 'regulated_pure_pursuit':
            v_cmd, w_cmd, h, tx, ty, code, finished, x_ref, y_ref = self._pursuit(
                valid, x_o, y_o, phi, cs, sn, v, w, v_d, dt)
        else:
            v_cmd, w_cmd, h, tx, ty, code, finished, x_ref, y_ref = self._stanley(
                valid, x_o, y_o, phi, cs, sn, v, v_d)
        # a finished robot's command is zero from then on (as the scalar classes' _done)
        v_cmd, w_cmd = np.where(done, 0.0, v_cmd), np.where(done, 0.0, w_cmd)
        code = np.where(done, FINISHED, code)
        finished = done | finished
        x_ref, y_ref = np.where(done, math.nan, x_ref), np.where(done, math.nan, y_ref)
        self._done = np.where(valid, finished, done)
        h_dot = np.where(np.isnan(self._h_last) | (dt <= 0.0), 0.0, (h - self._h_last) / dt)
        self._h_last = np.where(valid, h, self._h_last)
        tau_r, tau_l, saturated, integral = pi_step(self.pi, ARRAY_OPS, self._integral, v_cmd,
                                                    w_cmd, v, w, dt)
        self._integral = (np.where(valid, integral[0], self._integral[0]),
                          np.where(valid, integral[1], self._integral[1]))
        invalid = ~valid
        nonfinite = ~(np.isfinite(v_cmd) & np.isfinite(w_cmd))
        all_valid = bool(valid.all())

        def out(value: Any) -> np.ndarray:
            if all_valid and isinstance(value, np.ndarray) and value.shape == (n,):
                return value              # a fresh array of this step
            return np.where(invalid, math.nan, np.broadcast_to(value, (n,)))

        return BatchOutput(
            tau_r=np.where(invalid, 0.0, tau_r), tau_l=np.where(invalid, 0.0, tau_l),
            segment=self.segment, h1=out(h), h1_dot=out(h_dot), speed_error=out(v_d - v),
            det_phi=np.full(n, math.nan), regime=np.where(invalid, INVALID, code),
            finished=np.where(invalid, False, finished),
            saturated=np.where(invalid, False, saturated), x_ref=out(x_ref), y_ref=out(y_ref),
            failed=invalid | (nonfinite & valid),
            cos_psi=out(self.direction * (tx * cs + ty * sn)))

    def _point(self, s: Array) -> tuple[Array, Array]:
        """The path's point at arc length ``s``, prolonged along the end tangent beyond the end
        (:meth:`RegulatedPurePursuit._point`)."""
        segs = self._segs
        px, py = segs.point_at(np.maximum(0.0, s))
        over = s - segs.total
        beyond = over > 0.0
        if not beyond.any():
            return px, py
        return (np.where(beyond, segs.end_x + over * self._end_cos, px),
                np.where(beyond, segs.end_y + over * self._end_sin, py))

    def _pursuit(self, valid: Array, x_o: Array, y_o: Array, phi: Array, cs: Array,
                 sn: Array, v: Array, w: Array, v_d: Array, dt: Array) -> tuple[Any, ...]:
        """Regulated Pure Pursuit (:meth:`RegulatedPurePursuit.command`) for every robot."""
        segs, p = self._segs, self.rpp
        seg, proj = segs.locate(x_o, y_o, self._row)
        self._row = np.where(valid, seg, self._row)
        s0 = segs.offsets.take(seg) + proj.s
        carrot = carrot_point(ARRAY_OPS, self._point, x_o, y_o, s0,
                              lookahead_distance(p, ARRAY_OPS, v), self.stop_at_end, segs.total)
        v_cmd, w_cmd, regime, goal_xy, at_rest = rpp_command(
            p, ARRAY_OPS, self.stop_at_end, x_o, y_o, cs, sn, phi, v, w, v_d, dt, carrot, s0,
            segs.total, (segs.end_x, segs.end_y), segs.end_heading, self._goal_xy)
        self._goal_xy = np.where(valid & ~self._done, goal_xy, self._goal_xy)
        return (v_cmd, w_cmd, proj.distance, proj.tx, proj.ty, regime, at_rest, carrot[0],
                carrot[1])

    def _stanley(self, valid: Array, x_o: Array, y_o: Array, phi: Array, cs: Array,
                 sn: Array, v: Array, v_d: Array) -> tuple[Any, ...]:
        """Stanley (:meth:`Stanley.command`) for every robot."""
        segs, lead = self._segs, self.lead
        seg, proj = segs.locate(x_o + lead * cs, y_o + lead * sn, self._row)
        self._row = np.where(valid, seg, self._row)
        stopping = self.stop_at_end & (seg == segs.last)
        speed, rate, finished = stanley_command(
            self.stanley, ARRAY_OPS, lead, phi, v, v_d, proj.distance, proj.tx, proj.ty,
            stopping, segs.last_length - proj.s)
        fx, fy = segs.foot(None if segs.single else seg, proj)
        return (speed, rate, proj.distance, proj.tx, proj.ty, STANLEY, finished, fx, fy)
