"""The rclpy QoS profiles of the package's publishers and subscriptions, in one place.

Every profile is keep-last with a given depth. Reliability is reliable unless a recorder
subscribes to a best-effort publisher (a reliable reader would not match it). Durability is
transient-local for latched topics (``/path``, the controller's markers: a late subscriber still
gets the last message) and volatile for the rest.

Topic names, types and which topics are latched live in :mod:`dpf_control.bags.topics` (which
imports no ROS package); this module turns them into ``rclpy.qos.QoSProfile`` objects. Bag files
store QoS in rosbags' own types, built in :mod:`dpf_control.bags.bag_qos` without rclpy.

>>> LATCHED.depth, LATCHED.durability.name
(1, 'TRANSIENT_LOCAL')
>>> qos_profile('/odom', depth=5).durability.name
'VOLATILE'
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from dpf_control.bags.topics import DEFAULT_DEPTH, TopicSpec, topic_spec


def profile(depth: int = DEFAULT_DEPTH, *, latched: bool = False,
            reliable: bool = True) -> QoSProfile:
    """Keep-last ``depth``; transient-local if ``latched``; best-effort unless ``reliable``."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


LATCHED = profile(1, latched=True)
"""A latched topic's profile: reliable, transient-local, the last message only."""


def qos_profile(topic: TopicSpec | str, depth: int = DEFAULT_DEPTH) -> QoSProfile:
    """The QoS to publish or subscribe ``topic`` with: reliable, keep-last ``depth``.

    Latched topics (``/path``) are transient-local: a late subscriber still gets the last
    ``depth`` messages. Foreign topic names get volatile durability.
    """
    spec = topic_spec(topic) if isinstance(topic, str) else topic
    return profile(depth, latched=spec is not None and spec.latched)
