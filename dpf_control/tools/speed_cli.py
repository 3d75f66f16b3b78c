"""``dpf_speed V``: publish the desired forward speed (m/s) on ``/desired_speed``."""

from __future__ import annotations

import argparse
import math
import sys


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='dpf_speed', description='Publish the desired speed (m/s) on /desired_speed.')
    parser.add_argument('speed', type=float, help='desired forward speed (m/s); negative: '
                        'reverse (needs L < -d in the controller)')
    parser.add_argument('--topic', default='/desired_speed', help='default: /desired_speed')
    parser.add_argument('--once', action='store_true', help='exit once a subscriber got it')
    parser.add_argument('--timeout', type=float, default=5.0,
                        help='seconds to wait for a subscriber (default: 5)')
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not math.isfinite(args.speed):
        parser.error(f'speed must be a finite number, got {args.speed}')
    from std_msgs.msg import Float64

    from dpf_control.tools.publish import publish_once
    from dpf_control.topics import DESIRED_SPEED, qos_profile

    print(f'{args.topic}: {args.speed:g} m/s')
    return publish_once('dpf_speed', Float64, args.topic, Float64(data=args.speed),
                        qos_profile(DESIRED_SPEED), once=args.once, timeout=args.timeout)


if __name__ == '__main__':
    sys.exit(main())
