"""`dpf_record` (= ``dpf_bag record``): record topics to a rosbag2 MCAP bag.

Usage::

    dpf_record [-o DIR] [TOPIC ...] [--all] [-e REGEX] [-x REGEX] [--sim-time | --wall-time]
               [--compression zstd|lz4] [--max-bag-size BYTES] [--max-bag-duration S]
               [--qos-profile-overrides-path FILE] [--overwrite] [--ros-args ...]
    dpf_record --recover DIR [-o OUT]          (= dpf_bag recover DIR [-o OUT])

Without topics (and without ``--regex``) it records the package's topics
(``dpf_control.bags.topics.DEFAULT_TOPICS``), including ``/clock``. Stamps are receive times: in
simulated time when ``/clock`` is recorded (``--sim-time``, alias ``--use-sim-time``), else in
wall time (``--wall-time``); the bag's ``metadata.yaml`` says which, and ``dpf_bag info``
shows both time ranges (see :mod:`dpf_control.ros.recorder`). SIGINT or SIGTERM close the bag
cleanly and print a summary; after a SIGKILL ``dpf_bag recover DIR`` rebuilds the bag from its
complete chunks. A failed write (a full disk) stops the recording with one error line, exit 1.
"""

from __future__ import annotations

import argparse
import math
import shutil
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from dpf_control.bags import record_options as ro
from dpf_control.bags.bag_summary import format_counts
from dpf_control.bags.writer import DEFAULT_CHUNK_SIZE, DEFAULT_FLUSH_INTERVAL, MAX_CHUNK_SIZE
from dpf_control.core import validate
from dpf_control.tools.cli import ToolError, add_debug_flag, run_tool, split_ros_args

if TYPE_CHECKING:
    from dpf_control.ros.recorder import RecordSummary

DEFAULT_PREFIX = 'dpf_bag'


def default_output() -> Path:
    """``dpf_bag_YYYY_MM_DD-HH_MM_SS`` in the current directory (rosbag2's naming)."""
    return Path(time.strftime(f'{DEFAULT_PREFIX}_%Y_%m_%d-%H_%M_%S'))


# --- argument types (argparse names the option in its message) ------------------------------

def number(*, low: float = 0.0, strict: bool = False,
           high: float = math.inf) -> Callable[[str], float]:
    """An argparse type: a finite float ``>= low`` (``> low`` if ``strict``), ``<= high``
    (:func:`dpf_control.core.validate.number`)."""

    def parse(text: str) -> float:
        value = validate.number(text, 'the value', error=argparse.ArgumentTypeError,
                                maximum=high if math.isfinite(high) else None)
        if value < low or (strict and value == low):
            raise argparse.ArgumentTypeError(
                f'the value must be {"> " if strict else ">= "}{low:g}, got {text!r}')
        return value

    return parse


def count(*, low: int = 0, high: int | None = None) -> Callable[[str], int]:
    """An argparse type: an integer in ``[low, high]`` (suffixes k, M, G of 1024 allowed)."""

    def parse(text: str) -> int:
        scale = {'k': 2**10, 'K': 2**10, 'M': 2**20, 'G': 2**30}.get(text[-1:], 1)
        body = text[:-1] if scale != 1 else text
        try:
            value = int(body) * scale
        except ValueError:
            raise argparse.ArgumentTypeError(f'not an integer: {text!r}') from None
        if value < low or (high is not None and value > high):
            upper = f' and <= {high}' if high is not None else ''
            raise argparse.ArgumentTypeError(f'must be >= {low}{upper}, not {text}')
        return value

    return parse


def split_size(text: str) -> int:
    """An argparse type: 0 or a split size of at least 64k (:data:`~dpf_control.bags.
    record_options.MIN_SPLIT_SIZE`)."""
    value = count()(text)
    try:
        return ro.check_split_size(value)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f'must be 0 (no split) or at least {ro.MIN_SPLIT_SIZE} (64k), not {text}') from None


def split_duration(text: str) -> float:
    """An argparse type: 0 or a split duration of at least 1 s (:data:`~dpf_control.bags.
    record_options.MIN_SPLIT_DURATION`)."""
    value = number()(text)
    try:
        return ro.check_split_duration(value)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f'must be 0 (no split) or at least {ro.MIN_SPLIT_DURATION:g} s, not {text}') from None


