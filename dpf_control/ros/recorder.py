"""The recorder node: serialized subscriptions written to a rosbag2 MCAP bag.

:class:`RecorderNode` takes one :class:`~dpf_control.bags.record_options.RecordOptions`. Its
subscriptions (``raw=True``: no deserialisation) belong to an intake node that no executor
spins: every ``POLL_PERIOD`` (2 ms) the recorder takes every waiting message itself, with its
message info, and queues it with its reception time, in the order the middleware received
them. (The EventsExecutor of these wheels cannot hand a callback its message info, and the
single-threaded one, which can, records a fifth as fast.) The queue is written to the
:class:`~dpf_control.bags.writer.BagRecorder` in batches of ``batch`` messages (and every
``flush_interval``, and on :meth:`~RecorderNode.close`), stamped in arrival order. Writing a batch
at once keeps the caches warm, which costs less than writing each message on its own.

Losses: nothing is dropped by the recorder itself: messages received and written are counted
and a failed write is reported. Messages lost before reception (a recorder that falls behind
more than the subscription's depth, 1000: the middleware drops the oldest) are counted from the
gaps in each publisher's publication sequence numbers (:attr:`RecordSummary.lost`); a topic with
several publishers cannot be counted (the message info names no publisher) and is listed as
``uncounted``. The middleware's own lost-message event (``SubscriptionEventCallbacks
(message_lost=...)``) never fires for such losses with these wheels (Fast DDS 2.14: 0 events
while 2,266 of 3,000 messages were lost). What a SIGKILL loses is the queue and the open chunk:
at most ``flush_interval`` of messages.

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

One time base: a ``/clock`` published by two nodes (two simulators, two robots on one graph)
cannot be told apart message by message, and stamps taken from it would jump between the two
times. So the clock is taken only once two graph checks in a row saw one publisher of it
(messages are held meanwhile, then stamped as they came); with several, ``auto`` stamps with
wall time and stops recording ``/clock``, and ``sim`` goes on with an error logged. To record
one robot's simulated time, remap its clock on its simulator and on the recorder (``-r
/clock:=/r1/clock``).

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

import re
import struct
import time
from typing import Any, Literal, NamedTuple

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden

from dpf_control.bags import topics as tp
from dpf_control.bags.bag_qos import make_qos
from dpf_control.bags.errors import BagError
from dpf_control.bags.metadata import TIME_SOURCE_KEY, WALL_END_KEY, WALL_START_KEY
from dpf_control.bags.record_options import DEFAULT_FLUSH_INTERVAL, RecordOptions, TimeSource
from dpf_control.bags.writer import BagRecorder, BagSummary
from dpf_control.ros import qos
from dpf_control.ros.rosutil import message_class

POLL_PERIOD = 0.002
"""Seconds between two takes of the waiting messages: at the subscriptions' depth of 1000,
up to 500,000 messages/s of a topic are taken before the middleware drops any."""

_CDR_LE = b'\x00\x01'
_CLOCK_ONLY = '<clock only>'
"""Queue entry of a /clock message read for the time only (not recorded)."""


def _never(_data: bytes) -> None:
    """The callback of the intake subscriptions: never called (no executor spins them)."""


class _Sequence:
    """The publication sequence numbers a subscription has seen: what the middleware lost.

    The middleware numbers each publisher's messages 1, 2, 3, ...; a message that the
    subscription's history dropped (the recorder fell behind) is a number never seen. With
    several publishers on the topic their numbers interleave and cannot be told apart (rclpy's
    message info names no publisher): the topic is then left uncounted.
    """

    __slots__ = ('first', 'last', 'lost', 'span', 'uncounted')

    def __init__(self) -> None:
        self.first = self.last = 0
        self.span = 0
        """Messages received from ``first`` to ``last`` (inclusive)."""
        self.lost = 0
        """Lost in earlier runs of numbers (a publisher restarted)."""
        self.uncounted = False

    def numbered(self, seq: int) -> None:
        if self.first and seq > self.last:
            self.span += 1
            self.last = seq
            return
        self.lost += self.gap()  # the first, or numbers start again: a publisher restarted
        self.first = self.last = seq
        self.span = 1

    def gap(self) -> int:
        return self.last - self.first + 1 - self.span if self.first else 0

    @property
    def total(self) -> int:
        """Messages lost before reception (0 when uncounted)."""
        return 0 if self.uncounted else self.lost + self.gap()


class RecordSummary(NamedTuple):
    """The outcome of a recording."""

    bag: BagSummary
    received: dict[str, int]
    """Messages received per subscribed topic."""
    time_source: Literal['sim', 'wall']
    """The time base the stamps are in."""
    lost: dict[str, int]
    """Messages lost before reception per subscribed topic (gaps in the publishers' sequence
    numbers: the recorder fell behind and the middleware dropped them)."""
    uncounted: tuple[str, ...] = ()
    """Topics whose losses could not be counted (several publishers)."""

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

    @property
    def lost_count(self) -> int:
        """Messages lost before reception in total."""
        return sum(self.lost.values())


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
        options: What to record, where, and how (:class:`~dpf_control.bags.record_options.
            RecordOptions`; the module docstring says what each does here).
        node_name: Name of the node.
        **node_kwargs: Passed to :class:`rclpy.node.Node` (e.g. ``context``, ``namespace``).

    Raises:
        BagError: The bag cannot be created.
        ValueError: A topic name is not valid.
    """

    def __init__(self, options: RecordOptions, *, node_name: str = 'dpf_recorder',
                 **node_kwargs: Any) -> None:
        for name in options.topics or ():
            check_topic_name(name)
        self.options = options
        self._regex = re.compile(options.regex) if options.regex else None
        self._exclude = re.compile(options.exclude) if options.exclude else None
        super().__init__(node_name, **node_kwargs)
        # The subscriptions live on a node no executor spins: the recorder takes their
        # messages itself, with their message info (see the module docstring).
        self._intake = Node(f'{self.get_name()}_intake', context=self.context,
                            namespace=self.get_namespace(), use_global_arguments=False,
                            enable_rosout=False, start_parameter_services=False)
        # the package's topics, resolved in this node's namespace (with its remappings)
        self.package_topics: dict[str, tp.TopicSpec] = {
            self.resolve_topic_name(spec.name): spec for spec in tp.DEFAULT_TOPICS}
        topics = options.topics
        if topics is None:
            requested = [] if options.regex else list(self.package_topics)
        else:
            requested = [self.resolve_topic_name(name) for name in topics]
        self._named: frozenset[str] = frozenset(requested) if topics is not None else frozenset()
        self.in_process: frozenset[str] = frozenset(
            self.resolve_topic_name(name) for name in options.in_process)
        self.requested: frozenset[str] = frozenset(requested) | self.in_process
        self.all_topics = options.all_topics
        self.depth = options.depth
        self.clock_wait = options.clock_wait
        self.qos_overrides = dict(options.qos_overrides)
        self.failure: BagError | None = None
        """The write error that stopped the recording, if any."""
        self.clocks_read = 0
        """``/clock`` messages read for the time only (sim time, ``/clock`` not recorded)."""
        self._wall_first = 0
        self._wall_last = 0
        self.clock_topic = self.resolve_topic_name(tp.CLOCK.name)
        """``/clock`` (or where it is remapped to): the time of ``sim`` stamps."""
        records_clock = self._wants(self.clock_topic)
        time_source = options.time_source
        self._mode: TimeSource = (
            ('sim' if records_clock else 'wall') if time_source == 'auto' else time_source
        )
        self._auto = time_source == 'auto'
        self._sim_clock: int | None = None
        self._clock_ticks = 0  # graph checks that saw one clock publisher while clocks waited
        self._clock_confirmed = self.clock_topic in self.in_process
        self._warned_clocks = False
        self._last_stamp = 0
        self._held: list[tuple[str, bytes, int]] = []
        self._held_since = 0  # wall time (ns) of the first held message
        self._warned_no_clock = False
        self._received: dict[str, int] = {}
        self._sequences: dict[str, _Sequence] = {}
        self._subs_by_topic: dict[str, Subscription] = {}
        # arrived, not yet written: topic, data and wall time (three lists: no tuple per
        # message for the garbage collector to track)
        self._queued_topics: list[str] = []
        self._queued_data: list[bytes] = []
        self._queued_wall: list[int] = []
        self._out: list[tuple[str, int, bytes]] = []  # stamped, to write: topic, stamp, data
        self.batch = options.batch
        self._write_errors = 0
        self._ignored: set[str] = set()
        self._checked_hash: set[str] = set()
        self._closed = False
        self._summary: RecordSummary | None = None

        self.bag = BagRecorder(options.output, chunk_size=options.chunk_size,
                               flush_interval=options.flush_interval,
                               compression=options.compression,
                               max_bag_size=options.max_bag_size,
                               max_bag_duration=options.max_bag_duration)
        self.bag.open()
        for name in sorted(set(self.package_topics) | self.requested):
            spec = self._spec(name)
            if spec is not None and (self._wants(name) or name in self.in_process):
                self._subscribe(name, spec.msgtype, latched=spec.latched, reliable=True,
                                subscribe=name not in self.in_process)
        if self._mode == 'sim' and self.clock_topic not in self._received:
            # Sim time without recording /clock: subscribe for the time only.
            self._clock_only: Subscription | None = self._intake.create_subscription(
                message_class(tp.CLOCK.msgtype),
                self.clock_topic,
                _never,
                self._qos(latched=False, reliable=True),
                raw=True,
            )
        self.create_timer(POLL_PERIOD, self._poll)
        self.create_timer(options.discovery_period, self._discover)
        self.create_timer(options.flush_interval or DEFAULT_FLUSH_INTERVAL, self._periodic_flush)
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
        self._sequences[topic] = _Sequence()
        self._subs_by_topic[topic] = self._intake.create_subscription(
            msg_class, topic, _never, qos, raw=True)
        self.get_logger().info(f'recording {topic} [{msgtype}]')
        return True

    def _ignore(self, topic: str, reason: str) -> None:
        self._ignored.add(topic)
        self.get_logger().warning(f'not recording {topic}: {reason}')

    def _discover(self) -> None:
        """Subscribe to wanted topics that appeared; check type hashes of publishers."""
        if self._closed:
            return
        self._check_clocks()
        self._check_clock_wait()
        for topic, sub in self._subs_by_topic.items():
            if sub.get_publisher_count() > 1:  # their sequence numbers interleave
                self._sequences[topic].uncounted = True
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
        if any(t == self.clock_topic or t is _CLOCK_ONLY for t, _, _ in self._held):
            return  # a clock came: waiting for the graph to confirm it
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
        """Stamp the held messages with ``clock`` (their wall times if None), in order."""
        held, self._held = self._held, []
        for topic, data, wall in held:
            if topic is not _CLOCK_ONLY:
                self._out.append((topic, self._stamp(wall if clock is None else clock), data))

    def _check_clocks(self) -> None:
        """One time base: the clock is taken once the graph shows one publisher of it.

        Two simulators publish the one ``/clock`` (two robots on a graph): their messages
        cannot be told apart (rclpy's message info names no publisher), so stamps from them
        would jump between two times. Clocks and messages are held until two graph checks in
        a row saw one clock publisher; with several, ``auto`` records in wall time and stops
        recording ``/clock`` (``sim`` goes on, warned).
        """
        if self._mode != 'sim':
            return
        publishers = self.get_publishers_info_by_topic(self.clock_topic)
        if len(publishers) > 1:
            names = ', '.join(sorted(f'{p.node_namespace.rstrip("/")}/{p.node_name}'
                                     for p in publishers))
            advice = (f'remap one robot\'s clock (-r {tp.CLOCK.name}:=/r1{tp.CLOCK.name} on its '
                      'simulator and on the recorder) to record its simulated time')
            if self._auto and not self._clock_confirmed:
                self.get_logger().warning(
                    f'{self.clock_topic} has {len(publishers)} publishers ({names}): their '
                    f'clocks cannot be told apart; stamping with wall time and not recording '
                    f'{self.clock_topic}; {advice}')
                self._mode = 'wall'
                self._drop_clock()
                self._release_held(None)
                self._write_out()
            elif not self._warned_clocks:
                self._warned_clocks = True
                self.get_logger().error(
                    f'{self.clock_topic} has {len(publishers)} publishers ({names}): sim-time '
                    f'stamps mix their clocks; {advice}')
            return
        if self._clock_confirmed or not publishers:
            return
        self._drain()
        if any(t == self.clock_topic or t is _CLOCK_ONLY for t, _, _ in self._held):
            self._clock_ticks += 1
            if self._clock_ticks >= 2:
                self._confirm_clock()

    def _drop_clock(self) -> None:
        """Stop subscribing to the clock (several publishers, stamped in wall time)."""
        sub = self._subs_by_topic.pop(self.clock_topic, None)
        if sub is not None:
            self._intake.destroy_subscription(sub)
            self._ignored.add(self.clock_topic)
        clock_only = getattr(self, '_clock_only', None)
        if clock_only is not None:
            self._intake.destroy_subscription(clock_only)
            self._clock_only = None

    def _confirm_clock(self) -> None:
        """Take the clock: stamp the held messages in order with the clock as it went."""
        self._clock_confirmed = True
        held, self._held = self._held, []
        clock = self.clock_topic
        first = next((clock_ns(d) for t, d, _ in held if t == clock or t is _CLOCK_ONLY), None)
        if first is None:
            self._held = held
            return
        for topic, data, _wall in held:
            if topic == clock or topic is _CLOCK_ONLY:
                self._sim_clock = clock_ns(data)
                if topic is _CLOCK_ONLY:
                    continue
            stamp = first if self._sim_clock is None else self._sim_clock
            self._out.append((topic, self._stamp(stamp), data))
        self._write_out()

    # --- messages -----------------------------------------------------------------------
    # Every message, subscribed or handed over in process, is queued with its wall time on
    # arrival and written with the next batch: stamped, held or written in arrival order.

    @property
    def recording_subscriptions(self) -> list[Subscription]:
        """The subscriptions that record (on the intake node, which no executor spins)."""
        return list(self._intake.subscriptions)

    def _poll(self) -> None:
        """Take every message waiting on the subscriptions, with its message info: queued in
        the order the middleware received them (their reception time), and their publication
        sequence numbers checked for gaps (messages lost before reception)."""
        if self._closed:
            return
        taken: list[tuple[int, str, bytes]] = []
        for topic, sub in self._subs_by_topic.items():
            sequence = self._sequences[topic]
            handle, msg_type = sub.handle, sub.msg_type
            with handle:
                while True:
                    item = handle.take_message(msg_type, True)
                    if item is None:
                        break
                    data, info = item
                    number = info.get('publication_sequence_number')
                    if number and number < 2**63:  # RMW's UINT64_MAX: not supported
                        sequence.numbered(number)
                    taken.append((info.get('received_timestamp') or time.time_ns(), topic,
                                  data))
        clock_only = getattr(self, '_clock_only', None)
        if clock_only is not None:
            with clock_only.handle:
                while (item := clock_only.handle.take_message(clock_only.msg_type,
                                                              True)) is not None:
                    taken.append((item[1].get('received_timestamp') or time.time_ns(),
                                  _CLOCK_ONLY, item[0]))
        if not taken:
            return
        if len({t for _, t, _ in taken}) > 1:
            taken.sort(key=lambda item: item[0])  # stable: a topic's own order is kept
        for wall, topic, data in taken:
            if topic is _CLOCK_ONLY:
                self._on_clock_only(data)
            else:
                self._on_message(topic, data, wall)
        self._drain()  # into the open chunk: a kill loses that chunk, not a queue besides

    def _on_message(self, topic: str, data: bytes, wall: int = 0) -> None:
        if self._closed:
            return
        self._received[topic] += 1
        topics = self._queued_topics
        topics.append(topic)
        self._queued_data.append(data)
        self._queued_wall.append(wall or time.time_ns())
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
            if (topic == clock or topic is _CLOCK_ONLY) and self._mode == 'sim':
                if self._clock_confirmed:
                    self._sim_clock = clock_ns(data)
                    if topic is _CLOCK_ONLY:
                        continue
                else:  # held with the messages until the clock is confirmed
                    if not self._held:
                        self._held_since = wall
                    self._held.append((topic, data, wall))
                    continue
            elif topic is _CLOCK_ONLY:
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
        if (self._held and self._mode == 'sim' and not self._clock_confirmed
                and len(self.get_publishers_info_by_topic(self.clock_topic)) <= 1):
            self._confirm_clock()  # the clocks held are the one publisher's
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
        lost = {topic: seq.total for topic, seq in self._sequences.items() if seq.total}
        uncounted = tuple(sorted(t for t, seq in self._sequences.items() if seq.uncounted))
        self._summary = RecordSummary(bag, dict(self._received), self.time_source, lost,
                                      uncounted)
        return self._summary

    def lost(self) -> dict[str, int]:
        """Messages lost before reception so far, per subscribed topic (see
        :attr:`RecordSummary.lost`)."""
        return {topic: seq.total for topic, seq in self._sequences.items()}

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
            self._intake.destroy_node()
            super().destroy_node()
