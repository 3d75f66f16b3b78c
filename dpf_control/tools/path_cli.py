"""`dpf_path`: Publish a path (lines and arcs) on /path."""

from __future__ import annotations

import argparse
import sys


def build_parser() -> argparse.ArgumentParser:
    return argparse.ArgumentParser(
        prog='dpf_path', description='Publish a path (lines and arcs) on /path.'
    )


def main(argv: list[str] | None = None) -> int:
    build_parser().parse_args(argv)
    print('dpf_path: not available yet', file=sys.stderr)
    return 2


if __name__ == '__main__':
    sys.exit(main())
