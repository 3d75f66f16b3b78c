"""`dpf_bag`: the bag tools under one command, as ``ros2 bag`` (no ros2cli wheel exists).

Usage::

    dpf_bag info BAG [--json]                 what a bag holds (reads the MCAP summaries only)
    dpf_bag record [options] [TOPIC ...]      = dpf_record
    dpf_bag play [options] BAG [BAG ...]      = dpf_replay
    dpf_bag recover BAG [-o OUT]              rebuild a bag whose recorder was killed

Exit codes as every tool of the package (:mod:`dpf_control.tools.cli`): 0 done, 1 a runtime
failure in one line (a damaged or missing bag, a full disk), 2 a usage error, 130 Ctrl-C.
``info`` on a bag whose file had to be scanned because it is damaged or truncated prints what
it found and then fails (exit 1) naming the damage.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from dpf_control.tools import record, replay
from dpf_control.tools.cli import ToolError, add_debug_flag, run_tool, split_ros_args

PROG = 'dpf_bag'


def info_command(bag: Path, *, as_json: bool = False) -> int:
    """Print the description of ``bag``.

    Raises:
        BagError: Not a bag; ToolError: a damaged or truncated file (after printing).
    """
    from dpf_control.bags.bag_summary import describe_bag, format_description

    desc = describe_bag(bag)
    text = json.dumps(desc.to_dict(), indent=2, allow_nan=False) if as_json else (
        format_description(desc))
    try:
        print(text, flush=True)
    except BrokenPipeError:  # `dpf_bag info BAG | head`: the reader has gone, not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    damage = desc.damaged
    if damage:
        raise ToolError(f'{bag} is damaged or truncated ({"; ".join(damage)}); '
                        f'"dpf_bag recover {bag} -o OUT" rebuilds its intact part')
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``dpf_bag``."""
    parser = argparse.ArgumentParser(
        prog=PROG, description='Record, play, inspect and recover rosbag2 MCAP bags.',
        epilog='ROS arguments go after --ros-args (record and play).')
    commands = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')
    info = commands.add_parser('info', help='what a bag holds',
                               description='Duration, start and end (wall and simulated), '
                                           'size, storage, compression; per topic: type, '
                                           'count, frequency, QoS.')
    info.add_argument('bag', type=Path, metavar='BAG', help='bag directory')
    info.add_argument('--json', action='store_true', help='print JSON')
    add_debug_flag(info)
    rec = commands.add_parser('record', help='record topics (= dpf_record)',
                              description='Record topics to a rosbag2 MCAP bag.')
    record.add_arguments(rec)
    play = commands.add_parser('play', help='play bags (= dpf_replay)',
                               description='Republish bags with their recorded timing.')
    replay.add_arguments(play)
    recover = commands.add_parser('recover', help='rebuild a bag after a crash',
                                  description='Rebuild summary, index and metadata.yaml of a '
                                              'bag whose recorder was killed (in place, the '
                                              'damaged files kept as *.damaged, or into OUT).')
    recover.add_argument('bag', type=Path, metavar='BAG', help='bag directory')
    recover.add_argument('-o', '--output', type=Path, metavar='OUT',
                         help='write the rebuilt bag here (a new directory)')
    add_debug_flag(recover)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``dpf_bag``."""
    own, ros_args = split_ros_args(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(own)
    prog = f'{PROG} {args.command}'
    if args.command == 'info':
        body = lambda: info_command(args.bag, as_json=args.json)  # noqa: E731
    elif args.command == 'record':
        body = lambda: record.run_parsed(args, ros_args, prog)  # noqa: E731
    elif args.command == 'play':
        body = lambda: replay.run_parsed(args, ros_args, prog)  # noqa: E731
    else:
        body = lambda: record.recover_command(args.bag, args.output)  # noqa: E731
    return run_tool(prog, body, debug=args.debug)


if __name__ == '__main__':
    sys.exit(main())
