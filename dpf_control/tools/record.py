"""`dpf_record`: record topics to a rosbag2 MCAP bag; ``--recover`` repairs a killed one.

Usage::

    dpf_record [-o DIR] [TOPIC ...] [--all] [--sim-time | --wall-time]
    dpf_record --recover DIR [-o OUT]

Without topics it records the package's topics (``dpf_control.topics.DEFAULT_TOPICS``),
including ``/clock``. Stamps are receive times in simulated time when ``/clock`` is recorded
(``--sim-time``), else in wall time (``--wall-time``); see :mod:`dpf_control.recorder`.
SIGINT or SIGTERM close the bag cleanly and print a summary; after a SIGKILL
``dpf_record --recover DIR`` rebuilds the bag from its complete chunks.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from pathlib import Path

from dpf_control.bag import DEFAULT_CHUNK_SIZE, DEFAULT_FLUSH_INTERVAL, BagError, format_counts

DEFAULT_PREFIX = 'dpf_bag'


def default_output() -> Path:
    """``dpf_bag_YYYY_MM_DD-HH_MM_SS`` in the current directory (rosbag2's naming)."""
    return Path(time.strftime(f'{DEFAULT_PREFIX}_%Y_%m_%d-%H_%M_%S'))


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``dpf_record``."""
    parser = argparse.ArgumentParser(
        prog='dpf_record',
        description='Record topics to a rosbag2 bag with MCAP storage (metadata.yaml + .mcap).',
        epilog='Stop with Ctrl-C or SIGTERM: the bag is closed and a summary printed.',
    )
    parser.add_argument(
        'topics',
        nargs='*',
        metavar='TOPIC',
        help="topics to record (default: the package's topics, /clock included)",
    )
    parser.add_argument(
        '-o', '--output', type=Path, help='bag directory to create (default: dpf_bag_<time>)'
    )
    parser.add_argument(
        '-a', '--all', action='store_true', help='record every topic that appears (not hidden)'
    )
    time_group = parser.add_mutually_exclusive_group()
    time_group.add_argument(
        '--sim-time',
        dest='time_source',
        action='store_const',
        const='sim',
        help='stamp with the last /clock (default when /clock is recorded)',
    )
    time_group.add_argument(
        '--wall-time',
        dest='time_source',
        action='store_const',
        const='wall',
        help='stamp with the system time at reception',
    )
    parser.set_defaults(time_source='auto')
    parser.add_argument(
        '--discovery-period',
        type=float,
        default=0.5,
        metavar='S',
        help='seconds between checks for new topics (default: %(default)s)',
    )
    parser.add_argument(
        '--chunk-size',
        type=int,
        default=DEFAULT_CHUNK_SIZE,
        metavar='BYTES',
        help='MCAP chunk size, at most 1 MiB (default: %(default)s)',
    )
    parser.add_argument(
        '--flush-interval',
        type=float,
        default=DEFAULT_FLUSH_INTERVAL,
        metavar='S',
        help='flush received messages to the file at least this often (default: %(default)s)',
    )
    parser.add_argument(
        '--recover',
        type=Path,
        metavar='DIR',
        help='rebuild the bag DIR after a crash (in place, or into -o OUT) and exit',
    )
    return parser


def recover_command(bag_dir: Path, output: Path | None) -> int:
    """Rebuild a damaged bag; print what was recovered."""
    from dpf_control.bag import recover_bag

    try:
        result = recover_bag(bag_dir, output=output)
    except BagError as err:
        print(f'dpf_record: {err}', file=sys.stderr)
        return 1
    if not result.rebuilt:
        print(f'{result.path}: bag is intact, nothing to do ({result.message_count} messages)')
        return 0
    state = 'truncated' if result.truncated else 'unclosed'
    print(f'recovered {result.message_count} messages from a {state} bag into {result.path}')
    if result.backup is not None:
        print(f'damaged file kept as {result.backup}')
    for line in format_counts(result.message_counts):
        print(f'  {line}')
    return 0


def record_command(
    output: Path,
    topics: list[str] | None,
    *,
    all_topics: bool = False,
    time_source: str = 'auto',
    discovery_period: float = 0.5,
    chunk_size: int = DEFAULT_CHUNK_SIZE,
    flush_interval: float = DEFAULT_FLUSH_INTERVAL,
) -> int:
    """Record until SIGINT/SIGTERM, close the bag, print a summary; the exit code."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from dpf_control.recorder import RecorderNode
    from dpf_control.rosutil import SPIN_STEP, make_executor

    stop: list[int] = []

    def on_signal(signum: int, _frame: object) -> None:
        stop.append(signum)

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    node: RecorderNode | None = None
    executor = make_executor()
    try:
        try:
            node = RecorderNode(
                output,
                topics,
                all_topics=all_topics,
                time_source=time_source,  # type: ignore[arg-type]
                discovery_period=discovery_period,
                chunk_size=chunk_size,
                flush_interval=flush_interval,
            )
        except (BagError, ValueError) as err:
            print(f'dpf_record: {err}', file=sys.stderr)
            return 1
        executor.add_node(node)
        print(f'recording to {output} (Ctrl-C to stop)', file=sys.stderr, flush=True)
        started = time.monotonic()
        while not stop and rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_STEP)
        summary = node.close()
        elapsed = time.monotonic() - started
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()

    bag = summary.bag
    print(f'bag: {bag.path}')
    print(
        f'recorded {bag.message_count} messages in {elapsed:.1f} s wall, '
        f'{bag.duration_ns / 1e9:.3f} s of {summary.time_source} time'
    )
    for line in format_counts(bag.message_counts):
        print(f'  {line}')
    if summary.dropped:
        print(f'dropped {summary.dropped} of {summary.received_count} received messages')
        return 1
    print(f'dropped 0 of {summary.received_count} received messages')
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``dpf_record``."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.recover is not None:
        if args.topics or args.all:
            parser.error('--recover takes no topics')
        return recover_command(args.recover, args.output)
    return record_command(
        args.output or default_output(),
        args.topics or None,
        all_topics=args.all,
        time_source=args.time_source,
        discovery_period=args.discovery_period,
        chunk_size=args.chunk_size,
        flush_interval=args.flush_interval,
    )


if __name__ == '__main__':
    sys.exit(main())
