"""The demo's "slippery floor" section: tight arcs on a floor of ``mu`` 0.3, both engines.

The case of the README's "Traction, wind-up and the envelope": arcs of R = 0.6 m at 2 m/s
asked, 20 N m motors, a floor of friction coefficient 0.3 that the controller is **not** told
(``traction.mu`` left at 1.0), the robot started 0.3 m off the path. Each controller runs on
the package's plant with slip (``PlantOptions.slip``) and on the MuJoCo engine, given joint
states (:func:`dpf_control.core.loop.closed_loop.run` with ``engine=``): the paper's law, the
default law without and with the protections (``protect``: traction control, anti-windup, the
envelope), and the velocity-level peers with their wheel PI's traction control.

The figures per run: the largest ``|h_1|`` once within 5 cm, the time it settles within 5 cm
for good, the time with a contact sliding faster than 5 cm/s, the largest slip speed, whether
it stopped at the end, the peak torque.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from dpf_control.core.law.controller import ControllerConfig
from dpf_control.core.law.robust import LawConfig
from dpf_control.core.loop import closed_loop
from dpf_control.core.paths.pathspec import parse_spec_text
from dpf_sim.params import PlantOptions

PATH_SPEC = 'start 0 0 0; line 6; arc 0.6 90; line 3; arc -0.6 90; line 6'
"""Two R 0.6 m arcs between lines (the slippery-floor targets' path)."""
FLOOR = PlantOptions(slip=True, mu=0.3, torque_limit=20.0)
"""The floor (mu 0.3) and the motors (20 N m) of the section."""
SPEED = 2.0
"""Desired speed (m/s)."""
DURATION = 20.0
"""Simulated time of each run (s)."""
START = (0.0, 0.3, 0.0)
"""Initial pose: 0.3 m off the first line."""
SETTLED = 0.05
"""Within this (m) of the path: settled."""
SLIDING = 0.05
"""A contact sliding faster than this (m/s) counts as slipping."""
ENGINES = ('native', 'mujoco')

CONTROLLERS: dict[str, dict[str, Any]] = {
    "paper's law": {'law': LawConfig(law='paper')},
    'default law, unprotected': {'law': LawConfig(law='adaptive_dob'), 'protect': False},
    'default law': {'law': LawConfig(law='adaptive_dob')},
    'Regulated Pure Pursuit': {'mode': 'regulated_pure_pursuit'},
    'Stanley': {'mode': 'stanley'},
}
"""The section's controllers: label -> :class:`ControllerConfig` fields (20 N m, stop at the
end, protections on unless said)."""


@dataclass(frozen=True)
class SlipperyRun:
    """One run of the section: its engine, controller label, trace and figures."""

    engine: str
    label: str
    trace: closed_loop.Trace
    figures: dict[str, float]


def config(label: str) -> ControllerConfig:
    """The controller of ``label`` (:data:`CONTROLLERS`)."""
    fields: dict[str, Any] = {'torque_limit': FLOOR.torque_limit, 'stop_at_end': True,
                              'protect': True}
    fields.update(CONTROLLERS[label])
    return ControllerConfig(**fields)


def figures(trace: closed_loop.Trace) -> dict[str, float]:
    """``after``: the largest ``|h_1|`` from the first time within :data:`SETTLED` on (inf if
    never); ``settled``: the time from which ``|h_1|`` stays within it (NaN if it does not at
    the end); ``slipping``: the time a contact slides faster than :data:`SLIDING`;
    ``peak_slip`` (m/s), ``finished`` (1/0), ``peak_torque`` (N m)."""
    h = np.abs(trace.h1)
    inside = np.flatnonzero(h <= SETTLED)
    outside = np.flatnonzero(h > SETTLED)
    if outside.size and outside[-1] == len(h) - 1:
        settled = math.nan
    else:
        settled = float(trace.t[outside[-1] + 1]) if outside.size else 0.0
    dt = float(trace.t[1] - trace.t[0])
    slip = trace.slip_speed()
    return {'after': float(h[inside[0]:].max()) if inside.size else math.inf,
            'settled': settled,
            'slipping': float((slip > SLIDING).sum() * dt),
            'peak_slip': float(slip.max()),
            'finished': float(bool(trace.finished.any())),
            'peak_torque': float(np.abs(trace.tau).max())}


def run_one(task: tuple[str, str]) -> SlipperyRun:
    """The run of ``(engine, label)`` (a pool's task)."""
    engine, label = task
    trace = closed_loop.run(parse_spec_text(PATH_SPEC), config(label), plant_options=FLOOR,
                            desired_speed=SPEED, duration=DURATION, initial_pose=START,
                            engine=engine)
    return SlipperyRun(engine, label, trace, figures(trace))


Mapper = Callable[[Callable[[tuple[str, str]], SlipperyRun], list[tuple[str, str]]],
                  Sequence[SlipperyRun]]


def _in_turn(fn: Callable[[tuple[str, str]], SlipperyRun], tasks: list[tuple[str, str]]
             ) -> list[SlipperyRun]:
    return [fn(task) for task in tasks]


def run_all(map_: Mapper = _in_turn, engines: Sequence[str] = ENGINES) -> list[SlipperyRun]:
    """Every controller on every engine, through ``map_`` (e.g. a pool's ``map``)."""
    return list(map_(run_one, [(e, label) for e in engines for label in CONTROLLERS]))


def table(runs: Sequence[SlipperyRun]) -> list[str]:
    """The section's table (markdown lines)."""
    lines = ['| engine | controller | settled within 5 cm (s) | largest error after (cm) | '
             'slipping (s) | peak slip (m/s) | stops at the end | peak torque (N m) |',
             '|---|---|---|---|---|---|---|---|']
    for r in runs:
        f = r.figures
        settled = 'never' if math.isnan(f['settled']) else f"{f['settled']:.1f}"
        after = 'never within' if math.isinf(f['after']) else f"{100 * f['after']:.1f}"
        lines.append(f"| {r.engine} | {r.label} | {settled} | {after} | {f['slipping']:.2f} | "
                     f"{f['peak_slip']:.2f} | {'yes' if f['finished'] else 'no'} | "
                     f"{f['peak_torque']:.1f} |")
    return lines


def plot(runs: Sequence[SlipperyRun], out: FsPath) -> FsPath:
    """One figure: per engine (a column) the paths, the slip speed and the right wheel's
    torque against time, every controller."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    engines = list(dict.fromkeys(r.engine for r in runs))
    fig = Figure(figsize=(6.0 * len(engines), 10.0), layout='constrained')
    FigureCanvasAgg(fig)
    path = parse_spec_text(PATH_SPEC)
    s = np.linspace(0.0, path.length, 400)
    px, py = zip(*(path.point_at(v) for v in s), strict=True)
    for col, engine in enumerate(engines):
        ax_path, ax_slip, ax_tau = (fig.add_subplot(3, len(engines), row * len(engines) + col + 1)
                                    for row in range(3))
        ax_path.plot(px, py, color='0.6', lw=3, label='path')
        for r in (r for r in runs if r.engine == engine):
            t = r.trace.t
            ax_path.plot(r.trace.x, r.trace.y, lw=1, label=r.label)
            ax_slip.plot(t, r.trace.slip_speed(), lw=1, label=r.label)
            ax_tau.plot(t, r.trace.tau[:, 0], lw=1, label=r.label)
        ax_path.set(title=f'{engine}: mu 0.3, R 0.6 m at 2 m/s', xlabel='x (m)', ylabel='y (m)',
                    aspect='equal')
        ax_path.set_ylim(-2.0, 6.0)
        ax_slip.set(xlabel='t (s)', ylabel='largest slip speed (m/s)')
        ax_slip.set_yscale('symlog', linthresh=0.1)
        ax_tau.set(xlabel='t (s)', ylabel='right wheel torque (N m)')
        ax_path.legend(fontsize=7)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    return out


def section(runs: Sequence[SlipperyRun], figure: FsPath, relative: str) -> list[str]:
    """The report's section: what was run, the table, the figure (``relative``: its path as
    the report links it)."""
    plot(runs, figure)
    return ['## Slippery floor', '',
            'Arcs of R 0.6 m at 2 m/s with 20 N m motors on a floor of mu 0.3 that the '
            'controllers are not told (`traction.mu` 1.0), 0.3 m off at the start, on the '
            "package's plant with slip (native) and on MuJoCo. The default law unprotected is "
            'the law on odometry alone (`protect: false`): its observer winds up when the '
            'wheels slide. README: "Traction, wind-up and the envelope".', '',
            *table(runs), '', f'![slippery floor]({relative})', '']
