"""``dpf_speed V``: publish the desired forward speed (m/s) on ``/desired_speed``.

Exit codes: 0 sent (with ``--once``: and received); 2 bad arguments (naming the option); 1 no
subscriber within ``--timeout`` with ``--once``, or a ROS failure (one line, ``--debug`` for
the traceback). ``--ros-args ... [--]`` is passed to the node (e.g. ``-r __ns:=/r1``).
"""

from __future__ import annotations

import argparse
import math
import sys

from dpf_control.tools.cli import add_debug_flag, check_ros_args, run_tool, split_ros_args
from dpf_control.tools.publish import timeout_seconds, topic_name

PROG = 'dpf_speed'
MAX_SPEED = 100.0
"""Largest ``|speed|`` sent (m/s); the controller clamps to its own ``max_speed``."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG, description='Publish the desired speed (m/s) on desired_speed (relative: '
                                 'in the namespace given by --ros-args -r __ns:=/r1).',
        epilog='ROS arguments: --ros-args ... [--] (e.g. --ros-args -r __ns:=/r1).')
    parser.add_argument('speed', type=float, help='desired forward speed (m/s); negative: '
                        'reverse (needs L < -d in the controller)')
    parser.add_argument('--topic', type=topic_name, default='desired_speed',
                        help='default: desired_speed (relative)')
    parser.add_argument('--once', action='store_true', help='exit once a subscriber got it')
    parser.add_argument('--timeout', type=timeout_seconds, default=5.0,
                        help='seconds to wait for a subscriber (default: 5)')
    return add_debug_flag(parser)


def main(argv: list[str] | None = None) -> int:
    own, ros_args = split_ros_args(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(own)
    if not math.isfinite(args.speed):
        parser.error(f'speed must be a finite number, got {args.speed}')
    if abs(args.speed) > MAX_SPEED:
        parser.error(f'speed must be in [-{MAX_SPEED:g}, {MAX_SPEED:g}] m/s, got {args.speed:g}')
    check_ros_args(parser, ros_args)

    def body() -> int:
        from std_msgs.msg import Float64

        from dpf_control.bags.topics import DESIRED_SPEED
        from dpf_control.ros.qos import qos_profile
        from dpf_control.tools.publish import publish_once

        # Ctrl-C and SIGTERM end it with exit 0 (publish_once)
        return publish_once('dpf_speed', Float64, args.topic, Float64(data=args.speed),
                            qos_profile(DESIRED_SPEED), once=args.once,
                            timeout=args.timeout, args=ros_args, what='the speed',
                            banner=f'{args.topic}: {args.speed:g} m/s')

    return run_tool(PROG, body, debug=args.debug)


if __name__ == '__main__':
    sys.exit(main())
