"""The recorder node: serialized subscriptions written to a rosbag2 MCAP bag.

:class:`RecorderNode` subscribes with ``raw=True`` (no deserialisation). A callback only queues
the message with its wall time; the queue is written to the
:class:`~dpf_control.bags.writer.BagRecorder` in batches of ``batch`` messages (and every
``flush_interval``, and on :meth:`~RecorderNode.close`), stamped in arrival order. Writing a batch
at once keeps the caches warm, which costs less than writing each message from its own callback.
Nothing is dropped by the recorder itself: messages received and written are counted and a
failed write is reported. Losses before the callback (a full DDS history) are avoided with deep
(1000) reliable subscriptions. What a SIGKILL loses is the queue and the open chunk: at most
``flush_interval`` of messages.

In-process recording: topics named in ``in_process`` are not subscribed; nodes in the same
process hand their messages to :meth:`RecorderNode.record` instead (their ``tap=``, see
:data:`dpf_control.ros.rosutil.Tap`), which queues them as a subscription callback would, with no
DDS hop. ``dpf_run`` records this way. ``make bench`` rows ``ros.recorder.*`` measure what
recording costs the one-process lockstep loop this way and subscribed over DDS.

Topics: the package's topics (:data:`dpf_control.bags.topics.DEFAULT_TOPICS`, resolved in the
recorder's namespace with its remappings: ``-r __ns:=/r1`` records ``/r1/odom``, ...,
``/clock``) by default, else the
requested ones, or with ``all_topics`` every topic that appears (hidden ones excepted). The
package's topics (type known) are subscribed at once; others when the periodic graph check
sees a publisher, with the publishers' durability and reliability (transient-local if all
publishers are, best-effort if any is). ``/path`` is subscribed transient-local, so a latched
path published before the recorder started is recorded. The QoS stored with each connection
(offered_qos_profiles) is what a player should offer: reliable (best-effort if the publishers
were), volatile depth 10, or transient-local depth 1 for latched topics.

Timestamps (receive time):

``wall``
    system time (``time.time_ns()``) at reception.
``sim``
    the last ``/clock`` message received (the recorder reads ``/clock`` itself, which is what a
    node with ``use_sim_time`` sees, but ordered deterministically: a ``/clock`` message is
    stamped with its own time). Messages arriving before the first ``/clock`` are held and
    stamped with the first clock time; if no clock ever comes they get their wall times.
``auto`` (default)
    ``sim`` if ``/clock`` is among the recorded topics, else ``wall``; in ``auto``, when no
    ``/clock`` arrives within ``clock_wait`` seconds of the first held message the recording
    switches to ``wall`` for good (so a bag never mixes the two time bases).

Stamps are clamped to be non-decreasing over the whole bag (so per topic too): a clock that
jumps back (a restarted simulator, an NTP step) is held at its last value. The bag's
``metadata.yaml`` says which (``custom_data``: ``dpf_control.time_source`` ``sim`` or
``wall``, and the wall times of the first and last message received,
``dpf_control.wall_start_ns``/``wall_end_ns``), which ``dpf_bag info`` shows.

Selection: ``topics`` (names resolved like any topic name of the node, so relative names
take its namespace), ``regex`` (every topic whose name matches, ``re.search``), ``all_topics``;
``exclude`` (a regex) removes matching topics from any of these. ``qos_overrides`` (topic ->
:class:`QosOverride`, from a rosbag2 ``--qos-profile-overrides-path`` file) replace the
reliability, durability, history and depth the recorder subscribes with, and the QoS stored
for the topic.

Failures: a write that fails (a full disk) stops the recording at once: :attr:`failure` holds
the error, nothing more is written, and :meth:`close` raises
:class:`~dpf_control.bags.errors.BagError`
after closing the file as far as possible (the chunks flushed before stay recoverable).
"""

from __future__ import annotations

import functools
import os
import re
import struct
import time
from collections.abc import Collection, Mapping, Sequence
from pathlib import Path
from typing import Any, Literal, NamedTuple

import yaml
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden

from dpf_control.bags import topics as tp
from dpf_control.bags.bag_qos import make_qos
from dpf_control.bags.errors import BagError
from dpf_control.bags.metadata import TIME_SOURCE_KEY, WALL_END_KEY, WALL_START_KEY
from dpf_control.bags.writer import (
    DEFAULT_CHUNK_SIZE,
    DEFAULT_FLUSH_INTERVAL,
    BagRecorder,
    BagSummary,
)
from dpf_control.ros import qos
from dpf_control.ros.rosutil import message_class

