"""Offline evaluation of recorded runs: bags in, metrics and a markdown report out (no ROS).

:func:`evaluate` reads each bag with :func:`~dpf_control.analysis.runlog.read_run` and summarises
it with :func:`~dpf_control.analysis.metrics.summarize`; :func:`write_report` writes the
markdown report of ``dpf_eval --report`` and of the demo. The command ``dpf_eval`` is
:mod:`dpf_control.tools.evaluate`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path as FsPath
from typing import Any

from dpf_control.analysis.metrics import RunMetrics, RunSeries, Tolerances, format_table, summarize
from dpf_control.analysis.runlog import RunLog, RunLogError, read_run
from dpf_control.core.paths.path import GeometricPath
from dpf_sim.params import RobotParams

__all__ = ['Evaluation', 'evaluate', 'write_report']

_ROBOT = RobotParams()


@dataclass(frozen=True, eq=False)
class Evaluation:
    """One evaluated run."""

    name: str
    log: RunLog
    series: RunSeries
    metrics: RunMetrics

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: name, bag, sources and the metrics (non-finite numbers as ``None``)."""
        return {
            'name': self.name,
            'bag': self.log.source,
            'time_source': self.log.time_source,
            'torque_source': self.log.torque_source,
            'path_source': self.log.path_source,
            'metrics': {k: _json_value(v) for k, v in self.metrics.to_dict().items()},
        }


def _json_value(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _unique_names(bags: Sequence[FsPath]) -> list[str]:
    names = [b.resolve().name or str(b) for b in bags]
    if len(set(names)) == len(names):
        return names
    return [str(b) for b in bags]


def evaluate(
    bags: Sequence[str | os.PathLike[str]],
    *,
    names: Sequence[str] | None = None,
    L: float = 0.0,
    d: float = _ROBOT.d,
    b: float = _ROBOT.b,
    r: float = _ROBOT.r,
    speed: float | None = None,
    path: GeometricPath | None = None,
    fit_tolerance: float = 0.01,
    tolerances: Tolerances | None = None,
    namespace: str | None = None,
) -> list[Evaluation]:
    """Read and evaluate each bag.

    ``names`` default to the bag directory names (the full paths if those repeat). ``path``
    replaces every bag's /path; ``speed`` is the desired-speed fallback
    (:func:`~dpf_control.analysis.runlog.read_run`). ``namespace``: the robot's (``/r1``: its
    topics ``/r1/odom`` ...); default: the one namespace of each bag.

    Raises:
        RunLogError: A bag cannot be evaluated (the message names the bag and the problem).
        ValueError: ``names`` of the wrong length.
    """
    paths = [FsPath(bag) for bag in bags]
    run_names = list(names) if names is not None else _unique_names(paths)
    if len(run_names) != len(paths):
        raise ValueError(f'{len(run_names)} names for {len(paths)} bags')
    out = []
    for bag, name in zip(paths, run_names, strict=True):
        log = read_run(bag, path=path, speed=speed, name=name, fit_tolerance=fit_tolerance,
                       namespace=namespace)
        try:
            series = log.series(b=b, r=r, d=d, L=L)
            det = log.state.det_phi if log.state is not None else None
            metrics = summarize(series, det_phi=det, tolerances=tolerances)
        except ValueError as err:
            raise RunLogError(f'{bag}: {err}') from err
        out.append(Evaluation(name, log, series, metrics))
    return out


def write_report(
    evaluations: Sequence[Evaluation],
    report: str | os.PathLike[str],
    *,
    images: dict[str, FsPath] | None = None,
    title: str = 'dpf_eval report',
) -> FsPath:
    """Write a markdown report: runs, the metrics table, and links to ``images`` (relative to
    the report's directory when possible). Returns the report's path."""
    file = FsPath(report)
    lines = [f'# {title}', '', '## Runs', '',
             '| run | bag | samples | duration [s] | path length [m] | torques | time |',
             '|---|---|---:|---:|---:|---|---|']
    for ev in evaluations:
        m = ev.metrics
        lines.append(f'| {ev.name} | `{ev.log.source}` | {m.samples} | {m.duration:.2f} | '
                     f'{m.path_length:.3f} | {ev.log.torque_source} | {ev.log.time_source} |')
    lines += ['', '## Metrics', '',
              format_table([(ev.name, ev.metrics) for ev in evaluations], markdown=True), '',
              'Cross-track error: signed distance of P_l to the current path segment '
              '(left positive); settling times: the time after which the error stays within '
              'the band; energy: the integral of sum tau_i nu_i dt '
              '(see dpf_control.analysis.metrics).',
              '']
    if images:
        lines += ['## Figures', '']
        for name, image in images.items():
            try:
                link = os.path.relpath(image, file.parent)
            except ValueError:
                link = str(image)
            lines += [f'![{name}]({FsPath(link).as_posix()})', '']
    file.parent.mkdir(parents=True, exist_ok=True)
    file.write_text('\n'.join(lines))
    return file
