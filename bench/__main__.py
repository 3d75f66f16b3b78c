"""``python -m bench``: run the benchmarks, print one table, write ``out/bench.json``."""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from collections.abc import Sequence

import numpy as np

from bench import Benchmark, Row
from bench.core import BENCHMARKS as CORE
from bench.ros import BENCHMARKS as ROS

BENCHMARKS: tuple[Benchmark, ...] = (*CORE, *ROS)
"""Every benchmark function; add other modules' functions here."""


def _fmt(value: float | None) -> str:
    if value is None:
        return '-'
    return f'{value:.4g}' if abs(value) < 1e5 else f'{value:.3e}'


def format_table(rows: Sequence[Row]) -> str:
    header = ('name', 'value', 'unit', 'baseline', 'ratio', 'target', 'pass')
    body = [(r.name, _fmt(r.value), r.unit, _fmt(r.baseline), _fmt(r.ratio), r.target or '-',
             '-' if r.passed is None else ('yes' if r.passed else 'NO')) for r in rows]
    widths = [max(len(row[i]) for row in (header, *body)) for i in range(len(header))]
    lines = ['  '.join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip()
             for row in (header, *body)]
    lines.insert(1, '  '.join('-' * w for w in widths))
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='python -m bench', description=__doc__)
    parser.add_argument('--out', default='out/bench.json', help='JSON file (out/bench.json)')
    parser.add_argument('--only', default='', help='run benchmarks whose function name '
                        'contains this')
    args = parser.parse_args(argv)
    rows: list[Row] = []
    start = time.perf_counter()
    for bench in BENCHMARKS:
        if args.only in bench.__name__:
            rows += bench()
    print(format_table(rows))
    os.makedirs(os.path.dirname(args.out) or '.', exist_ok=True)
    report = {'python': platform.python_version(), 'numpy': np.__version__,
              'machine': platform.machine(), 'cpus': os.cpu_count(),
              'seconds': round(time.perf_counter() - start, 2),
              'rows': [row.to_json() for row in rows]}
    with open(args.out, 'w', encoding='utf-8') as f:
        json.dump(report, f, indent=2)
    print(f'{args.out} ({report["seconds"]} s)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