TimeSource = Literal['auto', 'sim', 'wall']

DEFAULT_DEPTH = 1000
"""History depth of the recorder's subscriptions: bursts up to this size are not lost."""

DEFAULT_DISCOVERY_PERIOD = 0.5
"""Seconds between graph checks for newly appearing topics."""

DEFAULT_BATCH = 256
"""In-process messages written together (see :meth:`RecorderNode.record`)."""

DEFAULT_CLOCK_WAIT = 2.0
"""Seconds ``auto`` waits for a first ``/clock`` before falling back to wall time."""

_CDR_LE = b'\x00\x01'
_CLOCK_ONLY = '<clock only>'
"""Queue entry of a /clock message read for the time only (not recorded)."""


class RecordSummary(NamedTuple):
    """The outcome of a recording."""

    bag: BagSummary
    received: dict[str, int]
    """Messages received per subscribed topic."""
    time_source: Literal['sim', 'wall']
    """The time base the stamps are in."""

    @property
    def received_count(self) -> int:
        """Messages received in total."""
        return sum(self.received.values())

    @property
    def written_count(self) -> int:
        """Messages written in total."""
        return self.bag.message_count

    @property
    def dropped(self) -> int:
        """Messages received but not written (0 unless writes failed)."""
        return self.received_count - self.written_count


class QosOverride(NamedTuple):
    """The QoS the recorder subscribes a topic with (a ``--qos-profile-overrides-path`` entry)."""

    reliable: bool = True
    transient_local: bool = False
    depth: int = DEFAULT_DEPTH
    keep_all: bool = False


_QOS_KEYS = {'history', 'depth', 'reliability', 'durability'}
_QOS_IGNORED = {'deadline', 'lifespan', 'liveliness', 'liveliness_lease_duration',
                'avoid_ros_namespace_conventions'}


