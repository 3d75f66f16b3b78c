"""`dpf_replay` (= ``dpf_bag play``): republish bags with their recorded timing, like
``ros2 bag play``.

Usage::

    dpf_replay BAG [BAG ...] [--rate R] [--loop] [--topics T ...] [-e REGEX] [-x REGEX]
               [--remap FROM:=TO ...] [--start-offset S] [--playback-duration S] [--delay S]
               [--clock [HZ]] [--start-paused] [--ros-args ...]

Messages are republished as recorded bytes; ``/path`` (recorded transient-local) is
republished transient-local. Several bags, split bags and compressed bags play as one, in
time order. ``--clock`` publishes ``/clock`` from the bag time (100 Hz without a value)
instead of the recorded ``/clock``. ``--start-paused`` waits for the ``/dpf_player/resume``
service or, on a terminal, Enter; while playing, the services ``/dpf_player/pause``,
``resume``, ``toggle_paused``, ``play_next``, ``is_paused`` (std_srvs/srv/Trigger) and the
parameter ``rate`` control it (see :mod:`dpf_control.ros.player`); Enter toggles pause.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Callable
from pathlib import Path

from dpf_control.bags.bag_summary import format_counts
from dpf_control.tools.cli import ToolError, add_debug_flag, run_tool, split_ros_args
from dpf_control.tools.record import number, regex, topic_name

DEFAULT_CLOCK_HZ = 100.0
LINGER = 0.5
"""Seconds the node stays up after the last message, so that it is delivered."""


def remap_rule(text: str) -> tuple[str, str]:
    """An argparse type: ``FROM:=TO`` with two valid topic names."""
    source, sep, target = text.partition(':=')
    if not sep or not source or not target:
        raise argparse.ArgumentTypeError(f'expected FROM:=TO, not {text!r}')
    return topic_name(source), topic_name(target)


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The options of ``dpf_replay`` / ``dpf_bag play``."""
    parser.add_argument('bags', type=Path, nargs='+', metavar='BAG',
                        help='bag directories (several: merged in time order)')
    parser.add_argument('-r', '--rate', type=number(strict=True, high=1e6), default=1.0,
                        help='speed factor (default: %(default)s)')
    parser.add_argument('-l', '--loop', action='store_true', help='play again and again')
    parser.add_argument('--topics', nargs='+', metavar='T', type=topic_name,
                        help='only these topics (default: all, or none with --regex)')
    parser.add_argument('-e', '--regex', type=regex, metavar='REGEX',
                        help='also play topics whose name matches (re.search)')
    parser.add_argument('-x', '--exclude', '--exclude-regex', dest='exclude', type=regex,
                        metavar='REGEX', help='do not play topics whose name matches')
    parser.add_argument('-m', '--remap', type=remap_rule, action='append', default=[],
                        metavar='FROM:=TO', help='publish topic FROM as TO (repeatable)')
    parser.add_argument('--start-offset', type=number(), default=0.0, metavar='S',
                        help='skip the first S seconds of the bag')
    parser.add_argument('--playback-duration', type=number(), default=None, metavar='S',
                        help='play only S seconds of bag time (default: to the end)')
    parser.add_argument('--delay', type=number(), default=0.0, metavar='S',
                        help='wait S wall seconds before the first message')
    parser.add_argument(
        '--clock',
        type=number(strict=True),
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
    return add_debug_flag(parser)


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``dpf_replay``."""
    parser = argparse.ArgumentParser(
        prog='dpf_replay',
        description='Republish rosbag2 MCAP bags with their recorded timing. The same as '
                    'dpf_bag play.',
        epilog='ROS arguments go after --ros-args (e.g. --ros-args -r __ns:=/r1).',
    )
    return add_arguments(parser)


def _watch_stdin(toggle: Callable[[], None]) -> None:
    """Call ``toggle()`` on every line typed (daemon thread)."""

    def run() -> None:
        for _line in sys.stdin:
            toggle()

    threading.Thread(target=run, name='dpf_replay-stdin', daemon=True).start()


def replay_command(
    bags: Path | list[Path],
    *,
    rate: float = 1.0,
    loop: bool = False,
    topics: list[str] | None = None,
    start_offset: float = 0.0,
    clock_hz: float | None = None,
    start_paused: bool = False,
    regex: str | None = None,
    exclude: str | None = None,
    remap: dict[str, str] | None = None,
    playback_duration: float | None = None,
    delay: float = 0.0,
    ros_args: list[str] | None = None,
    prog: str = 'dpf_replay',
) -> int:
    """Play ``bags`` until their end (or SIGINT/SIGTERM with ``loop``); print a summary.

    Raises:
        ToolError, BagError: A bag cannot be read (also when damaged while playing).
    """
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from dpf_control.ros.player import Player
    from dpf_control.ros.rosutil import make_executor, spin_for

    bag_list = [bags] if isinstance(bags, Path) else list(bags)
    rclpy.init(args=[prog, *(ros_args or [])], signal_handler_options=SignalHandlerOptions.NO)
    player: Player | None = None
    executor = make_executor()
    previous: dict[int, object] = {}
    try:
        try:
            player = Player(
                bag_list, rate=rate, loop=loop, topics=topics, start_offset=start_offset,
                clock_hz=clock_hz, start_paused=start_paused, regex=regex, exclude=exclude,
                remap=remap, playback_duration=playback_duration, delay=delay,
            )
        except ValueError as err:
            raise ToolError(str(err)) from err
        stop = player.stop

        def on_signal(_signum: int, _frame: object) -> None:
            stop()

        previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        executor.add_node(player)
        name = player.get_fully_qualified_name()
        names = ', '.join(map(str, bag_list))
        print(f'playing {names}: {len(player.topics)} topics at rate {rate:g}', file=sys.stderr)
        if sys.stdin is not None and sys.stdin.isatty():
            _watch_stdin(player.toggle_pause)
            print('Enter pauses/resumes', file=sys.stderr)
        if start_paused:
            print(f'paused: call {name}/resume (std_srvs/srv/Trigger)', file=sys.stderr)
        stats = player.play(executor)
        spin_for(executor, LINGER)
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)  # type: ignore[arg-type]  # None: set outside Python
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


def run_parsed(args: argparse.Namespace, ros_args: list[str], prog: str) -> int:
    """Run ``dpf_replay``/``dpf_bag play`` with parsed arguments."""
    return replay_command(
        args.bags, rate=args.rate, loop=args.loop, topics=args.topics,
        start_offset=args.start_offset, clock_hz=args.clock, start_paused=args.start_paused,
        regex=args.regex, exclude=args.exclude, remap=dict(args.remap),
        playback_duration=args.playback_duration, delay=args.delay, ros_args=ros_args,
        prog=prog)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``dpf_replay``."""
    own, ros_args = split_ros_args(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(own)
    return run_tool('dpf_replay', lambda: run_parsed(args, ros_args, 'dpf_replay'),
                    debug=args.debug)


if __name__ == '__main__':
    sys.exit(main())
