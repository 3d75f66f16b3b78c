"""The player node: republishes a bag's serialized messages with their recorded timing.

:class:`Player` publishes each message's recorded CDR bytes untouched
(``Publisher.publish(bytes)``), so subscribers receive exactly what was recorded. Topics keep
their durability: a topic recorded transient-local (``/path``) is republished transient-local
with depth 1 (a late subscriber gets the latest message), the others volatile, all reliable.

Timing follows a wall-clock schedule on the monotonic clock: the message stamped ``t`` is due
at ``anchor_wall + (t - anchor_bag) / rate``, where the anchors are set at the start, on every
resume and every loop. Waiting spins the executor (other nodes and the ``~/pause`` /
``~/resume`` services stay live) and sleeps the last millisecond; the lateness of every publish
is measured and reported in :class:`PlayStats`.

``clock_hz`` publishes ``/clock`` with the bag time, ``anchor_bag + (now - anchor_wall) *
rate`` (frozen while paused), at that rate in wall time, and suppresses the recorded ``/clock``.

Several bags (and the files of a split bag, and compressed chunks) are played as one: their
messages merged in time order (equal stamps in the order the bags are given). Topics are chosen
by name (``topics``), ``regex`` and ``exclude`` (``re.search``), and published under
``remap`` names. ``playback_duration`` stops after that much bag time from the start offset;
``delay`` waits that many wall seconds (spinning; :meth:`~Player.stop` ends it) before the first
message. A start offset past the bag's end is refused (nothing would play).

Run-time control (``rosbag2_interfaces`` is not available as a wheel, so std_srvs types and a
parameter):

=========================  ==========================  ====================================
``~/pause``                ``std_srvs/srv/Trigger``    bag time (and ``/clock``) freezes
``~/resume``               ``std_srvs/srv/Trigger``    continues from where it paused
``~/toggle_paused``        ``std_srvs/srv/Trigger``    pause if playing, resume if paused
``~/play_next``            ``std_srvs/srv/Trigger``    while paused: publish the next message
                                                       at once (bag time moves to its stamp);
                                                       fails when not paused
``~/is_paused``            ``std_srvs/srv/Trigger``    ``success`` is whether it is paused
parameter ``rate``         ``double`` > 0              the playback rate, changed while
                                                       playing (``ros2 param set``)
=========================  ==========================  ====================================
"""

from __future__ import annotations

import heapq
import itertools
import math
import os
import re
import statistics
import time
from collections import deque
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.publisher import Publisher
from std_srvs.srv import Trigger

from dpf_control.bags import topics as tp
from dpf_control.bags.errors import BagError
from dpf_control.bags.reader import BagInfo, BagMessage, BagTopic, bag_info, read_messages
from dpf_control.ros.qos import profile
from dpf_control.ros.rosutil import message_class

DEFAULT_DEPTH = 100
"""History depth of the player's volatile publishers."""

MAX_RATE = 1e6
"""The highest playback rate accepted."""

_SPIN_STEP_NS = 50_000_000
_SLEEP_BELOW_NS = 2_000_000
_MAX_BUSY_NS = 20_000_000


class PlayStats(NamedTuple):
    """The outcome of :meth:`Player.play`."""

    published: dict[str, int]
    """Messages published per topic (over all loops)."""
    loops: int
    """Passes over the bag completed."""
    lateness: tuple[float, ...]
    """Publish time minus due time of every message (s); negative never, 0 is exact."""
    wall_duration: float
    """Wall seconds from the start of play to its end (pauses included)."""

    @property
    def message_count(self) -> int:
        """Messages published in total."""
        return sum(self.published.values())

    def lateness_quantile(self, q: float) -> float:
        """Quantile ``q`` in [0, 1] of the lateness (s); 0 when nothing was published."""
        if not self.lateness:
            return 0.0
        ordered = sorted(self.lateness)
        return ordered[min(len(ordered) - 1, int(q * len(ordered)))]

    @property
    def lateness_median(self) -> float:
        """Median lateness (s)."""
        return statistics.median(self.lateness) if self.lateness else 0.0