def load_qos_overrides(path: str | os.PathLike[str]) -> dict[str, QosOverride]:
    """Read a rosbag2 QoS overrides file: ``/topic: {reliability: best_effort, durability:
    transient_local, history: keep_last, depth: 10}`` per topic (deadline, lifespan and
    liveliness are accepted and ignored).

    Raises:
        ValueError: Unreadable, not a mapping of topics to QoS, or a bad value (named).
    """
    file = Path(path)
    try:
        doc = yaml.safe_load(file.read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        raise ValueError(f'cannot read {file}: {err}') from err
    if not isinstance(doc, dict):
        raise ValueError(f'{file}: expected a mapping of topic names to QoS profiles')
    out = {}
    for topic, profile in doc.items():
        if not isinstance(topic, str) or not isinstance(profile, dict):
            raise ValueError(f'{file}: {topic!r} must map a topic name to a QoS mapping')
        unknown = set(profile) - _QOS_KEYS - _QOS_IGNORED
        if unknown:
            raise ValueError(f'{file}: {topic}: unknown QoS keys {sorted(unknown)}')

        def choice(key: str, values: tuple[str, ...], default: str,
                   profile: dict[str, Any] = profile, topic: str = topic) -> str:
            value = str(profile.get(key, default)).lower()
            if value not in values:
                raise ValueError(f'{file}: {topic}: {key} must be one of {values}, not {value!r}')
            return value

        reliability = choice('reliability', ('reliable', 'best_effort', 'system_default'),
                             'reliable')
        durability = choice('durability', ('volatile', 'transient_local', 'system_default'),
                            'volatile')
        history = choice('history', ('keep_last', 'keep_all', 'system_default'), 'keep_last')
        depth = profile.get('depth', DEFAULT_DEPTH)
        if isinstance(depth, bool) or not isinstance(depth, int) or depth < 0:
            raise ValueError(f'{file}: {topic}: depth must be an integer >= 0, not {depth!r}')
        out[topic] = QosOverride(reliability != 'best_effort', durability == 'transient_local',
                                 depth or DEFAULT_DEPTH, history == 'keep_all')
    return out


def check_topic_name(name: str) -> str:
    """``name`` if it is a valid ROS topic name (absolute or relative, ``~`` allowed).

    Raises:
        ValueError: Why it is not (rcl's message).
    """
    from rclpy.exceptions import InvalidTopicNameException
    from rclpy.validate_full_topic_name import validate_full_topic_name
    from rclpy.validate_topic_name import validate_topic_name

    expanded = name if name.startswith('/') else '/node/' + name.removeprefix('~/')
    try:
        validate_topic_name(name)
        validate_full_topic_name(expanded)
    except InvalidTopicNameException as err:
        reason = str(err).split(':', 1)[-1].strip().splitlines()[0].rstrip(':')
        raise ValueError(f'invalid topic name {name!r}: {reason}') from None
    return name


def clock_ns(data: bytes) -> int:
    """Time (ns) in a serialized ``rosgraph_msgs/msg/Clock`` (CDR, either byte order)."""
    fmt = '<iI' if data[:2] == _CDR_LE else '>iI'
    sec, nanosec = struct.unpack_from(fmt, data, 4)
    return sec * 1_000_000_000 + nanosec


class RecorderNode(Node):
    """Records topics into a new bag until :meth:`close`.

    Args:
        output: The bag directory to create (must not exist).
        topics: Topic names to record; ``None`` records the package's topics.
        all_topics: Record every topic that appears (``topics`` is then ignored).
        in_process: Topics of the package published by nodes in this process that pass them
            to :meth:`record`: recorded (also when not in ``topics``) but not subscribed.
            Relative names (``odom``) are resolved in this node's namespace, as the nodes
            sharing its context and namespace resolve them.
        time_source: ``auto``, ``sim`` or ``wall`` (see the module docstring).
        depth: History depth of each subscription.
        discovery_period: Seconds between graph checks.
        clock_wait: Seconds ``auto`` waits for a first ``/clock``.
        chunk_size: Bytes per MCAP chunk.
        flush_interval: Seconds after which received messages are flushed to the file.
        batch: In-process messages queued before they are written (also written on any
            subscribed message, every ``flush_interval`` and on :meth:`close`).
        node_name: Name of the node.
        **node_kwargs: Passed to :class:`rclpy.node.Node` (e.g. ``context``).

    Raises:
        BagError: The bag cannot be created.
        ValueError: An ``in_process`` topic is not one of the package's.
    """

    def __init__(
        self,
        output: str | os.PathLike[str],
        topics: Sequence[str] | None = None,
        *,
        all_topics: bool = False,
        in_process: Collection[str] = (),
        time_source: TimeSource = 'auto',
        depth: int = DEFAULT_DEPTH,
        discovery_period: float = DEFAULT_DISCOVERY_PERIOD,
        clock_wait: float = DEFAULT_CLOCK_WAIT,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        flush_interval: float = DEFAULT_FLUSH_INTERVAL,
        batch: int = DEFAULT_BATCH,
        regex: str | None = None,
        exclude: str | None = None,
        qos_overrides: Mapping[str, QosOverride] | None = None,
        compression: str = '',
        max_bag_size: int = 0,
        max_bag_duration: float = 0.0,
        node_name: str = 'dpf_recorder',
        **node_kwargs: object,
    ) -> None:
        for name, value in (('discovery_period', discovery_period),
                            ('flush_interval', flush_interval), ('clock_wait', clock_wait)):
            if not (value >= 0.0 and value < float('inf')) or (
                    name == 'discovery_period' and value == 0.0):
                raise ValueError(f'{name} must be a finite number '
                                 f'{"> 0" if name == "discovery_period" else ">= 0"}, '
                                 f'not {value}')
        if depth < 1:
            raise ValueError(f'depth must be at least 1, not {depth}')
        try:
            self._regex = re.compile(regex) if regex else None
            self._exclude = re.compile(exclude) if exclude else None
        except re.error as err:
            raise ValueError(f'bad topic regex: {err}') from err
        if batch < 1:
            raise ValueError(f'batch must be at least 1, not {batch}')
        for name in topics or ():
            check_topic_name(name)
        if time_source not in ('auto', 'sim', 'wall'):
            raise ValueError(f"time_source must be 'auto', 'sim' or 'wall', not {time_source!r}")
        unknown = sorted(name for name in in_process if tp.topic_spec(name) is None)
        if unknown:
            raise ValueError('in_process topics must be the package\'s topics '
                             f'({", ".join(s.name for s in tp.DEFAULT_TOPICS)}), '
                             f'not {unknown}')
        super().__init__(node_name, **node_kwargs)  # type: ignore[arg-type]
        # the package's topics, resolved in this node's namespace (with its remappings)
        self.package_topics: dict[str, tp.TopicSpec] = {
            self.resolve_topic_name(spec.name): spec for spec in tp.DEFAULT_TOPICS}
        if topics is None:
            requested = [] if regex else list(self.package_topics)
        else:
            requested = [self.resolve_topic_name(name) for name in topics]
        self._named: frozenset[str] = frozenset(requested) if topics is not None else frozenset()
        self.in_process: frozenset[str] = frozenset(
            self.resolve_topic_name(name) for name in in_process)
        self.requested: frozenset[str] = frozenset(requested) | self.in_process
        self.all_topics = all_topics
        self.depth = depth
        self.clock_wait = clock_wait
        self.qos_overrides = dict(qos_overrides or {})
        self.failure: BagError | None = None
        """The write error that stopped the recording, if any."""
        self.clocks_read = 0
        """``/clock`` messages read for the time only (sim time, ``/clock`` not recorded)."""
        self._wall_first = 0
        self._wall_last = 0
        self.clock_topic = self.resolve_topic_name(tp.CLOCK.name)
        """``/clock`` (or where it is remapped to): the time of ``sim`` stamps."""
        records_clock = self._wants(self.clock_topic)
        self._mode: TimeSource = (
            ('sim' if records_clock else 'wall') if time_source == 'auto' else time_source
        )
        self._auto = time_source == 'auto'
        self._sim_clock: int | None = None
        self._last_stamp = 0
        self._held: list[tuple[str, bytes, int]] = []
        self._held_since = 0  # wall time (ns) of the first held message
        self._warned_no_clock = False
        self._received: dict[str, int] = {}
        # arrived, not yet written: topic, data and wall time (three lists: no tuple per
        # message for the garbage collector to track)
        self._queued_topics: list[str] = []
        self._queued_data: list[bytes] = []
        self._queued_wall: list[int] = []
        self._out: list[tuple[str, int, bytes]] = []  # stamped, to write: topic, stamp, data
        self.batch = batch
        self._write_errors = 0
        self._ignored: set[str] = set()
        self._checked_hash: set[str] = set()
        self._closed = False
        self._summary: RecordSummary | None = None

        self.bag = BagRecorder(output, chunk_size=chunk_size, flush_interval=flush_interval,
                               compression=compression, max_bag_size=max_bag_size,
                               max_bag_duration=max_bag_duration)
        self.bag.open()
        for name in sorted(set(self.package_topics) | self.requested):
            spec = self._spec(name)
            if spec is not None and (self._wants(name) or name in self.in_process):
                self._subscribe(name, spec.msgtype, latched=spec.latched, reliable=True,
                                subscribe=name not in self.in_process)
        if self._mode == 'sim' and self.clock_topic not in self._received:
            # Sim time without recording /clock: subscribe for the time only.
            self.create_subscription(
                message_class(tp.CLOCK.msgtype),
                self.clock_topic,
                self._on_clock_only,
                self._qos(latched=False, reliable=True),
                raw=True,
            )
        self.create_timer(discovery_period, self._discover)
        self.create_timer(flush_interval or DEFAULT_FLUSH_INTERVAL, self._periodic_flush)
        self._discover()

    @property
    def time_source(self) -> Literal['sim', 'wall']:
        """The time base in use (``sim`` until a fallback to wall time)."""
        return 'sim' if self._mode == 'sim' else 'wall'

    @property
    def subscribed(self) -> dict[str, str]:
        """Topics being recorded and their message types."""
        return self.bag.topics

    @property
    def received(self) -> dict[str, int]:
        """Messages received so far per subscribed topic."""
        return dict(self._received)

    def written(self) -> dict[str, int]:
        """Messages written so far per subscribed topic."""
        if not self._closed:
            self._drain()
        return self.bag.message_counts()

    def _qos(self, *, latched: bool, reliable: bool) -> QoSProfile:
        return qos.profile(self.depth, latched=latched, reliable=reliable)

    def _spec(self, name: str) -> tp.TopicSpec | None:
        """The package's spec of resolved topic ``name`` (remapped names included)."""
        return self.package_topics.get(name) or tp.topic_spec(name)

    def _wants(self, name: str) -> bool:
        if self._exclude is not None and self._exclude.search(name):
            return False
        if self.all_topics:
            return not topic_or_service_is_hidden(name)
        return name in self.requested or (
            self._regex is not None and self._regex.search(name) is not None)

    @property
    def missing(self) -> list[str]:
        """Topics named in ``topics`` (not excluded) that are not recorded: never seen, or of
        an unknown type."""
        return sorted(name for name in self._named - set(self.bag.topics) if self._wants(name))

    def _subscribe(self, topic: str, msgtype: str, *, latched: bool, reliable: bool,
                   subscribe: bool = True) -> bool:
        override = self.qos_overrides.get(topic)
        if override is not None:
            latched, reliable = override.transient_local, override.reliable
        try:
            msg_class = message_class(msgtype)
        except (ImportError, ValueError) as err:
            self._ignore(topic, f'no Python message package for {msgtype} ({err})')
            return False
        try:
            self.bag.add_topic(
                topic,
                msgtype,
                qos=[
                    make_qos(
                        reliable=reliable, transient_local=latched, depth=1 if latched else 10
                    )
                ],
            )
        except BagError as err:
            self._ignore(topic, str(err))
            return False
        self._received[topic] = 0
        if not subscribe:
            self.get_logger().info(f'recording {topic} [{msgtype}] in process')
            return True
        qos = self._qos(latched=latched, reliable=reliable)
        if override is not None:
            qos.history = HistoryPolicy.KEEP_ALL if override.keep_all else HistoryPolicy.KEEP_LAST
            qos.depth = override.depth
        self.create_subscription(
            msg_class, topic, functools.partial(self._on_message, topic), qos, raw=True
        )
        self.get_logger().info(f'recording {topic} [{msgtype}]')
        return True

    def _ignore(self, topic: str, reason: str) -> None:
        self._ignored.add(topic)
        self.get_logger().warning(f'not recording {topic}: {reason}')

    def _discover(self) -> None:
        """Subscribe to wanted topics that appeared; check type hashes of publishers."""
        if self._closed:
            return
        self._check_clock_wait()
        for name, types in self.get_topic_names_and_types():
            if name in self._ignored or not self._wants(name):
                continue
            if name in self._received:
                self._check_hash(name)
                continue
            known = [t for t in types if t in self.bag.typestore.fielddefs]
            if not known:
                self._ignore(name, f'message type {types} not in the typestore')
                continue
            spec = self._spec(name)
            if spec is not None and spec.msgtype in known:
                self._subscribe(name, spec.msgtype, latched=spec.latched, reliable=True)
                continue
            publishers = self.get_publishers_info_by_topic(name)
            if not publishers:
                continue  # wait for a publisher to learn its QoS
            profiles = [p.qos_profile for p in publishers]
            self._subscribe(
                name,
                known[0],
                latched=all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in profiles),
                reliable=all(q.reliability == ReliabilityPolicy.RELIABLE for q in profiles),
            )

    def _check_hash(self, topic: str) -> None:
        if topic in self._checked_hash:
            return
        msgtype = self.bag.topics[topic]
        expected = self.bag.typestore.hash_rihs01(msgtype)
        for info in self.get_publishers_info_by_topic(topic):
            self._checked_hash.add(topic)
            got = str(info.topic_type_hash)
            if info.topic_type == msgtype and got not in ('INVALID', expected):
                self.get_logger().warning(
                    f'{topic}: publisher {info.node_name} has type hash {got}, the recorded '
                    f'definition of {msgtype} has {expected}; readers may misdecode it'
                )

    def _periodic_flush(self) -> None:
        if not self._closed:
            self._drain()
            if self.bag.flush_interval:
                self.bag.flush()

    # --- time ---------------------------------------------------------------------------

    def _stamp(self, t: int) -> int:
        if t < self._last_stamp:
            t = self._last_stamp
        self._last_stamp = t
        return t

    def _check_clock_wait(self) -> None:
        if self._mode != 'sim' or self._sim_clock is not None:
            return
        self._drain()
        if not self._held or time.time_ns() - self._held_since < self.clock_wait * 1e9:
            return
        if self._auto:
            self.get_logger().warning(
                f'no /clock within {self.clock_wait:g} s: recording with wall time'
            )
            self._mode = 'wall'
            self._release_held(None)
            self._write_out()
        elif not self._warned_no_clock:
            self._warned_no_clock = True
            self.get_logger().warning(
                f'sim time requested but no /clock after {self.clock_wait:g} s: holding '
                f'{len(self._held)} messages until the first clock'
            )

    def _release_held(self, clock: int | None) -> None:
        held, self._held = self._held, []
        for topic, data, wall in held:
            self._out.append((topic, self._stamp(wall if clock is None else clock), data))

    def _set_clock(self, data: bytes) -> None:
        t = clock_ns(data)
        first = self._sim_clock is None
        self._sim_clock = t
        if first and self._held:
            self._release_held(t)

    # --- messages -----------------------------------------------------------------------
    # Every message, subscribed or handed over in process, is queued with its wall time on
    # arrival and written with the next batch: stamped, held or written in arrival order.

    def _on_message(self, topic: str, data: bytes) -> None:
        if self._closed:
            return
        self._received[topic] += 1
        topics = self._queued_topics
        topics.append(topic)
        self._queued_data.append(data)
        self._queued_wall.append(time.time_ns())
        if len(topics) >= self.batch:
            self._drain()

    def _on_clock_only(self, data: bytes) -> None:
        if not self._closed and self._mode == 'sim':
            self.clocks_read += 1
            self._queued_topics.append(_CLOCK_ONLY)
            self._queued_data.append(data)
            self._queued_wall.append(0)

    def record(self, topic: str, data: bytes) -> None:
        """Record a message published in this process (a :data:`~dpf_control.ros.rosutil.Tap`).

        Only ``in_process`` topics are recorded (others are recorded from their subscription,
        or not at all), exactly as if the message had arrived on a subscription.
        """
        if topic in self.in_process:
            self._on_message(topic, data)

    def _drain(self) -> None:
        """Stamp the queued messages in order and write them (in one batch: warm caches)."""
        walls = self._queued_wall
        if walls:
            if not self._wall_first:
                self._wall_first = next((w for w in walls if w), 0)
            self._wall_last = max(self._wall_last, walls[-1])
        queue = zip(self._queued_topics, self._queued_data, self._queued_wall, strict=True)
        self._queued_topics, self._queued_data, self._queued_wall = [], [], []
        clock = self.clock_topic
        out = self._out
        for topic, data, wall in queue:
            if topic == clock or topic is _CLOCK_ONLY:
                if self._mode == 'sim':
                    self._set_clock(data)
                if topic is _CLOCK_ONLY:
                    continue
            if self._mode == 'wall':
                out.append((topic, self._stamp(wall), data))
            elif self._sim_clock is not None:
                out.append((topic, self._stamp(self._sim_clock), data))
            else:
                if not self._held:
                    self._held_since = wall
                self._held.append((topic, data, wall))
        self._write_out()

    def _write_out(self) -> None:
        out, self._out = self._out, []
        if not out or self.failure is not None:
            self._write_errors += len(out)
            return
        try:
            self.bag.write_many(out)
        except BagError as err:
            self._write_errors += len(out)
            self.failure = err
            self._closed = True
            self.get_logger().error(f'recording stopped: {err}')

    # --- end ----------------------------------------------------------------------------

    def close(self) -> RecordSummary:
        """Stop recording, write held messages, close the bag; idempotent.

        Raises:
            BagError: A write failed during the recording (:attr:`failure`) or on closing;
                the file is closed, its flushed chunks recoverable with ``dpf_bag recover``.
        """
        if self._summary is not None:
            return self._summary
        if not self._closed:
            self._drain()
        self._closed = True
        if self.failure is not None:
            self._fail()
        if self._held:
            if self._mode == 'sim':
                self.get_logger().warning(
                    f'no /clock received: {len(self._held)} messages stamped with wall time'
                )
            self._mode = 'wall'
            self._release_held(None)
            self._write_out()
            if self.failure is not None:
                self._fail()
        self.bag.custom_data.update({
            TIME_SOURCE_KEY: self.time_source, WALL_START_KEY: str(self._wall_first),
            WALL_END_KEY: str(self._wall_last)})
        try:
            bag = self.bag.close()
        except BagError as err:
            self.failure = err
            self._fail()
        self._summary = RecordSummary(bag, dict(self._received), self.time_source)
        return self._summary

    def _fail(self) -> None:
        """Close what can be closed after a failed write, then raise the failure."""
        assert self.failure is not None
        try:
            self.bag.close()
        except BagError:
            self.bag.abort()
        raise BagError(f'{self.failure}; {self._write_errors} messages not written; what was '
                       f'flushed before is kept (dpf_bag recover {self.bag.path} if the bag '
                       f'does not open)')

    def destroy_node(self) -> None:
        """Close the bag (if still open) and destroy the node; a failed close is logged."""
        try:
            if self._summary is None and self.bag.is_open:
                self.close()
        except BagError as err:
            self.get_logger().error(str(err))
        finally:
            super().destroy_node()
