"""The ``nav_msgs/Path`` form of a core path (poses in the path's frame)."""

from __future__ import annotations

import math

from dpf_control.core.paths.path import GeometricPath, to_poses


def to_message(path: GeometricPath, frame: str, spacing: float | None):
    """``nav_msgs/Path`` of ``path``: sparse, or sampled every ``spacing`` m."""
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path as PathMsg

    msg = PathMsg()
    msg.header.frame_id = frame
    for x, y, yaw in to_poses(path, spacing):
        ps = PoseStamped()
        ps.header.frame_id = frame
        ps.pose.position.x, ps.pose.position.y = float(x), float(y)
        ps.pose.orientation.z = math.sin(0.5 * yaw)
        ps.pose.orientation.w = math.cos(0.5 * yaw)
        msg.poses.append(ps)
    return msg
