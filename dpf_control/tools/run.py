"""`dpf_run`: Run a scenario: simulator, controller, recording."""

from __future__ import annotations

import argparse
import sys


def build_parser() -> argparse.ArgumentParser:
    return argparse.ArgumentParser(
        prog='dpf_run', description='Run a scenario: simulator, controller, recording.'
    )


def main(argv: list[str] | None = None) -> int:
    build_parser().parse_args(argv)
    print('dpf_run: not available yet', file=sys.stderr)
    return 2


if __name__ == '__main__':
    sys.exit(main())
