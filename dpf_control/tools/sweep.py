"""`dpf_sweep`: Sweep closed-loop runs on the batch core."""

from __future__ import annotations

import argparse
import sys


def build_parser() -> argparse.ArgumentParser:
    return argparse.ArgumentParser(
        prog='dpf_sweep', description='Sweep closed-loop runs on the batch core.'
    )


def main(argv: list[str] | None = None) -> int:
    build_parser().parse_args(argv)
    print('dpf_sweep: not available yet', file=sys.stderr)
    return 2


if __name__ == '__main__':
    sys.exit(main())
