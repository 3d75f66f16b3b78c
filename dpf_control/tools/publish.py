"""Publish one message for people at a shell: wait for a subscriber, send, optionally stay up.

Shared by ``dpf_path`` and ``dpf_speed``: the topic-name check of their ``--topic`` option
(:func:`topic_name`), the frame check of ``--frame`` and the publishing itself.
"""

from __future__ import annotations

import argparse
import math
import time
from typing import Any

from dpf_control.ros.rosutil import SPIN_STEP, StopSignals, make_executor, spin_until
from dpf_control.tools.cli import ToolError

MAX_TIMEOUT = 3600.0


def topic_name(text: str) -> str:
    """An argparse ``type``: a valid ROS topic name (as rcl expands it for the node)."""
    from rclpy.expand_topic_name import expand_topic_name
    from rclpy.validate_full_topic_name import validate_full_topic_name

    try:
        validate_full_topic_name(expand_topic_name(text, 'node', '/'))
    except Exception as err:  # rclpy raises InvalidTopicNameException or ValueError
        reason = str(err).splitlines()[0].split(', at ')[0]
        raise argparse.ArgumentTypeError(f'{text!r} is not a valid topic name: '
                                         f'{reason.removeprefix("Invalid topic name: ")}'
                                         ) from None
    return text


def frame_id(text: str) -> str:
    """An argparse ``type``: a frame id (not empty, no whitespace, no leading ``/``)."""
    if not text or any(c.isspace() for c in text) or text.startswith('/'):
        raise argparse.ArgumentTypeError(f'{text!r} is not a frame id (not empty, no spaces, '
                                         'no leading /)')
    return text


def timeout_seconds(text: str) -> float:
    """An argparse ``type``: seconds in ``[0, 3600]``."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number') from None
    if not (math.isfinite(value) and 0.0 <= value <= MAX_TIMEOUT):
        raise argparse.ArgumentTypeError(f'must be in [0, {MAX_TIMEOUT:g}] s, got {text}')
    return value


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
    what: str = 'the message',
    banner: str = '',
) -> int:
    """Publish ``msg`` on ``topic`` and wait up to ``timeout`` s for a subscriber.

    ``args`` are ROS arguments (``--ros-args ...``) for ``rclpy.init``. With ``once`` it
    returns 0 after a subscriber matched and had ``0.5 s`` to receive the message, and raises
    :class:`ToolError` after the timeout without one (a latched message is then lost with us).
    Without ``once`` it stays up until Ctrl-C (or SIGTERM) so a latched (transient-local)
    message stays available to late subscribers, and returns 0. Ctrl-C or SIGTERM end the
    spinning after the callback in progress (:class:`~dpf_control.ros.rosutil.StopSignals`:
    rclpy's own handler would shut the context down under the executor) and return 0, from
    the moment ``banner`` (what is published) is printed.
    """
    node = None
    with StopSignals() as stop:      # from before rclpy.init: a signal there is a stop too
        if banner:
            print(banner, flush=True)
        import rclpy
        from rclpy.executors import ExternalShutdownException
        from rclpy.signals import SignalHandlerOptions

        rclpy.init(args=list(args or []), signal_handler_options=SignalHandlerOptions.NO)
        try:
            if stop.requested:
                return 0
            node = rclpy.create_node(node_name)
            executor = make_executor()
            executor.add_node(node)
            pub = node.create_publisher(msg_type, topic, qos)
            matched = spin_until(executor, lambda: stop.requested
                                 or pub.get_subscription_count() > 0, timeout)
            if stop.requested:
                return 0
            pub.publish(msg)
            deadline = time.monotonic() + 0.5
            while time.monotonic() < deadline and not stop.requested:
                executor.spin_once(timeout_sec=SPIN_STEP)
            if once:
                if not matched:
                    raise ToolError(f'no subscriber on {pub.topic_name} within {timeout:g} s; '
                                    f'{what} was sent but nobody received it')
                return 0
            if not matched:
                print(f'no subscriber on {pub.topic_name} within {timeout:g} s; sent anyway')
            print('staying up to keep it available (Ctrl-C to stop)', flush=True)
            while not stop.requested and rclpy.ok():
                executor.spin_once(timeout_sec=SPIN_STEP)
            return 0
        except (KeyboardInterrupt, ExternalShutdownException):
            return 0
        finally:
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
