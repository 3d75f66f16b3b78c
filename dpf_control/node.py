"""`dpf_controller`: Dynamic path following controller node."""

from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='dpf_controller', description='Dynamic path following controller node.'
    )
    parser.parse_known_args(argv)
    print('dpf_controller: not available yet', file=sys.stderr)
    return 2


if __name__ == '__main__':
    sys.exit(main())
