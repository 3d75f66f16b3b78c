"""Reliable raw subscriptions that a bad message cannot silence (README, "Known middleware
limits").

:class:`InputWatch` makes a node's reliable, raw subscriptions (the callback gets ``bytes``)
and watches each with a best-effort reader of the same topic on a node no executor spins (so it
costs no callback per message: its latest message is taken every ``grace / 2`` seconds). When
the watcher takes messages that the reliable reader does not deliver for ``grace`` seconds
(:class:`~dpf_control.core.nodes.input_health.StallWatch`: a 0-byte message held the reader),
the reliable subscription is destroyed and made anew, the watcher's latest message is handed to
the callback, and ``on_stall(topic)`` is called (the node warns on ``/diagnostics``).

Create it inside :meth:`ManagedNode.configured` (its timer and subscriptions are then destroyed
by ``cleanup``) and :meth:`destroy` it in ``release``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from dpf_control.core.nodes.input_health import STALL_GRACE, StallWatch
from dpf_control.ros.rosutil import guarded


class _Input:
    __slots__ = ('callback', 'msg_type', 'on_taken', 'qos', 'subscription', 'watch', 'watcher')

    def __init__(self, msg_type: Any, callback: Callable[[bytes], None], qos: QoSProfile,
                 grace: float) -> None:
        self.msg_type = msg_type
        self.callback = callback
        self.qos = qos
        self.watch = StallWatch(grace)
        self.subscription: Any = None
        self.watcher: Any = None
        self.on_taken: Callable[[int, float], None] | None = None


class InputWatch:
    """The watched inputs of ``node`` (a :class:`~dpf_control.ros.managed.ManagedNode`)."""

    def __init__(self, node: Any, on_stall: Callable[[str], None],
                 grace: float = STALL_GRACE) -> None:
        self._node = node
        self._on_stall = on_stall
        self._grace = grace
        self._inputs: dict[str, _Input] = {}
        self._watcher = Node(f'{node.get_name()}_input_watch', context=node.context,
                             namespace=node.get_namespace(), use_global_arguments=False,
                             enable_rosout=False, start_parameter_services=False)
        node.create_timer(grace / 2, guarded(node, self._check),
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

    def subscribe(self, msg_type: Any, topic: str, callback: Callable[[bytes], None],
                  qos: QoSProfile | int,
                  on_taken: Callable[[int, float], None] | None = None,
                  watch_depth: int = 1) -> Any:
        """A reliable raw subscription of ``topic`` (``callback(bytes)``), watched; the
        watcher keeps its last ``watch_depth`` messages and hands the publication sequence
        number of each it takes, with the wall time, to ``on_taken`` (if given)."""
        profile = qos if isinstance(qos, QoSProfile) else QoSProfile(depth=qos)
        entry = _Input(msg_type, callback, profile, self._grace)
        entry.on_taken = on_taken
        entry.subscription = self._subscribe(entry, topic)
        name = entry.subscription.topic_name   # resolved with the node's remappings
        self._inputs[name] = entry
        watcher_qos = QoSProfile(depth=watch_depth, reliability=ReliabilityPolicy.BEST_EFFORT,
                                 durability=profile.durability)
        entry.watcher = self._watcher.create_subscription(msg_type, name, _never, watcher_qos,
                                                          raw=True)
        return entry.subscription

    def _subscribe(self, entry: _Input, topic: str) -> Any:
        watch, callback = entry.watch, entry.callback

        def delivered(data: bytes) -> None:
            watch.delivered(data)
            callback(data)

        return self._node.create_subscription(entry.msg_type, topic, delivered, entry.qos,
                                              raw=True)

    def _check(self) -> None:
        now = time.monotonic()
        for topic, entry in self._inputs.items():
            sub = entry.watcher
            with sub.handle:
                while (item := sub.handle.take_message(sub.msg_type, True)) is not None:
                    entry.watch.watched(item[0], now)
                    number = item[1].get('publication_sequence_number')
                    if entry.on_taken is not None and number and number < 2**63:
                        entry.on_taken(number, now)   # (RMW's UINT64_MAX: not supported)
            latest = entry.watch.stalled(now)
            if latest is None:
                continue
            old = entry.subscription
            entry.subscription = self._subscribe(entry, topic)
            self._node.replace_configured(old, entry.subscription)
            self._node.destroy_subscription(old)
            self._on_stall(topic)
            entry.callback(latest)

    def stalls(self, topic: str) -> int:
        """Stalls of ``topic``'s reader found so far (its resolved name)."""
        return self._inputs[topic].watch.stalls

    def destroy(self) -> None:
        """Destroy the watchers (the node's subscriptions and timer go with ``cleanup``)."""
        self._inputs.clear()
        self._watcher.destroy_node()


def _never(msg: Any) -> None:  # pragma: no cover - the watcher node is never spun
    raise AssertionError('the input watcher is never spun')
