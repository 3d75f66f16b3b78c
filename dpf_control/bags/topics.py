"""The package's topics in one place: names, message types, QoS kind.

Nodes, the recorder, the player and the offline tools take topic names and types from here, so a
rename happens once. Type strings use the ROS 2 form ``package/msg/Name``.

Names are relative (``odom``, ``wheel_torques``, ...), so every node resolves them in its
namespace and applies remappings (``--ros-args -r __ns:=/r1 -r odom:=odom2``): two robots run
on one graph under ``/r1`` and ``/r2``. The controller's private topics (``~/state``,
``~/markers``) are listed by the name they resolve to for the node ``dpf_controller``
(``dpf_controller/state``, so ``/r1/dpf_controller/state`` under ``/r1``). ``/clock`` and
``/diagnostics`` are absolute, as ROS requires. Bags hold the fully resolved names
(``/r1/odom``); :func:`topic_spec` finds the spec of a resolved name by its suffix and
:func:`resolve` resolves a spec's name in a namespace without rclpy.

This module imports no ROS package. The rclpy QoS profiles for these topics are in
:mod:`dpf_control.ros.qos`, the message classes come from
:func:`dpf_control.ros.rosutil.message_class`.

>>> ODOM.name, ODOM.msgtype
('odom', 'nav_msgs/msg/Odometry')
>>> TOPICS_BY_NAME['path'].latched
True
>>> resolve(ODOM.name, '/r1'), resolve(CLOCK.name, '/r1')
('/r1/odom', '/clock')
>>> topic_spec('/r1/dpf_controller/state') is CONTROLLER_STATE
True
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import NamedTuple


class TopicSpec(NamedTuple):
    """One topic: name, ROS 2 message type and whether it is latched (transient-local)."""

    name: str
    """Topic name: relative (``odom``, resolved in the node's namespace) or absolute
    (``/clock``)."""
    msgtype: str
    """Message type, e.g. ``nav_msgs/msg/Odometry``."""
    latched: bool = False
    """Transient-local durability: late subscribers get the last message."""

    def full_name(self, namespace: str = '/') -> str:
        """The name resolved in ``namespace`` (``/odom``, ``/r1/odom``; see :func:`resolve`)."""
        return resolve(self.name, namespace)


ODOM = TopicSpec('odom', 'nav_msgs/msg/Odometry')
JOINT_STATES = TopicSpec('joint_states', 'sensor_msgs/msg/JointState')
CLOCK = TopicSpec('/clock', 'rosgraph_msgs/msg/Clock')
WHEEL_TORQUES = TopicSpec('wheel_torques', 'std_msgs/msg/Float64MultiArray')
PATH = TopicSpec('path', 'nav_msgs/msg/Path', latched=True)
DESIRED_SPEED = TopicSpec('desired_speed', 'std_msgs/msg/Float64')
INITIAL_POSE = TopicSpec('initialpose', 'geometry_msgs/msg/PoseWithCovarianceStamped')
CONTROLLER_STATE = TopicSpec('dpf_controller/state', 'std_msgs/msg/Float64MultiArray')
"""The controller's ``~/state``: numbers named by the layout
(:mod:`dpf_control.bags.controller_state`)."""
CONTROLLER_MARKERS = TopicSpec('dpf_controller/markers', 'visualization_msgs/msg/MarkerArray')
DIAGNOSTICS = TopicSpec('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray')
"""The nodes' status for the ROS diagnostic tools (absolute, as they expect)."""

LEGACY_CONTROLLER_STATE_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'
"""The type of ``~/state`` in older bags (string key-values), still read by the evaluation."""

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
"""The topics of the package that are recorded, in the order tools list them."""

TOPICS_BY_NAME: Mapping[str, TopicSpec] = {spec.name: spec for spec in DEFAULT_TOPICS}
""":data:`DEFAULT_TOPICS` keyed by topic name."""

DEFAULT_DEPTH = 10
"""History depth of the package's publishers and subscriptions."""

STREAM_DEPTH = 1000
"""History depth of the nodes' per-step publishers (odometry, joint states, clock, torques).

A lockstep run publishes as fast as the loop goes; with keep-last history a reliable writer
drops samples that a slower reader (a recorder in another process) has not acknowledged yet,
so the writers keep a deeper history than the default."""


_TOKEN = re.compile(r'[A-Za-z_][A-Za-z0-9_]*')


def check_namespace(namespace: str) -> str:
    """``namespace`` made absolute (``r1`` -> ``/r1``, ``''`` -> ``/``), checked by ROS's rule
    (tokens of letters, digits and ``_``, not starting with a digit).

    Raises:
        ValueError: Not a valid namespace (the message says why).
    """
    ns = namespace if namespace.startswith('/') else '/' + namespace
    if ns != '/':
        ns = ns.rstrip('/')
    bad = [t for t in ns.split('/')[1:] if ns != '/' and not _TOKEN.fullmatch(t)]
    if bad:
        raise ValueError(f'namespace {namespace!r} is not valid: {bad[0]!r} is not a name '
                         '(letters, digits and _, not starting with a digit)')
    return ns


def resolve(name: str, namespace: str = '/') -> str:
    """``name`` resolved in ``namespace`` as rcl does without remappings: an absolute name
    stays, a relative one is put under the namespace (``('odom', '/r1')`` -> ``/r1/odom``).

    Private names (``~/...``) need the node's name: use ``Node.resolve_topic_name``.
    """
    if name.startswith('/'):
        return name
    if name.startswith('~'):
        raise ValueError(f'{name!r} is private: resolve it with the node (resolve_topic_name)')
    ns = namespace.rstrip('/')
    if ns and not ns.startswith('/'):
        ns = '/' + ns
    return f'{ns}/{name}'


def namespace_of(resolved: str, spec: TopicSpec) -> str | None:
    """The namespace ``resolved`` is ``spec``'s topic in (``/r1/odom`` -> ``/r1``,
    ``/odom`` -> ``/``), or ``None`` if it is not that topic."""
    if spec.name.startswith('/'):
        return '/' if resolved == spec.name else None
    suffix = '/' + spec.name
    if not resolved.endswith(suffix):
        return None
    return resolved[:-len(suffix)] or '/'


def topic_spec(name: str) -> TopicSpec | None:
    """The package's spec of topic ``name``, or ``None`` for a foreign topic.

    ``name`` is a spec's name (``odom``) or a resolved name in any namespace (``/odom``,
    ``/r1/odom``, ``/r1/dpf_controller/state``); ``/diagnostics`` is known too.
    """
    spec = TOPICS_BY_NAME.get(name)
    if spec is not None:
        return spec
    if name == DIAGNOSTICS.name:
        return DIAGNOSTICS
    if not name.startswith('/'):
        return None
    # the longest matching suffix: /r1/dpf_controller/state is the state, not a foreign 'state'
    matches = [s for s in DEFAULT_TOPICS if namespace_of(name, s) is not None]
    return max(matches, key=lambda s: len(s.name)) if matches else None
