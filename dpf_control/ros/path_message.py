"""Messages of a core path: its ``nav_msgs/Path`` (poses in the path's frame) and its
``visualization_msgs/MarkerArray`` (the strips of :mod:`dpf_control.core.nodes.markers`)."""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

from dpf_control.core.nodes import markers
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


def markers_message(strips: Iterable[markers.Strip], frame: str) -> Any:
    """The strips as a ``MarkerArray`` of line strips in ``frame``, after one marker that
    deletes the old ones."""
    from geometry_msgs.msg import Point
    from visualization_msgs.msg import Marker, MarkerArray

    arr = MarkerArray()
    clear = Marker()
    clear.ns, clear.action = markers.NAMESPACE, Marker.DELETEALL
    arr.markers.append(clear)
    for strip in strips:
        m = Marker()
        m.header.frame_id = frame
        m.ns, m.id = markers.NAMESPACE, strip.id
        m.type, m.action = Marker.LINE_STRIP, Marker.ADD
        m.scale.x = markers.WIDTH
        m.pose.orientation.w = 1.0
        m.color.r, m.color.g, m.color.b, m.color.a = strip.color
        m.points = [Point(x=px, y=py, z=0.0) for px, py in strip.points.tolist()]
        arr.markers.append(m)
    return arr
