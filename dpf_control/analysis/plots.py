"""PNG figures of one or several runs overlaid, as in the paper's figures (matplotlib, Agg).

matplotlib is imported inside the functions only, and only its object-oriented API with the Agg
canvas (no ``pyplot``, no global backend switch), so importing this module is cheap and the
core modules never depend on it.

Figures, one file each in the output directory (``prefix`` prepended to the names):

* ``path.png``: the desired path(s) (black, sampled every 2 cm at most), and for each run the
  locus of ``P_l`` (solid) and of ``P_o`` (dotted, same colour), the start of ``P_l`` marked
  by a circle (paper Figs. 1, 4, 6, 7).
* ``cross_track.png``: the signed cross-track error ``h_1`` of ``P_l`` over time.
* ``speed.png``: the forward speed of ``P_o`` over time (paper Fig. 5), the desired speed
  dashed in the run's colour.
* ``torques.png``: right and left wheel torques over time, two panels.

Times are from each run's first sample.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path as FsPath
from typing import TYPE_CHECKING

import numpy as np

from dpf_control.analysis.metrics import RunSeries
from dpf_control.core.paths.path import GeometricPath

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ['FIGURES', 'plot_runs', 'sample_path']

FIGURES = ('path', 'cross_track', 'speed', 'torques')
"""Names (file stems) of the figures :func:`plot_runs` writes, in order."""


def sample_path(path: GeometricPath, spacing: float = 0.02, max_points: int = 5000) -> np.ndarray:
    """``(N, 2)`` points along ``path`` every ``spacing`` m (at most ``max_points``), ends
    included."""
    count = min(max_points, max(2, math.ceil(path.length / spacing) + 1))
    return np.array([path.point_at(s) for s in np.linspace(0.0, path.length, count)])


def _figure(rows: int = 1) -> tuple[Figure, list]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 5.0 if rows == 1 else 6.5), layout='constrained')
    FigureCanvasAgg(fig)
    axes = [fig.add_subplot(rows, 1, i + 1) for i in range(rows)]
    return fig, axes


def _colors(count: int) -> list[str]:
    base = ['C0', 'C1', 'C2', 'C3', 'C4', 'C5', 'C6', 'C7', 'C8', 'C9']
    return [base[i % len(base)] for i in range(count)]


def _path_figure(runs: Sequence[tuple[str, RunSeries]]) -> Figure:
    fig, (ax,) = _figure()
    drawn: list[GeometricPath] = []
    for _, series in runs:
        if any(series.path == p for p in drawn):
            continue
        pts = sample_path(series.path)
        ax.plot(pts[:, 0], pts[:, 1], color='black', linewidth=1.0,
                label='desired path' if not drawn else None)
        drawn.append(series.path)
    for (name, series), color in zip(runs, _colors(len(runs)), strict=True):
        ax.plot(series.x_l, series.y_l, color=color, linewidth=1.5, label=name)
        ax.plot(series.x, series.y, color=color, linewidth=1.0, linestyle=':')
        ax.plot(series.x_l[:1], series.y_l[:1], marker='o', color=color, linestyle='none')
    # style key: one entry per point, in grey
    ax.plot([], [], color='grey', linewidth=1.5, label='P_l (solid)')
    ax.plot([], [], color='grey', linewidth=1.0, linestyle=':', label='P_o (dotted)')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_aspect('equal', adjustable='datalim')
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize='small')
    ax.set_title('Path taken vs desired path')
    return fig


def _time_figure(runs: Sequence[tuple[str, RunSeries]], what: str) -> Figure:
    fig, (ax,) = _figure()
    desired = False
    for (name, series), color in zip(runs, _colors(len(runs)), strict=True):
        t = series.t - series.t[0]
        if what == 'cross_track':
            ax.plot(t, series.h, color=color, label=name)
        else:
            ax.plot(t, series.v, color=color, label=name)
            if np.any(np.isfinite(series.v_d)):
                ax.plot(t, series.v_d, color=color, linestyle='--', linewidth=1.0)
                desired = True
    if desired:
        ax.plot([], [], color='grey', linestyle='--', linewidth=1.0, label='desired (dashed)')
    ax.set_xlabel('t [s]')
    if what == 'cross_track':
        ax.axhline(0.0, color='black', linewidth=0.8)
        ax.set_ylabel('h_1: cross-track error of P_l [m]')
        ax.set_title('Cross-track error')
    else:
        ax.set_ylabel('forward speed of P_o [m/s]')
        ax.set_title('Forward speed')
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize='small')
    return fig


def _torque_figure(runs: Sequence[tuple[str, RunSeries]]) -> Figure:
    fig, axes = _figure(rows=2)
    for (name, series), color in zip(runs, _colors(len(runs)), strict=True):
        t = series.t - series.t[0]
        for i, ax in enumerate(axes):
            ax.step(t, series.tau[:, i], where='post', color=color, linewidth=1.0, label=name)
    for ax, wheel in zip(axes, ('right', 'left'), strict=True):
        ax.set_ylabel(f'tau_{wheel[0]} ({wheel}) [N m]')
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize='small')
    axes[-1].set_xlabel('t [s]')
    axes[0].set_title('Wheel torques')
    return fig


def plot_runs(
    runs: Sequence[tuple[str, RunSeries]],
    out_dir: str | os.PathLike[str],
    *,
    prefix: str = '',
    dpi: int = 100,
) -> dict[str, FsPath]:
    """Write the :data:`FIGURES` of ``runs`` (overlaid, legends by name) as PNGs.

    Creates ``out_dir`` if needed. Returns ``{figure name: file}``.

    Raises:
        ValueError: No runs.
        OSError: The directory or a file cannot be written.
    """
    if not runs:
        raise ValueError('plot_runs needs at least one run')
    out = FsPath(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figures = {
        'path': _path_figure(runs),
        'cross_track': _time_figure(runs, 'cross_track'),
        'speed': _time_figure(runs, 'speed'),
        'torques': _torque_figure(runs),
    }
    files: dict[str, FsPath] = {}
    for name in FIGURES:
        file = out / f'{prefix}{name}.png'
        figures[name].savefig(file, dpi=dpi)
        files[name] = file
    return files
