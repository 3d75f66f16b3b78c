"""The package's topics in one place: names, message types, QoS kind.

Nodes, the recorder, the player and the offline tools take topic names and types from here, so a
rename happens once. Type strings use the ROS 2 form ``package/msg/Name``.

This module imports no ROS package at import time; :func:`message_class` imports the message
packages when called. The rclpy QoS profiles for these topics are in :mod:`dpf_control.qos`.

>>> ODOM.name, ODOM.msgtype
('/odom', 'nav_msgs/msg/Odometry')
>>> TOPICS_BY_NAME['/path'].latched
True
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from typing import NamedTuple


class TopicSpec(NamedTuple):
    """One topic: name, ROS 2 message type and whether it is latched (transient-local)."""

    name: str
    """Absolute topic name, e.g. ``/odom``."""
    msgtype: str
    """Message type, e.g. ``nav_msgs/msg/Odometry``."""
    latched: bool = False
    """Transient-local durability: late subscribers get the last message."""


ODOM = TopicSpec('/odom', 'nav_msgs/msg/Odometry')
JOINT_STATES = TopicSpec('/joint_states', 'sensor_msgs/msg/JointState')
CLOCK = TopicSpec('/clock', 'rosgraph_msgs/msg/Clock')
WHEEL_TORQUES = TopicSpec('/wheel_torques', 'std_msgs/msg/Float64MultiArray')
PATH = TopicSpec('/path', 'nav_msgs/msg/Path', latched=True)
DESIRED_SPEED = TopicSpec('/desired_speed', 'std_msgs/msg/Float64')
CONTROLLER_STATE = TopicSpec('/dpf_controller/state', 'diagnostic_msgs/msg/DiagnosticArray')
CONTROLLER_MARKERS = TopicSpec('/dpf_controller/markers', 'visualization_msgs/msg/MarkerArray')

DEFAULT_TOPICS: tuple[TopicSpec, ...] = (
    ODOM,
    JOINT_STATES,
    CLOCK,
    WHEEL_TORQUES,
    PATH,
    DESIRED_SPEED,
    CONTROLLER_STATE,
    CONTROLLER_MARKERS,
)
"""All topics of the package, in the order tools list them."""

TOPICS_BY_NAME: Mapping[str, TopicSpec] = {spec.name: spec for spec in DEFAULT_TOPICS}
""":data:`DEFAULT_TOPICS` keyed by topic name."""

DEFAULT_DEPTH = 10
"""History depth of the package's publishers and subscriptions."""

STREAM_DEPTH = 1000
"""History depth of the nodes' per-step publishers (odometry, joint states, clock, torques).

A lockstep run publishes as fast as the loop goes; with keep-last history a reliable writer
drops samples that a slower reader (a recorder in another process) has not acknowledged yet,
so the writers keep a deeper history than the default."""


def topic_spec(name: str) -> TopicSpec | None:
    """The package's spec of topic ``name``, or ``None`` for a foreign topic."""
    return TOPICS_BY_NAME.get(name)


def message_class(msgtype: str) -> type:
    """The rclpy message class of ``msgtype`` (``nav_msgs/msg/Odometry`` -> ``Odometry``).

    Raises:
        ValueError: ``msgtype`` is not of the form ``package/msg/Name``.
        ImportError: The message package is not installed.
    """
    parts = msgtype.split('/')
    if len(parts) != 3 or not all(parts):
        raise ValueError(f'message type {msgtype!r} is not of the form package/msg/Name')
    package, kind, name = parts
    module = importlib.import_module(f'{package}.{kind}')
    try:
        return getattr(module, name)  # type: ignore[no-any-return]
    except AttributeError as err:
        raise ImportError(f'{package}.{kind} has no message {name!r}') from err
