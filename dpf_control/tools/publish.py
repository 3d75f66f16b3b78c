"""Publish one message for people at a shell: wait for a subscriber, send, optionally stay up."""

from __future__ import annotations

import time
from typing import Any

from dpf_control.rosutil import SPIN_STEP, make_executor, spin_until


def publish_once(
    node_name: str,
    msg_type: type,
    topic: str,
    msg: Any,
    qos: Any,
    *,
    once: bool,
    timeout: float,
    args: list[str] | None = None,
) -> int:
    """Publish ``msg`` on ``topic`` and wait up to ``timeout`` s for a subscriber.

    With ``once`` it returns after a subscriber matched and had ``0.5 s`` to receive the
    message (0) or after the timeout without one (1: a latched message is then lost with us).
    Without ``once`` it stays up until Ctrl-C so a latched (transient-local) message stays
    available to late subscribers.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException

    rclpy.init(args=args)
    node = rclpy.create_node(node_name)
    try:
        executor = make_executor()
        executor.add_node(node)
        pub = node.create_publisher(msg_type, topic, qos)
        matched = spin_until(executor, lambda: pub.get_subscription_count() > 0, timeout)
        pub.publish(msg)
        if not matched:
            print(f'no subscriber on {topic} within {timeout:g} s; sent anyway')
        deadline = time.monotonic() + 0.5
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=SPIN_STEP)
        if once:
            return 0 if matched else 1
        print('staying up to keep it available (Ctrl-C to stop)')
        while rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_STEP)
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
