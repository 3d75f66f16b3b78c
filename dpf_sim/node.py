"""`dpf_simulator`: LABMATE dynamics simulator node."""

from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='dpf_simulator', description='LABMATE dynamics simulator node.'
    )
    parser.parse_known_args(argv)
    print('dpf_simulator: not available yet', file=sys.stderr)
    return 2


if __name__ == '__main__':
    sys.exit(main())
