"""Small rclpy helpers shared by the nodes, the tools and the tests.

Executors in the PyPI Jazzy wheels (see the README, "ROS notes"): ``MultiThreadedExecutor``
can freeze and is never used; ``EventsExecutor`` is fast but must always be spun with a
timeout; ``SingleThreadedExecutor`` is the fallback.

:func:`guarded` wraps a node's callbacks so that an exception is logged (throttled) instead of
ending the executor's spin, and so the node: no input may kill a node.

A :data:`Tap` lets a node in the same process as a recorder hand it every message it
publishes, already serialised, without a trip through DDS (see
:meth:`dpf_control.ros.recorder.RecorderNode.record`): the nodes take ``tap=`` and wrap their
publishers with :func:`tapped`.
"""

from __future__ import annotations

import importlib
import math
import os
import sys
import time
from collections.abc import Callable
from typing import Any

import rclpy
from rclpy.client import Client
from rclpy.context import Context
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.serialization import serialize_message

SPIN_STEP = 0.05
"""Timeout of one ``spin_once`` (s): keeps the EventsExecutor from busy-waiting."""
GUARD_LOG_PERIOD = 1.0
"""Wall seconds between two error logs of the same guarded callback."""


Tap = Callable[[str, bytes], None]
"""Receives each message a node publishes: the resolved topic name and the CDR bytes."""


class TappedPublisher:
    """A publisher that also hands every message, serialised, to a :data:`Tap`.

    Typed messages are serialised once, and those bytes are published and tapped.
    """

    __slots__ = ('_publish', '_tap', 'topic_name')

    def __init__(self, publisher: Publisher, tap: Tap) -> None:
        self.topic_name: str = publisher.topic_name
        self._publish = publisher.publish
        self._tap = tap

    def publish(self, msg: Any) -> None:
        """Publish ``msg`` (bytes or a message), then pass its bytes to the tap."""
        data = msg if isinstance(msg, bytes) else serialize_message(msg)
        self._publish(data)
        self._tap(self.topic_name, data)


def guarded(node: Any, callback: Callable[..., Any],
            fallback: Callable[..., Any] | None = None,
            log_period: float = GUARD_LOG_PERIOD) -> Callable[..., Any]:
    """``callback`` such that an exception in it never escapes into the executor.

    The exception is logged as an error on ``node``'s logger (at most once per ``log_period``
    wall seconds per callback, with the count of those not logged), then ``fallback`` is
    called with the same arguments and its result returned (``None`` without one). Use the
    fallback for what must still happen: zero torque for a controller, a failed response for
    a service. An exception in the fallback is logged the same way.
    """
    name = getattr(callback, '__name__', repr(callback))
    state = {'last': -math.inf, 'missed': 0}

    def log(err: BaseException, where: str) -> None:
        now = time.monotonic()
        if now - state['last'] < log_period:
            state['missed'] += 1
            return
        missed = f' ({state["missed"]} more since the last report)' if state['missed'] else ''
        state['last'], state['missed'] = now, 0
        node.get_logger().error(f'{where} {name} failed: {type(err).__name__}: {err}; '
                                f'ignored{missed}')

    def run(*args: Any) -> Any:
        try:
            return callback(*args)
        except Exception as err:  # the point: nothing escapes into the executor
            log(err, 'callback')
        if fallback is None:
            return None
        try:
            return fallback(*args)
        except Exception as err:
            log(err, 'fallback of')
            return None

    run.__name__ = name
    run.__doc__ = callback.__doc__
    return run


def diagnostic_array(node: Any, what: str, level: int, message: str,
                     values: dict[str, str]) -> Any:
    """A ``DiagnosticArray`` with one status named ``<node's fully qualified name>: <what>``
    (``hardware_id`` the node's name), stamped with the node's clock."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    name = node.get_fully_qualified_name()
    status = DiagnosticStatus(name=f'{name}: {what}', hardware_id=name, level=bytes([level]),
                              message=message)
    status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
    arr = DiagnosticArray(status=[status])
    arr.header.stamp = node.get_clock().now().to_msg()
    return arr


def refuse_parameters(params: list[Any]) -> Any:
    """A parameter change refused because its check failed (the fallback of a guarded
    ``add_on_set_parameters_callback``)."""
    from rcl_interfaces.msg import SetParametersResult

    return SetParametersResult(successful=False,
                               reason='refused: checking the new values failed (see the log)')


def tapped(publisher: Publisher, tap: Tap | None) -> Publisher | TappedPublisher:
    """``publisher`` itself without a tap (no cost), else a :class:`TappedPublisher`."""
    return publisher if tap is None else TappedPublisher(publisher, tap)


def make_executor(context: Context | None = None, kind: str | None = None) -> Executor:
    """An executor on ``context``: ``events`` (default) or ``single``.

    ``DPF_EXECUTOR=single`` in the environment selects the SingleThreadedExecutor.
    """
    kind = kind or os.environ.get('DPF_EXECUTOR', 'events')
    if kind == 'events':
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:  # pragma: no cover - other rclpy builds
            return SingleThreadedExecutor(context=context)
        # EventsExecutor enables faulthandler on sys.stderr, which fails when stderr has been
        # replaced by an object without a file descriptor (pytest's capture, notebooks)
        stderr = sys.stderr
        try:
            sys.stderr = sys.__stderr__
            return EventsExecutor(context=context)
        finally:
            sys.stderr = stderr
    if kind == 'single':
        return SingleThreadedExecutor(context=context)
    raise ValueError(f"unknown executor kind {kind!r}: use 'events' or 'single'")


def spin_until(
    executor: Executor,
    predicate: Callable[[], bool],
    timeout: float,
    step: float = SPIN_STEP,
) -> bool:
    """Spin until ``predicate()`` holds or ``timeout`` wall seconds pass; returns the predicate."""
    deadline = time.monotonic() + timeout
    while not predicate():
        remaining = deadline - time.monotonic()
        if remaining <= 0.0:
            return predicate()
        executor.spin_once(timeout_sec=min(step, remaining))
    return True


def spin_for(executor: Executor, duration: float, step: float = SPIN_STEP) -> None:
    """Spin for ``duration`` wall seconds."""
    spin_until(executor, lambda: False, duration, step)


def run_node(node_factory: Callable[..., Node], args: list[str] | None = None) -> int:
    """Standard ``main``: init, create the node, spin with timeouts, clean shutdown.

    Ctrl-C and an external shutdown end it quietly with exit code 0.
    """
    from rclpy.executors import ExternalShutdownException

    rclpy.init(args=args)
    node = None
    try:
        node = node_factory()
        executor = make_executor()
        executor.add_node(node)
        while rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_STEP)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def call_service(executor: Executor, client: Client, request: object, timeout: float = 5.0,
                 attempt: float = 1.0) -> object | None:
    """Call a service and wait for the response; ``None`` after ``timeout`` wall seconds.

    A request sent right after discovery can go unanswered (the response's route is not
    matched yet although ``service_is_ready()`` holds), so the request is re-sent after
    ``attempt`` seconds without a response. Use it for idempotent services (Trigger resets).
    """
    deadline = time.monotonic() + timeout
    while True:
        future = client.call_async(request)
        wait = min(attempt, max(0.0, deadline - time.monotonic()))
        if spin_until(executor, future.done, wait):
            return future.result()
        client.remove_pending_request(future)
        if time.monotonic() >= deadline:
            return None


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
        return getattr(module, name)
    except AttributeError as err:
        raise ImportError(f'{package}.{kind} has no message {name!r}') from err
