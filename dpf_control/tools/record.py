"""`dpf_record`: Record topics to a rosbag2 MCAP bag."""

from __future__ import annotations

import argparse
import sys


def build_parser() -> argparse.ArgumentParser:
    return argparse.ArgumentParser(
        prog='dpf_record', description='Record topics to a rosbag2 MCAP bag.'
    )


def main(argv: list[str] | None = None) -> int:
    build_parser().parse_args(argv)
    print('dpf_record: not available yet', file=sys.stderr)
    return 2


if __name__ == '__main__':
    sys.exit(main())
