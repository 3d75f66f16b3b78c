"""``python -m dpf_control.tools.plant_study``: each control law on each plant, as a table."""

from __future__ import annotations

import argparse

from dpf_control.analysis.plant_study import LAWS, compare, format_comparison
from dpf_control.tools.cli import add_debug_flag, run_tool


def main(argv: list[str] | None = None) -> int:
    """``python -m dpf_control.tools.plant_study [--laws L ...]``: print the comparison table."""
    parser = argparse.ArgumentParser(prog='dpf_plant_study', description=(
        'each control law on each plant of the comparison (pure closed loop), as a markdown '
        'table: transition peak (mm) / steady peak (mm) / speed error (%%)'))
    parser.add_argument('--laws', nargs='+', choices=LAWS, default=list(LAWS))
    add_debug_flag(parser)
    args = parser.parse_args(argv)

    def body() -> int:
        print(format_comparison(compare(tuple(args.laws))))
        return 0

    return run_tool('dpf_plant_study', body, debug=args.debug)


if __name__ == '__main__':
    raise SystemExit(main())
