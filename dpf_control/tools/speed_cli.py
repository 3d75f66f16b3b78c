"""`dpf_speed`: Publish the desired speed on /desired_speed."""

from __future__ import annotations

import argparse
import sys


def build_parser() -> argparse.ArgumentParser:
    return argparse.ArgumentParser(
        prog='dpf_speed', description='Publish the desired speed on /desired_speed.'
    )


def main(argv: list[str] | None = None) -> int:
    build_parser().parse_args(argv)
    print('dpf_speed: not available yet', file=sys.stderr)
    return 2


if __name__ == '__main__':
    sys.exit(main())
