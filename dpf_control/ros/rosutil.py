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

import argparse
import contextlib
import importlib
import math
import os
import re
import signal
import sys
import tempfile
import threading
import time
import traceback
from collections.abc import Callable, Iterator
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


EXIT_OK, EXIT_FAILURE, EXIT_USAGE = 0, 1, 2
"""A node's exit codes, those of the tools (:mod:`dpf_control.tools.cli`): done (also after
Ctrl-C or SIGTERM), a start-up failure (invalid parameters), a usage error (arguments that
rcl or the node's parser refuse)."""


def ros_error_message(err: BaseException) -> str:
    """rcl's reason for refusing ROS arguments, without its source locations."""
    if type(err).__name__ == 'UnknownROSArgsError':   # its argument: the list's repr
        names = re.findall(r"'([^']*)'", str(err)) or [str(err)]
        return f'unknown ROS argument(s): {" ".join(names)}'
    text = re.sub(r', at /\S+:\d+', '', str(err))
    return text.removeprefix('failed to initialize rcl: ')


@contextlib.contextmanager
def _stderr_held() -> Iterator[list[bytes]]:
    """File descriptor 2 goes to a buffer inside the block (C code writes there too); the
    buffer is yielded, to be written back or dropped by the caller."""
    sys.stderr.flush()
    saved = os.dup(2)
    held: list[bytes] = []
    with tempfile.TemporaryFile() as buffer:
        os.dup2(buffer.fileno(), 2)
        try:
            yield held
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            buffer.seek(0)
            held.append(buffer.read())


def init_ros(args: list[str] | None, **kwargs: Any) -> None:
    """``rclpy.init(args=args, **kwargs)``; when rcl refuses the arguments, the log line it
    writes to stderr (``Failed to parse global arguments``) is dropped, as the exception says
    why (:func:`ros_error_message`); anything else it wrote is kept."""
    failed = False
    with _stderr_held() as held:
        try:
            rclpy.init(args=args, **kwargs)
        except Exception:
            failed = True
            raise
    text = b''.join(held)
    if failed:
        text = b''.join(line for line in text.splitlines(keepends=True)
                        if b'Failed to parse global arguments' not in line)
    if text:
        sys.stderr.buffer.write(text)
        sys.stderr.flush()


class StopSignals:
    """Within the block the first SIGINT or SIGTERM only asks to stop (:attr:`requested`):
    the spin loop ends after the callback in progress, and the node is destroyed before the
    context is shut down, so that no callback runs on a context already shut down (rclpy's own
    handler shuts it down at once, and its ``KeyboardInterrupt`` can land inside a callback).
    A second signal raises :class:`KeyboardInterrupt`. Outside the main thread it does
    nothing."""

    def __init__(self) -> None:
        self.requested = False
        self._previous: dict[int, Any] = {}

    def _handle(self, signum: int, frame: object) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():
            for signum in (signal.SIGINT, signal.SIGTERM):
                self._previous[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous = {}


def parse_own_arguments(parser: argparse.ArgumentParser,
                        argv: list[str]) -> argparse.Namespace:
    """The node's own arguments of ``argv`` (program first): those before ``--ros-args``,
    parsed before ROS starts (``--help`` needs no ROS; an unknown one is a usage error)."""
    rest = argv[1:]
    own = rest[:rest.index('--ros-args')] if '--ros-args' in rest else rest
    return parser.parse_args(own)


def run_node(node_factory: Callable[..., Node], args: list[str] | None = None, *,
             prog: str | None = None, parser: argparse.ArgumentParser | None = None,
             debug: bool = False) -> int:
    """Standard ``main``: init, create the node, spin with timeouts, clean shutdown.

    ``args`` as ``sys.argv`` (the program first). Every failure is one line on stderr,
    ``PROG: error: MESSAGE``, and an exit code of :data:`EXIT_USAGE` (ROS arguments that rcl
    refuses, an invalid node name or namespace; with ``parser``, its usage first, as argparse
    does) or :data:`EXIT_FAILURE` (the node refused its parameters, or anything else failed;
    ``debug``: with the traceback). Ctrl-C, SIGTERM and an external shutdown end it quietly
    with exit code 0 (:class:`StopSignals`).
    """
    from rclpy.exceptions import InvalidNamespaceException, InvalidNodeNameException
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    argv = list(sys.argv if args is None else args)
    name = prog or os.path.basename(argv[0] if argv else 'node')

    def usage_error(message: str) -> int:
        if parser is not None:
            parser.error(message)   # exits with EXIT_USAGE
        print(f'{name}: error: {message}', file=sys.stderr)
        return EXIT_USAGE

    def failure(err: BaseException, code: int = EXIT_FAILURE) -> int:
        if debug:
            traceback.print_exception(err)
        print(f'{name}: error: {str(err) or type(err).__name__}', file=sys.stderr)
        return code

    try:
        init_ros(argv, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as err:  # rclpy's RCLError / UnknownROSArgsError
        return usage_error(f'--ros-args: not valid ROS arguments: {ros_error_message(err)}')
    node = None
    executor = None
    code = EXIT_OK
    try:
        with StopSignals() as stop:
            node = node_factory()
            executor = make_executor()
            executor.add_node(node)
            while not stop.requested and rclpy.ok():
                executor.spin_once(timeout_sec=SPIN_STEP)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (InvalidNamespaceException, InvalidNodeNameException) as err:
        code = failure(err, EXIT_USAGE)
    except Exception as err:  # invalid parameters (ValueError), or anything else: one line
        code = failure(err)
    finally:
        with contextlib.suppress(Exception):
            if executor is not None:
                executor.shutdown(timeout_sec=1.0)
            if node is not None:
                node.destroy_node()
        rclpy.try_shutdown()
    return code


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
