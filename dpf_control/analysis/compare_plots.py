"""Figures of the benchmark (matplotlib Agg, imported inside the functions only).

* :func:`plot_traces`: cross-track error and forward speed of every controller on one case,
  two panels sharing the time axis (the desired speed dashed).
* :func:`plot_families`: per family, grouped bars of each controller's success rate and median
  cross-track RMS after convergence (log scale), two panels.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from dpf_control.analysis.metrics import RunSeries


def _figure(rows: int, width: float = 9.0, height: float = 3.2) -> tuple[Any, Any]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height * rows), layout='constrained')
    FigureCanvasAgg(fig)
    axes = [fig.add_subplot(rows, 1, i + 1) for i in range(rows)]
    return fig, axes


def plot_traces(runs: Sequence[tuple[str, RunSeries]], title: str,
                out: str | os.PathLike[str]) -> FsPath:
    """PNG of ``h`` and ``v`` over time of each ``(controller, series)``; returns its path."""
    fig, (ax_h, ax_v) = _figure(2)
    for i, (name, s) in enumerate(runs):
        colour = f'C{i}'
        t = s.t - s.t[0]
        ax_h.plot(t, 100.0 * s.h, color=colour, label=name, lw=1.2)
        ax_v.plot(t, s.v, color=colour, label=name, lw=1.2)
    if runs:
        s = runs[0][1]
        ax_v.plot(s.t - s.t[0], s.v_d, 'k--', lw=0.8, label='desired')
    ax_h.set_ylabel('cross-track error (cm)')
    ax_h.axhspan(-5.0, 5.0, color='0.9', zorder=0)
    ax_h.set_title(title)
    ax_v.set_ylabel('forward speed (m/s)')
    ax_v.set_xlabel('time (s)')
    for ax in (ax_h, ax_v):
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=8, loc='best')
    path = FsPath(out)
    fig.savefig(path, dpi=110)
    return path


def plot_families(summary: Mapping[tuple[str, str], Mapping[str, float]],
                  controllers: Sequence[str], families: Sequence[str],
                  out: str | os.PathLike[str]) -> FsPath:
    """PNG of per-family grouped bars: success rate and median cross-track RMS."""
    fig, (ax_s, ax_c) = _figure(2, width=max(9.0, 0.8 * len(families) + 3.0), height=3.4)
    x = np.arange(len(families))
    width = 0.8 / max(1, len(controllers))
    for i, name in enumerate(controllers):
        ok = [100.0 * summary.get((name, f), {}).get('success', math.nan) for f in families]
        rms = [100.0 * summary.get((name, f), {}).get('cte_rms_conv', math.nan)
               for f in families]
        offset = (i - (len(controllers) - 1) / 2.0) * width
        ax_s.bar(x + offset, ok, width, label=name, color=f'C{i}')
        ax_c.bar(x + offset, rms, width, label=name, color=f'C{i}')
    ax_s.set_ylabel('success (%)')
    ax_s.set_ylim(0.0, 105.0)
    ax_c.set_ylabel('cross-track RMS after\nconvergence, median (cm)')
    ax_c.set_yscale('log')
    for ax in (ax_s, ax_c):
        ax.set_xticks(x, families, rotation=30, ha='right', fontsize=8)
        ax.grid(True, axis='y', lw=0.3)
    ax_s.legend(fontsize=8, ncols=len(controllers), loc='lower left')
    path = FsPath(out)
    fig.savefig(path, dpi=110)
    return path
