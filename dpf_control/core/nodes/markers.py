"""The path as RViz draws it: line strips, as plain data (the node makes the MarkerArray).

One strip per run of lines (blue) or of arcs (orange), at most
:data:`~dpf_control.core.paths.path.MARKER_MAX_POINTS` points in all
(:func:`~dpf_control.core.paths.path.polylines`); a new path first deletes the old strips.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from dpf_control.core.paths.path import MARKER_MAX_POINTS, GeometricPath, polylines

NAMESPACE = 'dpf_path'
"""The markers' namespace (``Marker.ns``)."""
WIDTH = 0.03
"""Line width (m, ``Marker.scale.x``)."""
LINE_COLOR = (0.1, 0.5, 1.0, 1.0)
ARC_COLOR = (1.0, 0.5, 0.1, 1.0)
"""RGBA of the runs of lines and of arcs."""


class Strip(NamedTuple):
    """One line strip: its id in :data:`NAMESPACE`, RGBA colour and ``(n, 2)`` points (m)."""

    id: int
    color: tuple[float, float, float, float]
    points: np.ndarray


def path_strips(path: GeometricPath, max_points: int = MARKER_MAX_POINTS) -> tuple[Strip, ...]:
    """The strips that draw ``path``."""
    return tuple(Strip(i, LINE_COLOR if is_line else ARC_COLOR, points)
                 for i, (is_line, points) in enumerate(polylines(path, max_points)))