class Player(Node):
    """Plays a bag; :meth:`play` runs it on an executor that also serves other nodes.

    Args:
        bag: The bag directory, or several (merged in time order).
        rate: Playback speed factor (2 plays twice as fast); also the parameter ``rate``.
        loop: Start over after the last message until :meth:`stop`.
        topics: Only these topics (default all, or none when ``regex`` is given).
        start_offset: Skip the first seconds of the bag (from its first message).
        clock_hz: Publish ``/clock`` at this wall rate; ``None`` republishes the recorded one.
        start_paused: Wait for ``~/resume`` (or :meth:`resume`) before the first message.
        regex: Also play topics whose name matches (``re.search``).
        exclude: Do not play topics whose name matches.
        remap: Publish topic ``FROM`` as ``TO`` for each item.
        playback_duration: Play at most this many seconds of bag time (``None``: to the end).
        delay: Wall seconds to wait (spinning) before the first message of each pass.
        node_name: Name of the node.
        **node_kwargs: Passed to :class:`rclpy.node.Node` (e.g. ``context``).

    Raises:
        BagError: A bag is not readable, or two bags hold a topic with different types.
        ValueError: A bad rate, offset (also one past the end), clock rate, duration, delay or
            regex.
    """

    def __init__(
        self,
        bag: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
        *,
        rate: float = 1.0,
        loop: bool = False,
        topics: Sequence[str] | None = None,
        start_offset: float = 0.0,
        clock_hz: float | None = None,
        start_paused: bool = False,
        regex: str | None = None,
        exclude: str | None = None,
        remap: Mapping[str, str] | None = None,
        playback_duration: float | None = None,
        delay: float = 0.0,
        node_name: str = 'dpf_player',
        **node_kwargs: Any,
    ) -> None:
        if not 0.0 < rate <= MAX_RATE:
            raise ValueError(f'rate must be in (0, {MAX_RATE:g}], got {rate}')
        if not (start_offset >= 0.0 and math.isfinite(start_offset)):
            raise ValueError(f'start_offset must be >= 0, got {start_offset}')
        if clock_hz is not None and not (clock_hz > 0.0 and math.isfinite(clock_hz)):
            raise ValueError(f'clock rate must be > 0 Hz, got {clock_hz}')
        if playback_duration is not None and not (
                playback_duration >= 0.0 and math.isfinite(playback_duration)):
            raise ValueError(f'playback_duration must be >= 0, got {playback_duration}')
        if not (delay >= 0.0 and math.isfinite(delay)):
            raise ValueError(f'delay must be >= 0, got {delay}')
        try:
            pattern = re.compile(regex) if regex else None
            excluded = re.compile(exclude) if exclude else None
        except re.error as err:
            raise ValueError(f'bad topic regex: {err}') from err
        bags = ([Path(bag)] if isinstance(bag, (str, os.PathLike))
                else [Path(b) for b in bag])
        if not bags:
            raise ValueError('no bag to play')
        info = _merged_info(bags)
        if info.message_count and round(start_offset * 1e9) > info.duration_ns:
            raise ValueError(f'start offset {start_offset:g} s is past the end of the bag '
                             f'(it lasts {info.duration_ns / 1e9:.3f} s): nothing to play')
        super().__init__(node_name, **node_kwargs)
        self.bags: tuple[Path, ...] = tuple(bags)
        self.bag: Path = bags[0]
        self.info: BagInfo = info
        self.rate = rate
        self.loop = loop
        self.clock_hz = clock_hz
        self.delay = delay
        self.remap: dict[str, str] = dict(remap or {})
        self.start_ns = info.start_ns + round(start_offset * 1e9)
        self.stop_ns = (None if playback_duration is None
                        else self.start_ns + round(playback_duration * 1e9))
        wanted = set() if topics is None and pattern is not None else (
            set(info.topics) if topics is None else set(topics))
        if pattern is not None:
            wanted |= {name for name in info.topics if pattern.search(name)}
        if excluded is not None:
            wanted = {name for name in wanted if not excluded.search(name)}
        if clock_hz is not None:
            wanted.discard(tp.CLOCK.name)
        self._publishers_by_topic: dict[str, Publisher] = {}
        for name in sorted(wanted & set(info.topics)):
            self._make_publisher(name)
        for name in sorted(wanted - set(info.topics)):
            self.get_logger().warning(f'{name} is not in {", ".join(map(str, bags))}')
        for name in sorted(set(self.remap) - set(self._publishers_by_topic)):
            self.get_logger().warning(f'--remap {name}: not a played topic')
        self._clock_pub: Publisher | None = None
        if clock_hz is not None:
            self._clock_pub = self.create_publisher(
                message_class(tp.CLOCK.msgtype), tp.CLOCK.name, 10
            )
        self._requests: deque[str] = deque()
        self._paused = start_paused
        self._pause_bag = self.start_ns
        self._anchor_wall = 0
        self._anchor_bag = self.start_ns
        self._next_clock = 0
        self._stopped = False
        self._published = dict.fromkeys(self._publishers_by_topic, 0)
        self._lateness: list[float] = []
        self._last_spin = 0
        self._steps = 0
        self.create_service(Trigger, '~/pause', self._srv(self.pause, 'paused'))
        self.create_service(Trigger, '~/resume', self._srv(self.resume, 'resumed'))
        self.create_service(Trigger, '~/toggle_paused',
                            self._srv(self.toggle_pause, 'toggled'))
        self.create_service(Trigger, '~/play_next', self._on_play_next)
        self.create_service(Trigger, '~/is_paused', self._on_is_paused)
        self.declare_parameter('rate', rate, ParameterDescriptor(
            description='playback rate (> 0), applied at once',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=MAX_RATE)]))
        self.add_on_set_parameters_callback(self._on_parameters)

    # --- control (any thread; applied by the play loop) -----------------------------------

    @property
    def topics(self) -> list[str]:
        """The topics this player republishes."""
        return sorted(self._publishers_by_topic)

    @property
    def paused(self) -> bool:
        """Whether playback is paused (requests not yet applied are not reflected)."""
        return self._paused

    def pause(self) -> None:
        """Request a pause: bag time (and ``/clock``) freezes."""
        self._requests.append('pause')

    def resume(self) -> None:
        """Request resuming (or starting a player created with ``start_paused``)."""
        self._requests.append('resume')

    def toggle_pause(self) -> None:
        """Request pausing if running, resuming if paused."""
        self._requests.append('toggle')

    def stop(self) -> None:
        """Make :meth:`play` return after the current message (at once if it has not started:
        a Ctrl-C just before playing is not forgotten)."""
        self._stopped = True

    def play_next(self) -> bool:
        """While paused, request publishing the next message at once; False if not paused."""
        if not self._paused:
            return False
        self._requests.append('next')
        return True

    def set_rate(self, rate: float) -> None:
        """Request a new playback rate (> 0), applied from the current bag time on."""
        if not 0.0 < rate <= MAX_RATE:
            raise ValueError(f'rate must be in (0, {MAX_RATE:g}], got {rate}')
        self._requests.append(f'rate {rate!r}')

    def _on_parameters(self, params: list[Any]) -> SetParametersResult:
        for param in params:
            if param.name == 'rate':
                try:
                    self.set_rate(float(param.value))
                except (TypeError, ValueError) as err:
                    return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _on_play_next(self, _request: Any, response: Any) -> Any:
        response.success = self.play_next()
        response.message = 'next message' if response.success else 'not paused'
        return response

    def _on_is_paused(self, _request: Any, response: Any) -> Any:
        response.success = self._paused
        response.message = 'paused' if self._paused else 'playing'
        return response

    # --- playback -------------------------------------------------------------------------

    def play(self, executor: Executor) -> PlayStats:
        """Play the bag (loops until :meth:`stop` with ``loop``); spins ``executor`` meanwhile.

        The player must be added to ``executor`` for its services to work.
        """
        started = time.monotonic()
        loops = 0
        while not self._stopped:
            before = sum(self._published.values())
            if self._play_pass(executor):
                loops += 1
            if not self.loop:
                break
            if sum(self._published.values()) == before:
                self.get_logger().warning('nothing to play: not looping')
                break
        return PlayStats(
            dict(self._published), loops, tuple(self._lateness), time.monotonic() - started
        )

    def wait_for_subscribers(
        self, executor: Executor, timeout: float, topics: Sequence[str] | None = None
    ) -> bool:
        """Spin until every publisher (of ``topics``, default all) has a subscriber."""
        from dpf_control.ros.rosutil import spin_until

        pubs = [self._publishers_by_topic[t] for t in (topics or self._publishers_by_topic)]
        return spin_until(executor, lambda: all(p.get_subscription_count() for p in pubs), timeout)

    def bag_time(self, now_ns: int | None = None) -> int:
        """The bag time (ns) at monotonic time ``now_ns`` (default now)."""
        if self._paused:
            return self._pause_bag
        now = time.monotonic_ns() if now_ns is None else now_ns
        return self._anchor_bag + round((now - self._anchor_wall) * self.rate)

    def _reset_anchors(self) -> None:
        self._anchor_wall = time.monotonic_ns()
        self._anchor_bag = self.start_ns
        self._pause_bag = self.start_ns
        self._next_clock = self._anchor_wall

    def _apply_requests(self) -> None:
        while self._requests:
            request = self._requests.popleft()
            if request == 'toggle':
                request = 'resume' if self._paused else 'pause'
            now = time.monotonic_ns()
            if request == 'next':
                if self._paused:
                    self._steps += 1
            elif request.startswith('rate '):
                rate = float(request.split()[1])
                if not self._paused:
                    self._anchor_bag = self.bag_time(now)
                    self._anchor_wall = now
                self.rate = rate
                self.get_logger().info(f'rate {rate:g}')
            elif request == 'pause' and not self._paused:
                self._pause_bag = self.bag_time(now)
                self._paused = True
                self.get_logger().info('paused')
            elif request == 'resume' and self._paused:
                self._anchor_bag = self._pause_bag
                self._anchor_wall = now
                self._paused = False
                self.get_logger().info('resumed')

    def _tick_clock(self, now: int) -> int | None:
        """Publish ``/clock`` if due; the next tick time (None without a clock)."""
        if self._clock_pub is None or self.clock_hz is None:
            return None
        if now >= self._next_clock:
            # never past the played part: a late last wait under load would run the clock on
            end = self.info.end_ns if self.stop_ns is None else min(self.stop_ns,
                                                                    self.info.end_ns)
            self._publish_clock(min(self.bag_time(now), end))
            period = round(1e9 / self.clock_hz)
            self._next_clock += period
            if self._next_clock <= now:
                self._next_clock = now + period
        return self._next_clock

    def _publish_clock(self, t: int) -> None:
        assert self._clock_pub is not None
        msg = message_class(tp.CLOCK.msgtype)()
        msg.clock.sec, msg.clock.nanosec = divmod(t, 1_000_000_000)
        self._clock_pub.publish(msg)

    def _wait_until_due(self, executor: Executor, stamp: int) -> int | None:
        """Spin or sleep until ``stamp`` is due; the due monotonic time, None if stopped."""
        while True:
            self._apply_requests()
            if self._stopped:
                return None
            now = time.monotonic_ns()
            next_clock = self._tick_clock(now)
            if self._paused and self._steps:
                self._steps -= 1
                self._pause_bag = max(self._pause_bag, stamp)
                return now
            if self._paused:
                wait = _SPIN_STEP_NS
                due = None
            else:
                due = self._anchor_wall + round((stamp - self._anchor_bag) / self.rate)
                wait = due - now
                if wait <= 0:
                    if now - self._last_spin >= _MAX_BUSY_NS:
                        executor.spin_once(timeout_sec=0.0)
                        self._last_spin = now
                    return due
            if next_clock is not None:
                wait = min(wait, max(0, next_clock - now))
            if due is not None and wait < _SLEEP_BELOW_NS:
                time.sleep(wait / 1e9)
            else:
                # spin_once overshoots its timeout: leave the last millisecond to sleep()
                timeout = wait - _SLEEP_BELOW_NS // 2 if due is not None else wait
                executor.spin_once(timeout_sec=min(timeout, _SPIN_STEP_NS) / 1e9)
                self._last_spin = time.monotonic_ns()

    def _messages(self) -> Iterator[BagMessage]:
        """The played topics' messages of every bag from the start, merged in time order."""
        topics = self._publishers_by_topic.keys()
        streams = [read_messages(bag, topics, start=self.start_ns,
                                 stop=None if self.stop_ns is None else self.stop_ns + 1)
                   for bag in self.bags]
        if len(streams) == 1:
            return streams[0]
        return heapq.merge(*streams, key=lambda m: m.timestamp)

    def _play_pass(self, executor: Executor) -> bool:
        """One pass over the bag; True if it reached the end."""
        publishers = self._publishers_by_topic
        if not publishers:
            return True
        messages = self._messages()
        first = next(messages, None)  # opening the bag takes tens of ms: before the anchors
        if self.delay and not self._wait_delay(executor):
            return False
        self._reset_anchors()
        self._last_spin = time.monotonic_ns()
        if first is None:
            return True
        for topic, _msgtype, stamp, data in itertools.chain((first,), messages):
            due = self._wait_until_due(executor, stamp)
            if due is None:
                return False
            self._lateness.append((time.monotonic_ns() - due) / 1e9)
            publishers[topic].publish(data)
            self._published[topic] += 1
        return True

    def _wait_delay(self, executor: Executor) -> bool:
        """Spin for ``delay`` wall seconds; False if stopped meanwhile (a Ctrl-C)."""
        end = time.monotonic_ns() + round(self.delay * 1e9)
        while not self._stopped:
            left = end - time.monotonic_ns()
            if left <= 0:
                return True
            executor.spin_once(timeout_sec=min(left, _SPIN_STEP_NS) / 1e9)
        return False

    # --- setup helpers --------------------------------------------------------------------

    def _make_publisher(self, name: str) -> None:
        topic = self.info.topics[name]
        out_name = self.remap.get(name, name)
        try:
            msg_class = message_class(topic.msgtype)
        except (ImportError, ValueError) as err:
            self.get_logger().warning(f'not playing {name}: {err}')
            return
        spec = tp.topic_spec(name)
        latched = topic.latched if topic.qos else spec is not None and spec.latched
        qos = profile(1 if latched else DEFAULT_DEPTH, latched=latched)
        self._publishers_by_topic[name] = self.create_publisher(msg_class, out_name, qos)

    def _srv(self, action: Callable[[], object], word: str) -> Callable[[Any, Any], Any]:
        def handle(_request: Any, response: Any) -> Any:
            action()
            response.success = True
            response.message = word
            return response

        return handle


def _merged_info(bags: Sequence[Path]) -> BagInfo:
    """One :class:`BagInfo` for several bags: every topic, the earliest start, latest end.

    Raises:
        BagError: A bag is unreadable, or a topic has different types in two bags.
    """
    infos = [bag_info(bag) for bag in bags]
    if len(infos) == 1:
        return infos[0]
    topics: dict[str, BagTopic] = {}
    for info in infos:
        for name, topic in info.topics.items():
            old = topics.get(name)
            if old is None:
                topics[name] = topic
                continue
            if old.msgtype != topic.msgtype:
                raise BagError(f'{name} is {old.msgtype} in one bag and {topic.msgtype} in '
                               f'{info.path}')
            topics[name] = old._replace(message_count=old.message_count + topic.message_count)
    counted = [i for i in infos if i.message_count]
    start = min((i.start_ns for i in counted), default=0)
    end = max((i.end_ns for i in counted), default=0)
    return BagInfo(infos[0].path, start, end, sum(i.message_count for i in infos), topics)