def topic_name(text: str) -> str:
    """An argparse type: a valid ROS topic name."""
    from dpf_control.ros.recorder import check_topic_name

    try:
        return check_topic_name(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def regex(text: str) -> str:
    """An argparse type: a Python regular expression."""
    import re

    try:
        re.compile(text)
    except re.error as err:
        raise argparse.ArgumentTypeError(f'bad regular expression {text!r}: {err}') from None
    return text


MAX_QOS_FILE_BYTES = 1 << 20
"""Largest QoS overrides file read (as a scenario file)."""


def qos_overrides(text: str) -> dict:
    """An argparse type: a rosbag2 QoS overrides file (at most 1 MiB, no topic given twice),
    loaded."""
    from dpf_control.core.inputs import InputFileError, load_yaml, read_text

    try:     # bounded first: an endless file (/dev/zero) would be read for ever
        load_yaml(read_text(text, limit=MAX_QOS_FILE_BYTES, what='QoS overrides file'), text)
    except InputFileError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    except OSError:
        pass                                   # the loader says it cannot be read
    try:
        return ro.load_qos_overrides(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def prepare_output(path: Path, overwrite: bool) -> None:
    """Refuse an existing ``path`` unless ``overwrite``; then remove it if it is a bag.

    Raises:
        ToolError: It exists (without ``overwrite``), or is not a bag directory (never removed).
    """
    if not path.exists() and not path.is_symlink():
        return
    if not overwrite:
        raise ToolError(f'{path} exists; give --overwrite to replace it')
    is_bag = path.is_dir() and not path.is_symlink() and (
        (path / 'metadata.yaml').is_file() or any(path.glob('*.mcap'))) and not any(
        p.is_dir() for p in path.iterdir())
    if not is_bag:
        raise ToolError(f'{path} exists and is not a bag directory; not removing it')
    shutil.rmtree(path)


# --- parser ----------------------------------------------------------------------------------

def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The options of ``dpf_record`` / ``dpf_bag record``."""
    parser.add_argument('topics', nargs='*', metavar='TOPIC', type=topic_name,
                        help="topics to record (default: the package's topics, /clock "
                             'included, unless --regex is given)')
    parser.add_argument('-o', '--output', type=Path,
                        help='bag directory to create (default: dpf_bag_<time>)')
    parser.add_argument('-a', '--all', action='store_true',
                        help='record every topic that appears (not hidden)')
    parser.add_argument('-e', '--regex', type=regex, metavar='REGEX',
                        help='also record every topic whose name matches (re.search)')
    parser.add_argument('-x', '--exclude', '--exclude-regex', dest='exclude', type=regex,
                        metavar='REGEX', help='do not record topics whose name matches')
    time_group = parser.add_mutually_exclusive_group()
    time_group.add_argument('--sim-time', '--use-sim-time', dest='time_source',
                            action='store_const', const='sim',
                            help='stamp with the last /clock (default when /clock is recorded)')
    time_group.add_argument('--wall-time', dest='time_source', action='store_const',
                            const='wall', help='stamp with the system time at reception')
    parser.set_defaults(time_source='auto')
    parser.add_argument('--compression', choices=('zstd', 'lz4'), default='',
                        help='compress the MCAP chunks (default: none)')
    parser.add_argument('--max-bag-size', type=split_size, default=0, metavar='BYTES',
                        help='split: start a new file when one reaches this size, at least 64k '
                             '(k, M, G suffixes; default 0: never)')
    parser.add_argument('--max-bag-duration', type=split_duration, default=0.0, metavar='S',
                        help='split: start a new file after this many seconds of stamps, at '
                             'least 1 (default 0: never)')
    parser.add_argument('--qos-profile-overrides-path', type=qos_overrides, default=None,
                        metavar='FILE', dest='qos_overrides',
                        help='YAML of topic -> QoS (reliability, durability, history, depth) '
                             'to subscribe with, as rosbag2 reads it')
    parser.add_argument('--discovery-period', type=number(strict=True), default=0.5,
                        metavar='S', help='seconds between checks for new topics '
                                          '(default: %(default)s)')
    parser.add_argument('--chunk-size', type=count(low=1, high=MAX_CHUNK_SIZE),
                        default=DEFAULT_CHUNK_SIZE, metavar='BYTES',
                        help='MCAP chunk size, at most 64M (default: %(default)s)')
    parser.add_argument('--flush-interval', type=number(), default=DEFAULT_FLUSH_INTERVAL,
                        metavar='S', help='flush received messages to the file at least this '
                                          'often (default: %(default)s)')
    parser.add_argument('--overwrite', action='store_true',
                        help='replace an existing bag directory at --output')
    return add_debug_flag(parser)


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``dpf_record``."""
    parser = argparse.ArgumentParser(
        prog='dpf_record',
        description='Record topics to a rosbag2 bag with MCAP storage (metadata.yaml + .mcap). '
                    'The same as dpf_bag record.',
        epilog='Stop with Ctrl-C or SIGTERM: the bag is closed and a summary printed. ROS '
               'arguments go after --ros-args (e.g. --ros-args -r __ns:=/r1).',
    )
    add_arguments(parser)
    parser.add_argument('--recover', type=Path, metavar='DIR',
                        help='rebuild the bag DIR after a crash (in place, or into -o OUT) '
                             'and exit (= dpf_bag recover)')
    return parser


# --- commands --------------------------------------------------------------------------------

def recover_command(bag_dir: Path, output: Path | None) -> int:
    """Rebuild a damaged bag; print what was recovered."""
    from dpf_control.bags.recovery import recover_bag

    if output is not None and output.exists():
        raise ToolError(f'{output} exists; recover writes a new bag directory')
    result = recover_bag(bag_dir, output=output)
    if not result.rebuilt:
        print(f'{result.path}: bag is intact, nothing to do ({result.message_count} messages)')
        return 0
    rebuilt = [f for f in result.files if f.state == 'rebuilt']
    print(f'recovered {result.message_count} messages into {result.path}: '
          f'{len(result.files) - len(rebuilt)} of {len(result.files)} file(s) kept as they were, '
          f'{len(rebuilt)} rebuilt')
    for file in result.files:
        if file.state != 'intact':
            how = ', '.join(w for w in ('truncated' if file.truncated else '',
                                        f'{file.skipped_chunks} damaged chunk(s) left out'
                                        if file.skipped_chunks else '') if w)
            print(f'  {file.name}: {file.state}, {file.message_count} messages'
                  + (f' ({how})' if how else ''))
    for backup in result.backups:
        print(f'damaged file kept as {backup}')
    for line in format_counts(result.message_counts):
        print(f'  {line}')
    return 0


def record_command(options: ro.RecordOptions, *, overwrite: bool = False,
                   ros_args: list[str] | None = None, prog: str = 'dpf_record') -> int:
    """Record until SIGINT/SIGTERM, close the bag, print a summary; the exit code (1 when
    messages were lost before reception or not written).

    Raises:
        ToolError, BagError: The bag cannot be created, or a write failed.
    """
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from dpf_control.ros.recorder import RecorderNode
    from dpf_control.ros.rosutil import SPIN_STEP, make_executor

    output = options.output
    prepare_output(output, overwrite)
    stop: list[int] = []

    def on_signal(signum: int, _frame: object) -> None:
        stop.append(signum)

    rclpy.init(args=[prog, *(ros_args or [])], signal_handler_options=SignalHandlerOptions.NO)
    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    node: RecorderNode | None = None
    executor = make_executor()
    try:
        try:
            node = RecorderNode(options)
        except ValueError as err:
            raise ToolError(str(err)) from err
        executor.add_node(node)
        print(f'recording to {output} (Ctrl-C to stop)', file=sys.stderr, flush=True)
        started = time.monotonic()
        while not stop and rclpy.ok() and node.failure is None:
            executor.spin_once(timeout_sec=SPIN_STEP)
        missing = node.missing
        summary = node.close()
        elapsed = time.monotonic() - started
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()

    return report(summary, elapsed, missing, prog)


def report(summary: RecordSummary, elapsed: float, missing: list[str], prog: str) -> int:
    """Print the summary of a recording; the exit code: 1 when messages were lost before
    reception or received and not written, else 0."""
    bag = summary.bag
    print(f'bag: {bag.path}')
    print(
        f'recorded {bag.message_count} messages in {elapsed:.1f} s wall, '
        f'{bag.duration_ns / 1e9:.3f} s of {summary.time_source} time'
    )
    for line in format_counts(bag.message_counts):
        print(f'  {line}')
    for name in missing:
        print(f'{prog}: warning: {name} was requested but never recorded (no publisher of a '
              'known type appeared)', file=sys.stderr)
    print(f'dropped {summary.dropped} of {summary.received_count} received messages')
    if summary.lost_count:
        print(f'lost {summary.lost_count} messages before reception (the recorder fell '
              f'behind; gaps in the publishers\' sequence numbers):')
        for line in format_counts(summary.lost):
            print(f'  {line}')
    else:
        print('lost 0 messages before reception')
    if summary.uncounted:
        print(f'{prog}: warning: losses not counted on {", ".join(summary.uncounted)} '
              '(several publishers)', file=sys.stderr)
    return 1 if summary.dropped or summary.lost_count else 0


def options_from(args: argparse.Namespace) -> ro.RecordOptions:
    """The recording the parsed command line asks for.

    Raises:
        ToolError: A value the options refuse.
    """
    try:
        return ro.RecordOptions(
            output=args.output or default_output(), topics=tuple(args.topics) or None,
            all_topics=args.all, regex=args.regex, exclude=args.exclude,
            time_source=args.time_source, qos_overrides=args.qos_overrides or {},
            compression=args.compression, max_bag_size=args.max_bag_size,
            max_bag_duration=args.max_bag_duration, chunk_size=args.chunk_size,
            flush_interval=args.flush_interval, discovery_period=args.discovery_period)
    except ValueError as err:
        raise ToolError(str(err)) from err


def run_parsed(args: argparse.Namespace, ros_args: list[str], prog: str) -> int:
    """Run ``dpf_record``/``dpf_bag record`` with parsed arguments."""
    return record_command(options_from(args), overwrite=args.overwrite, ros_args=ros_args,
                          prog=prog)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``dpf_record``."""
    own, ros_args = split_ros_args(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(own)
    if args.recover is not None:
        if args.topics or args.all or args.regex:
            parser.error('--recover takes no topics')
        return run_tool('dpf_record', lambda: recover_command(args.recover, args.output),
                        debug=args.debug)
    return run_tool('dpf_record', lambda: run_parsed(args, ros_args, 'dpf_record'),
                    debug=args.debug)


if __name__ == '__main__':
    sys.exit(main())
