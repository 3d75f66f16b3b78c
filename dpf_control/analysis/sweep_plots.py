"""Figures of a sweep table (:func:`dpf_control.analysis.sweep.run_sweep`): heat maps over two
axes.

matplotlib (Agg) is imported only inside :func:`plot_sweep`; the sweep core never imports this.
"""

from __future__ import annotations

import os
from collections.abc import Mapping

import numpy as np

__all__ = ['FIGURES', 'plot_sweep']

FIGURES = (
    ('converge_time', 'time to converge (s)', 'mean'),
    ('peak_torque', 'peak |torque| (N m)', 'mean'),
    ('failed', 'failed runs (fraction)', 'mean'),
)
"""``(column, label, how runs on one cell are combined)`` of each figure."""


def _cells(table: Mapping[str, np.ndarray], x: str, y: str, column: str
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean of ``column`` over the runs on each ``(x, y)`` grid cell (nan values skipped)."""
    xs, ys = np.unique(table[x]), np.unique(table[y])
    ix = np.searchsorted(xs, table[x])
    iy = np.searchsorted(ys, table[y])
    values = np.asarray(table[column], dtype=float)
    finite = np.isfinite(values)
    total = np.zeros((len(ys), len(xs)))
    count = np.zeros((len(ys), len(xs)))
    np.add.at(total, (iy[finite], ix[finite]), values[finite])
    np.add.at(count, (iy[finite], ix[finite]), 1.0)
    with np.errstate(invalid='ignore', divide='ignore'):
        return xs, ys, np.where(count > 0, total / count, np.nan)


def _edges(values: np.ndarray) -> np.ndarray:
    if len(values) == 1:
        return np.array([values[0] - 0.5, values[0] + 0.5])
    mid = 0.5 * (values[1:] + values[:-1])
    return np.concatenate([[2 * values[0] - mid[0]], mid, [2 * values[-1] - mid[-1]]])


def plot_sweep(table: Mapping[str, np.ndarray], x: str, y: str | None,
               out_dir: str | os.PathLike[str], *, scatter: bool = False,
               title: str = '') -> list[str]:
    """One PNG per :data:`FIGURES` entry in ``out_dir``; returns the file names written.

    A grid gives heat maps of ``column`` over ``(x, y)`` (the mean over any other axes); with
    ``scatter`` (random samples) each run is a dot coloured by ``column``; with ``y=None``
    the column is drawn against ``x``.
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    os.makedirs(out_dir, exist_ok=True)
    written = []
    for column, label, _how in FIGURES:
        fig, ax = plt.subplots(figsize=(6.4, 4.8), dpi=100)
        if y is None:
            xs = np.unique(table[x])
            ix = np.searchsorted(xs, table[x])
            values = np.asarray(table[column], dtype=float)
            means = [np.nanmean(values[ix == i]) if np.any(np.isfinite(values[ix == i]))
                     else np.nan for i in range(len(xs))]
            ax.plot(xs, means, marker='o')
            ax.set_ylabel(label)
        elif scatter:
            dots = ax.scatter(table[x], table[y], c=np.asarray(table[column], dtype=float),
                              s=8, cmap='viridis')
            fig.colorbar(dots, ax=ax, label='failed (1) or not (0)' if column == 'failed'
                         else label)
            ax.set_ylabel(y)
        else:
            xs, ys, cells = _cells(table, x, y, column)
            mesh = ax.pcolormesh(_edges(xs), _edges(ys), np.ma.masked_invalid(cells),
                                 cmap='viridis', shading='flat')
            fig.colorbar(mesh, ax=ax, label=label)
            ax.set_ylabel(y)
        ax.set_xlabel(x)
        ax.set_title(title or label)
        name = os.path.join(os.fspath(out_dir), f'heatmap_{column}.png')
        fig.tight_layout()
        fig.savefig(name)
        plt.close(fig)
        written.append(name)
    return written
