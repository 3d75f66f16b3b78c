"""`dpf_replay`: republish a rosbag2 MCAP bag with its recorded timing, like ``ros2 bag play``.

Usage::

    dpf_replay BAG [--rate R] [--loop] [--topics T ...] [--start-offset S] [--clock [HZ]]
               [--start-paused]

Messages are republished as recorded bytes; ``/path`` (recorded transient-local) is
republished transient-local. ``--clock`` publishes ``/clock`` from the bag time (100 Hz
without a value) instead of the recorded ``/clock``. ``--start-paused`` waits for the
``/dpf_player/resume`` service (std_srvs/srv/Trigger) or, on a terminal, Enter; while playing,
``/dpf_player/pause`` and ``/dpf_player/resume`` (or Enter) pause and resume.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Callable
from pathlib import Path

from dpf_control.bag import BagError, format_counts

DEFAULT_CLOCK_HZ = 100.0
LINGER = 0.5
"""Seconds the node stays up after the last message, so that it is delivered."""


def _positive(text: str) -> float:
    value = float(text)
    if not value > 0.0:
        raise argparse.ArgumentTypeError(f'must be > 0, got {text}')
    return value


def _non_negative(text: str) -> float:
    value = float(text)
    if value < 0.0:
        raise argparse.ArgumentTypeError(f'must be >= 0, got {text}')
    return value


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``dpf_replay``."""
    parser = argparse.ArgumentParser(
        prog='dpf_replay',
        description='Republish a rosbag2 MCAP bag with its recorded timing.',
    )
    parser.add_argument('bag', type=Path, metavar='BAG', help='bag directory')
    parser.add_argument(
        '-r', '--rate', type=_positive, default=1.0, help='speed factor (default: %(default)s)'
    )
    parser.add_argument('-l', '--loop', action='store_true', help='play again and again')
    parser.add_argument(
        '--topics', nargs='+', metavar='T', help='only these topics (default: all)'
    )
    parser.add_argument(
        '--start-offset',
        type=_non_negative,
        default=0.0,
        metavar='S',
        help='skip the first S seconds of the bag',
    )
    parser.add_argument(
        '--clock',
        type=_positive,
        nargs='?',
        const=DEFAULT_CLOCK_HZ,
        default=None,
        metavar='HZ',
        help='publish /clock from the bag time at HZ (default %(const)s) instead of the '
        'recorded /clock',
    )
    parser.add_argument(
        '--start-paused',
        action='store_true',
        help='wait for the ~/resume service (std_srvs/Trigger) or Enter before playing',
    )
    return parser


def _watch_stdin(toggle: Callable[[], None]) -> None:
    """Call ``toggle()`` on every line typed (daemon thread)."""

    def run() -> None:
        for _line in sys.stdin:
            toggle()

    threading.Thread(target=run, name='dpf_replay-stdin', daemon=True).start()


def replay_command(
    bag: Path,
    *,
    rate: float = 1.0,
    loop: bool = False,
    topics: list[str] | None = None,
    start_offset: float = 0.0,
    clock_hz: float | None = None,
    start_paused: bool = False,
) -> int:
    """Play ``bag`` until its end (or SIGINT/SIGTERM with ``loop``); print a summary."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from dpf_control.player import Player
    from dpf_control.rosutil import make_executor, spin_for

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    player: Player | None = None
    executor = make_executor()
    previous: dict[int, object] = {}
    try:
        try:
            player = Player(
                bag,
                rate=rate,
                loop=loop,
                topics=topics,
                start_offset=start_offset,
                clock_hz=clock_hz,
                start_paused=start_paused,
            )
        except (BagError, ValueError) as err:
            print(f'dpf_replay: {err}', file=sys.stderr)
            return 1
        stop = player.stop

        def on_signal(_signum: int, _frame: object) -> None:
            stop()

        previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        executor.add_node(player)
        name = player.get_fully_qualified_name()
        print(f'playing {bag}: {len(player.topics)} topics at rate {rate:g}', file=sys.stderr)
        if sys.stdin is not None and sys.stdin.isatty():
            _watch_stdin(player.toggle_pause)
            print('Enter pauses/resumes', file=sys.stderr)
        if start_paused:
            print(f'paused: call {name}/resume (std_srvs/srv/Trigger)', file=sys.stderr)
        stats = player.play(executor)
        spin_for(executor, LINGER)
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)  # type: ignore[arg-type]
        executor.shutdown(timeout_sec=1.0)
        if player is not None:
            player.destroy_node()
        rclpy.try_shutdown()

    print(
        f'published {stats.message_count} messages in {stats.wall_duration:.2f} s, '
        f'{stats.loops} pass(es)'
    )
    for line in format_counts(stats.published):
        print(f'  {line}')
    print(
        f'lateness: median {stats.lateness_median * 1e3:.2f} ms, '
        f'p99 {stats.lateness_quantile(0.99) * 1e3:.2f} ms'
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``dpf_replay``."""
    args = build_parser().parse_args(argv)
    return replay_command(
        args.bag,
        rate=args.rate,
        loop=args.loop,
        topics=args.topics,
        start_offset=args.start_offset,
        clock_hz=args.clock,
        start_paused=args.start_paused,
    )


if __name__ == '__main__':
    sys.exit(main())
