"""Each control law on each "real" plant: the measurements behind the law comparison.

The plants (:data:`PLANTS`) are the paper's LABMATE (the controller's model) with one effect,
or all of them at once; the runs follow the mixed path of ``config/scenarios/mixed_path.yaml``
(lines and arcs of R = 3 m and 2 m, left and right turns) at ``v_d = 1`` m/s then 1.5 m/s from
t = 12 s. :func:`path_metrics` measures, on the *true* pose (not the measured one):

* ``converge_time``: the first time ``|h| < 5 mm`` (the approach from the start pose);
* ``transition_peak``: the largest ``|h|`` of ``P_l`` within 3 s after each change of segment
  (arc transitions), after the convergence;
* ``steady_peak`` / ``steady_rms``: ``|h|`` on the steady parts, from 3 s after a change of
  segment to the next one (after the convergence);
* ``speed_error``: ``|mean(v) - v_d| / v_d`` over the same steady parts of the last speed.

No ROS here (pure core).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np

from dpf_control.core.law.controller import ControllerConfig
from dpf_control.core.law.robust import LAWS, LawConfig
from dpf_control.core.loop import closed_loop
from dpf_control.core.loop.closed_loop import Trace
from dpf_control.core.paths import pathspec
from dpf_control.core.paths.path import GeometricPath
from dpf_sim.noise import NoiseOptions
from dpf_sim.params import PlantOptions, RobotParams

MIXED_PATH = 'start 0 0 0; line 5; arc 3 90; line 4; arc -2 90; line 3; arc 2 -180'
SENSOR_NOISE = NoiseOptions(position=0.005, yaw=0.002, linear=0.01, angular=0.005, seed=1)
"""The ``low`` variant of ``config/scenarios/sensor_noise.yaml``."""
SETTLE = 3.0
CONVERGED = 0.005


class TimeSeries(Protocol):
    """What the metrics read of a run: a closed-loop :class:`Trace` or a bag's ``RunSeries``
    (samples ``t``, pose ``x, y, yaw``, speed ``v``, torques ``tau`` of shape ``(n, 2)``)."""

    @property
    def t(self) -> np.ndarray: ...
    @property
    def x(self) -> np.ndarray: ...
    @property
    def y(self) -> np.ndarray: ...
    @property
    def yaw(self) -> np.ndarray: ...
    @property
    def v(self) -> np.ndarray: ...
    @property
    def tau(self) -> np.ndarray: ...


@dataclass(frozen=True)
class PlantCase:
    """A plant: mass factors of the true robot, its options, measurement noise."""

    mass: float = 1.0
    options: PlantOptions = field(default_factory=PlantOptions)
    noise: NoiseOptions | None = None

    def params(self, model: RobotParams) -> RobotParams:
        return model.with_mass_factors(self.mass, self.mass)


PLANTS: dict[str, PlantCase] = {
    'nominal': PlantCase(),
    'mass x0.5': PlantCase(mass=0.5),
    'mass x3': PlantCase(mass=3.0),
    'viscous 0.5': PlantCase(options=PlantOptions(wheel_friction=0.5)),
    'coulomb 1': PlantCase(options=PlantOptions(coulomb_friction=1.0)),
    'delay 1': PlantCase(options=PlantOptions(command_delay=1)),
    'noise': PlantCase(noise=SENSOR_NOISE),
    'all, mass x3': PlantCase(mass=3.0, options=PlantOptions(
        wheel_friction=0.5, coulomb_friction=1.0, command_delay=1), noise=SENSOR_NOISE),
    'all, mass x0.5': PlantCase(mass=0.5, options=PlantOptions(
        wheel_friction=0.5, coulomb_friction=1.0, command_delay=1), noise=SENSOR_NOISE),
}
"""The plants of the comparison (model: the paper's LABMATE)."""


def mixed_speed(t: float) -> float:
    return 1.0 if t < 12.0 else 1.5


def run_case(law: str, case: PlantCase, *, duration: float = 30.0,
             config: ControllerConfig | None = None) -> tuple[GeometricPath, Trace]:
    """The mixed path with ``law`` on the plant ``case`` (pure closed loop, 0.01 s)."""
    path = pathspec.parse_spec_text(MIXED_PATH)
    cfg = config or ControllerConfig(stop_at_end=False)
    cfg = replace(cfg, law=replace(cfg.law, law=law))
    trace = closed_loop.run(path, cfg, plant_params=case.params(cfg.model),
                            plant_options=case.options, initial_pose=(-1.0, 0.5, math.radians(10)),
                            desired_speed=mixed_speed, duration=duration, noise=case.noise)
    return path, trace


def true_cross_track(path: GeometricPath, trace: TimeSeries, e: float
                     ) -> tuple[np.ndarray, np.ndarray]:
    """``h`` of the true ``P_l`` (``e = d + L`` ahead of base_link) and its segment, located
    the way the controller does (never going back)."""
    h = np.empty(len(trace.t))
    seg = np.empty(len(trace.t), dtype=int)
    index = path.closest(trace.x[0] + e * math.cos(trace.yaw[0]),
                         trace.y[0] + e * math.sin(trace.yaw[0]))[0]
    for k, (x, y, yaw) in enumerate(zip(trace.x, trace.y, trace.yaw, strict=True)):
        index, proj = path.locate(x + e * math.cos(yaw), y + e * math.sin(yaw), index)
        h[k], seg[k] = proj.distance, index
    return h, seg


def path_metrics(path: GeometricPath, trace: TimeSeries, v_d: float, e: float = 0.3,
                 end_margin: float = 0.5, speed_change: float = 12.0,
                 stops: bool = False) -> dict[str, float]:
    """The metrics of the module docstring; ``v_d`` the final desired speed, set at
    ``speed_change`` s. ``trace`` needs ``t, x, y, yaw, v, tau`` (true pose of base_link).

    The last ``end_margin`` m of the path (where a run may reach its end) is left out, and with
    ``stops`` (the controller stops at the end) the last segment from the speed error.
    """
    h, seg = true_cross_track(path, trace, e)
    t = trace.t
    a = np.abs(h)
    below = np.flatnonzero(a < CONVERGED)
    t_conv = t[below[0]] if below.size else math.inf
    start = t_conv
    switches = t[1:][np.diff(seg) != 0]
    since = np.full(len(t), np.inf)
    for ts in switches:
        since = np.where(t >= ts, np.minimum(since, t - ts), since)
    s_left = np.array([path.length - path.global_s(i, path.locate(x, y, i)[1])
                       for i, x, y in zip(seg, trace.x, trace.y, strict=True)])
    usable = (t >= start) & (s_left > end_margin)
    trans = usable & (since <= SETTLE)
    steady = usable & (since > SETTLE) & (t >= t_conv + SETTLE)
    last_speed = steady & (t >= speed_change + SETTLE)
    if stops:
        last_speed &= seg < len(path.segments) - 1
    speed_err = (abs(float(np.mean(trace.v[last_speed])) - v_d) / v_d
                 if last_speed.any() else math.nan)
    return {
        'converge_time': float(t_conv),
        'transition_peak': float(a[trans].max()) if trans.any() else math.nan,
        'steady_peak': float(a[steady].max()) if steady.any() else math.nan,
        'steady_rms': float(np.sqrt(np.mean(h[steady] ** 2))) if steady.any() else math.nan,
        'speed_error': float(speed_err),
        'peak_torque': float(np.abs(trace.tau).max()),
    }


def compare(laws: tuple[str, ...] = LAWS, plants: Mapping[str, PlantCase] = PLANTS,
            law_config: LawConfig | None = None) -> dict[tuple[str, str], dict[str, float]]:
    """``path_metrics`` of every law on every plant."""
    out = {}
    for law in laws:
        cfg = ControllerConfig(stop_at_end=False, law=law_config or LawConfig())
        for name, case in plants.items():
            path, trace = run_case(law, case, config=cfg)
            out[(law, name)] = path_metrics(path, trace, 1.5)
    return out


def format_comparison(results: Mapping[tuple[str, str], dict[str, float]]) -> str:
    """A markdown table: one row per plant, per law ``transition/steady peak (mm), speed error
    (%)``."""
    laws = list(dict.fromkeys(law for law, _ in results))
    plants = list(dict.fromkeys(p for _, p in results))
    head = '| plant | ' + ' | '.join(laws) + ' |'
    rows = [head, '|' + '---|' * (len(laws) + 1)]
    for plant in plants:
        cells = []
        for law in laws:
            m = results[(law, plant)]
            cells.append(f"{1000 * m['transition_peak']:.0f} / {1000 * m['steady_peak']:.1f}"
                         f" / {100 * m['speed_error']:.2f}")
        rows.append(f'| {plant} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(rows)
