"""`dpf_eval`: Evaluate recorded runs offline."""

from __future__ import annotations

import argparse
import sys


def build_parser() -> argparse.ArgumentParser:
    return argparse.ArgumentParser(
        prog='dpf_eval', description='Evaluate recorded runs offline.'
    )


def main(argv: list[str] | None = None) -> int:
    build_parser().parse_args(argv)
    print('dpf_eval: not available yet', file=sys.stderr)
    return 2


if __name__ == '__main__':
    sys.exit(main())
