"""What every command-line tool shares: ROS arguments, exit codes and error reporting.

Exit codes (all tools):

- 0: done;
- 1: a runtime failure (a file that cannot be read, a damaged bag, a full disk, a run that
  failed): one line ``PROG: error: MESSAGE`` on stderr, no traceback unless ``--debug``;
- 2: a usage error (argparse's message, naming the option);
- 130: interrupted (Ctrl-C), quietly.

``--ros-args ... [--]`` is accepted by every tool, as ``ros2 run`` users pass it: it is split off
before argparse sees the command line and handed to ``rclpy.init(args=...)`` by the tools that
start a node.
"""

from __future__ import annotations

import argparse
import contextlib
import itertools
import signal
import sys
import threading
import traceback
from collections.abc import Callable, Iterator, Sequence
from typing import Any, TextIO

ROS_ARGS = '--ros-args'


class ToolError(Exception):
    """A runtime failure of a tool: reported as one line and exit code 1."""


def split_ros_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """Split ``argv`` into (the tool's own arguments, the ROS arguments).

    The ROS arguments are every ``--ros-args ... [--]`` group (rcl's rule: a group ends at a
    lone ``--`` or at the end), returned with their ``--ros-args`` markers so that they can be
    passed to ``rclpy.init(args=...)`` as they are.
    """
    own: list[str] = []
    ros: list[str] = []
    inside = False
    for arg in argv:
        if inside:
            if arg == '--':
                inside = False
            else:
                ros.append(arg)
        elif arg == ROS_ARGS:
            inside = True
            ros.append(arg)
        else:
            own.append(arg)
    return own, ros


def check_ros_args(parser: argparse.ArgumentParser, ros_args: Sequence[str]) -> None:
    """A usage error (exit 2, naming ``--ros-args``) when rcl refuses the ROS arguments."""
    if not ros_args:
        return
    import rclpy

    context = rclpy.Context()
    try:
        rclpy.init(args=list(ros_args), context=context)
    except Exception as err:  # rclpy's UnknownROSArgsError / RCLError
        parser.error(f'--ros-args: not valid ROS arguments: {str(err).splitlines()[0]}')
    finally:
        context.try_shutdown()


def remapped_namespace(ros_args: Sequence[str]) -> str | None:
    """The namespace a global ``-r __ns:=NS`` (``--remap``) of the ROS arguments gives every
    node, or ``None`` (the last one counts, as in rcl; a node's own ``NODE:__ns:=`` is not
    global)."""
    found = None
    for flag, rule in itertools.pairwise(ros_args):
        if flag in ('-r', '--remap') and rule.startswith('__ns:='):
            found = rule.removeprefix('__ns:=')
    return found


def run_namespace(parser: argparse.ArgumentParser, namespace: str | None,
                  ros_args: Sequence[str]) -> str:
    """The robot's namespace of a tool that starts a run's nodes (``dpf_run``, the demo):
    ``--namespace`` (``namespace``, made absolute; ``None`` when not given) or, the same, a
    global ``--ros-args -r __ns:=NS``, else ``/``; the two disagreeing is a usage error.

    A remap alone moved every node of the run while the tool looked for the robot in ``/``.
    """
    from dpf_control.bags.topics import check_namespace

    remapped = remapped_namespace(ros_args)
    if remapped is None:
        return namespace or '/'
    try:
        remapped = check_namespace(remapped)
    except ValueError as err:
        parser.error(f'--ros-args -r __ns:={remapped}: {err}')
    if namespace is not None and namespace != remapped:
        parser.error(f'--namespace {namespace} and --ros-args -r __ns:={remapped} disagree '
                     '(give one of them)')
    return remapped


def quiet_library_logs(*packages: str, debug: bool = False) -> None:
    """Import ``packages`` and set their loggers to CRITICAL, unless ``debug``: their
    warnings and tracebacks (Dask's, when a scheduler or a worker goes away) would break the
    one-line rule, and the tool reports what failed itself."""
    import importlib
    import logging

    for package in packages:
        importlib.import_module(package)       # it sets its levels when imported
    if debug:
        return
    for name in [*packages, *logging.root.manager.loggerDict]:
        if any(name == p or name.startswith(f'{p}.') for p in packages):
            logging.getLogger(name).setLevel(logging.CRITICAL)


def add_debug_flag(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add ``--debug`` (show tracebacks of runtime failures) to ``parser``."""
    parser.add_argument('--debug', action='store_true',
                        help='show the traceback of a runtime failure')
    return parser


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


@contextlib.contextmanager
def sigterm_interrupts() -> Iterator[None]:
    """Within the block SIGTERM raises :class:`KeyboardInterrupt`, as Ctrl-C does.

    So ``kill PID`` runs the same clean-up as Ctrl-C (``finally`` blocks close bags and end
    child processes) and the tool exits 130 quietly through :func:`run_tool`. Outside the main
    thread (where Python cannot set handlers) it does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def run_tool(prog: str, body: Callable[[], int], *, debug: bool = False) -> int:
    """Run ``body`` and map what escapes it to the exit codes above (one line, no traceback)."""
    try:
        return body()
    except KeyboardInterrupt:
        return 130
    except SystemExit:
        raise
    except Exception as err:  # every failure becomes one line and exit 1
        if debug:
            traceback.print_exc()
        message = str(err) or type(err).__name__
        print(f'{prog}: error: {message}', file=sys.stderr)
        return 1


class ChunkProgress:
    """The ``progress(runs_done, runs_total, chunks_done, chunks_total)`` callback of
    :func:`dpf_control.analysis.executor.run_chunks`: a tqdm bar on a terminal (runs, runs/s,
    ETA; the chunks after it), nothing when ``stream`` is not a terminal or ``show`` is false.

    It remembers the first counts (what a resumed study took from disk) and the last ones
    (what is done, for the message of an interrupted study), shown or not.
    """

    def __init__(self, stream: TextIO | None = None, show: bool = True) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.show = show and self.stream.isatty()
        self.first: tuple[int, int, int, int] | None = None
        self.last = (0, 0, 0, 0)
        self._bar: Any = None

    def __call__(self, runs_done: int, runs_total: int, chunks_done: int,
                 chunks_total: int) -> None:
        counts = (runs_done, runs_total, chunks_done, chunks_total)
        if self.first is None:
            self.first = counts
        self.last = counts
        if not self.show:
            return
        if self._bar is None:
            from tqdm import tqdm

            tqdm.monitor_interval = 0      # no monitor thread: local workers are forked
            self._bar = tqdm(total=runs_total, initial=runs_done, unit='run',
                             file=self.stream, dynamic_ncols=True, mininterval=0.5)
        else:
            self._bar.update(runs_done - self._bar.n)
        self._bar.set_postfix_str(f'chunks {chunks_done}/{chunks_total}')

    def close(self) -> None:
        """End the bar's line (call it when the study ends, however it ends)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
