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
"""

from __future__ import annotations

import itertools
import os
import statistics
import time
from collections import deque
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from dpf_control import topics as tp
from dpf_control.bag import BagInfo, bag_info, read_messages

DEFAULT_DEPTH = 100
"""History depth of the player's volatile publishers."""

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
        bag: The bag directory.
        rate: Playback speed factor (2 plays twice as fast).
        loop: Start over after the last message until :meth:`stop`.
        topics: Only these topics (default all).
        start_offset: Skip the first seconds of the bag (from its first message).
        clock_hz: Publish ``/clock`` at this wall rate; ``None`` republishes the recorded one.
        start_paused: Wait for ``~/resume`` (or :meth:`resume`) before the first message.
        node_name: Name of the node.
        **node_kwargs: Passed to :class:`rclpy.node.Node` (e.g. ``context``).

    Raises:
        BagError: The bag is not readable.
        ValueError: A bad rate, offset or clock rate.
    """

    def __init__(
        self,
        bag: str | os.PathLike[str],
        *,
        rate: float = 1.0,
        loop: bool = False,
        topics: Sequence[str] | None = None,
        start_offset: float = 0.0,
        clock_hz: float | None = None,
        start_paused: bool = False,
        node_name: str = 'dpf_player',
        **node_kwargs: Any,
    ) -> None:
        if not rate > 0.0:
            raise ValueError(f'rate must be > 0, got {rate}')
        if start_offset < 0.0:
            raise ValueError(f'start_offset must be >= 0, got {start_offset}')
        if clock_hz is not None and not clock_hz > 0.0:
            raise ValueError(f'clock rate must be > 0 Hz, got {clock_hz}')
        info = bag_info(bag)
        super().__init__(node_name, **node_kwargs)
        self.bag: Path = Path(bag)
        self.info: BagInfo = info
        self.rate = rate
        self.loop = loop
        self.clock_hz = clock_hz
        self.start_ns = info.start_ns + round(start_offset * 1e9)
        wanted = set(info.topics) if topics is None else set(topics)
        if clock_hz is not None:
            wanted.discard(tp.CLOCK.name)
        self._publishers_by_topic: dict[str, Publisher] = {}
        for name in sorted(wanted & set(info.topics)):
            self._make_publisher(name)
        for name in sorted(wanted - set(info.topics)):
            self.get_logger().warning(f'{name} is not in {self.bag}')
        self._clock_pub: Publisher | None = None
        if clock_hz is not None:
            self._clock_pub = self.create_publisher(
                tp.message_class(tp.CLOCK.msgtype), tp.CLOCK.name, 10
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
        self.create_service(Trigger, '~/pause', self._srv(self.pause, 'paused'))
        self.create_service(Trigger, '~/resume', self._srv(self.resume, 'resumed'))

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
        """Make :meth:`play` return after the current message."""
        self._stopped = True

    # --- playback -------------------------------------------------------------------------

    def play(self, executor: Executor) -> PlayStats:
        """Play the bag (loops until :meth:`stop` with ``loop``); spins ``executor`` meanwhile.

        The player must be added to ``executor`` for its services to work.
        """
        started = time.monotonic()
        self._stopped = False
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
        from dpf_control.rosutil import spin_until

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
            if request == 'pause' and not self._paused:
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
            self._publish_clock(self.bag_time(now))
            period = round(1e9 / self.clock_hz)
            self._next_clock += period
            if self._next_clock <= now:
                self._next_clock = now + period
        return self._next_clock

    def _publish_clock(self, t: int) -> None:
        assert self._clock_pub is not None
        msg = tp.message_class(tp.CLOCK.msgtype)()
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
                # spin_once overshoots by ~0.3 ms: leave the last millisecond to sleep()
                timeout = wait - _SLEEP_BELOW_NS // 2 if due is not None else wait
                executor.spin_once(timeout_sec=min(timeout, _SPIN_STEP_NS) / 1e9)
                self._last_spin = time.monotonic_ns()

    def _play_pass(self, executor: Executor) -> bool:
        """One pass over the bag; True if it reached the end."""
        publishers = self._publishers_by_topic
        if not publishers:
            return True
        messages = read_messages(self.bag, publishers.keys(), start=self.start_ns)
        first = next(messages, None)  # opening the bag takes tens of ms: before the anchors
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

    # --- setup helpers --------------------------------------------------------------------

    def _make_publisher(self, name: str) -> None:
        topic = self.info.topics[name]
        try:
            msg_class = tp.message_class(topic.msgtype)
        except (ImportError, ValueError) as err:
            self.get_logger().warning(f'not playing {name}: {err}')
            return
        spec = tp.topic_spec(name)
        latched = topic.latched if topic.qos else spec is not None and spec.latched
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=1 if latched else DEFAULT_DEPTH,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        )
        self._publishers_by_topic[name] = self.create_publisher(msg_class, name, qos)

    def _srv(self, action: Callable[[], None], word: str) -> Callable[[Any, Any], Any]:
        def handle(_request: Any, response: Any) -> Any:
            action()
            response.success = True
            response.message = word
            return response

        return handle
