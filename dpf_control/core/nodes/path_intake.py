"""From the poses of a ``nav_msgs/Path`` to a path ready to swap in (pure, no ROS).

The node decodes the message (frames and poses) and hands them here in its path worker, never
on the thread that answers odometry: the frames are checked, the poses read as lines and arcs
(sparse or dense, :func:`~dpf_control.core.paths.path.from_poses`), the path's search tables
built, its markers drawn and its speed plan made (:func:`~dpf_control.core.law.controller.
prepare_plan`), so the swap at the next odometry costs nothing. The poses of the path in use
sent again are no new path (its progress is kept). A bad path raises
:class:`~dpf_control.core.errors.PathError` (or ``ValueError``) with the reason.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np

from dpf_control.core.errors import PathError
from dpf_control.core.law.controller import ControllerConfig, PreparedPlan, prepare_plan
from dpf_control.core.nodes.markers import Strip, path_strips
from dpf_control.core.paths.geometry import yaws_from_quaternions
from dpf_control.core.paths.path import GeometricPath, from_poses, rows_array


class PreparedPath(NamedTuple):
    """A path ready to be taken up: with its markers and its speed plan (``None``: none)."""

    path: GeometricPath
    strips: tuple[Strip, ...]
    plan: PreparedPlan | None


class PathIntake:
    """Checks and builds paths; remembers the poses of the last one accepted."""

    def __init__(self) -> None:
        self._last: np.ndarray | None = None

    def forget(self) -> None:
        """No path in use (the next one is new whatever its poses)."""
        self._last = None

    def prepare(self, frame_id: str, pose_frames: Mapping[str, int],
                poses: Sequence[Sequence[float]], *, frame: str, fit_tolerance: float,
                config: ControllerConfig) -> PreparedPath | None:
        """The path of a message with header frame ``frame_id``, the pose frames
        ``{frame: first pose}`` and ``poses`` ``(x, y, z, qx, qy, qz, qw)``, planned for
        ``config``; ``None`` for the poses of the path in use again."""
        if frame_id and frame_id != frame:
            raise PathError(f"path frame '{frame_id}' is not '{frame}'")
        for name, i in pose_frames.items():
            if name and name != frame:
                raise PathError(f"pose {i} frame '{name}' is not '{frame}'")
        raw = rows_array(poses, 7)
        if self._last is not None and np.array_equal(raw, self._last):
            return None     # the path in use, sent again: its progress is kept
        planar = np.column_stack((raw[:, :2], np.zeros(len(raw))))
        if len(raw) >= 2:
            planar[:, 2] = yaws_from_quaternions(raw[:, 3:7])
        path = from_poses(planar, fit_tolerance=fit_tolerance)
        path.acquire(*path.start)     # builds its search tables here, not in the control step
        prepared = PreparedPath(path, path_strips(path), prepare_plan(path, config))
        self._last = raw
        return prepared
