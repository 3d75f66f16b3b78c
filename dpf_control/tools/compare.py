"""``dpf_compare``: every controller on every benchmark case (pure core, no ROS graph).

Examples::

    dpf_compare                                   # the whole suite, all controllers
    dpf_compare --families paper off_path --controllers rpp dynamic
    dpf_compare --limit 3 --out /tmp/quick        # three cases per family

Controllers come from ``config/compare.yaml`` (``--controller-file``): named parameter
overrides of ``dpf_controller``, e.g. ``rpp: {mode: regulated_pure_pursuit}``. Cases are the
families ``config/benchmark/*.yaml`` (``--suite`` for another folder). Writes
``OUT/results.csv`` (one row per case and controller), ``OUT/report.md`` and the figures
``OUT/families.png`` and ``OUT/traces_<case>.png`` (``--trace-case``; ``--no-plots`` skips
them). Exit codes: 0 done, 1 runtime error (one line), 2 usage error, 130 interrupted.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path as FsPath
from typing import TYPE_CHECKING

from dpf_control.tools.cli import ToolError, add_debug_flag, run_tool, split_ros_args

if TYPE_CHECKING:
    pass

PROG = 'dpf_compare'
DEFAULT_TRACE_CASES = ('off_path/offset_1', 'tight_arcs/hairpins_r1.5')
"""Cases whose traces are plotted by default (``FAMILY/CASE``)."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog='\n'.join(__doc__.splitlines()[2:]))
    parser.add_argument('--suite', default=None,
                        help='folder of family files (default: config/benchmark)')
    parser.add_argument('--families', nargs='+', default=[], metavar='FAMILY',
                        help='run only these families (file names without .yaml)')
    parser.add_argument('--limit', type=int, default=None, metavar='N',
                        help='at most N cases per family')
    parser.add_argument('--controller-file', default=None,
                        help='controller list (default: config/compare.yaml)')
    parser.add_argument('--controllers', nargs='+', default=[], metavar='NAME',
                        help='run only these controllers of the list')
    parser.add_argument('--workers', type=int, default=2, help='processes (default: 2)')
    parser.add_argument('--out', default='out/compare', help='output folder')
    parser.add_argument('--trace-case', nargs='+', default=None, metavar='FAMILY/CASE',
                        help='cases whose traces are plotted (default: '
                             + ' '.join(DEFAULT_TRACE_CASES) + ', those that run)')
    parser.add_argument('--no-plots', action='store_true', help='write no figures')
    parser.add_argument('--quiet', action='store_true', help='no progress lines')
    return add_debug_flag(parser)


def compare(args: argparse.Namespace) -> int:
    from dpf_control.analysis.benchmark import family_files
    from dpf_control.analysis.compare import load_cases, load_controllers, run_benchmark

    suite = FsPath(args.suite) if args.suite else None
    if suite is not None and not suite.is_dir():
        raise ToolError(f'--suite {suite}: not a folder')
    files = family_files(suite)
    if not files:
        raise ToolError(f'no family files (*.yaml) in {suite}')
    controllers = load_controllers(args.controller_file, args.controllers)
    cases = load_cases(files, args.families, args.limit)
    out = FsPath(args.out)
    out.mkdir(parents=True, exist_ok=True)
    total = len(cases) * len(controllers)
    if not args.quiet:
        print(f'{PROG}: {len(cases)} cases x {len(controllers)} controllers = {total} runs, '
              f'{args.workers} worker(s)', flush=True)
    step = max(1, total // 20)
    t0 = time.monotonic()

    def progress(done: int, count: int) -> None:
        if not args.quiet and (done % step == 0 or done == count):
            print(f'  {done}/{count} runs', flush=True)

    wanted = args.trace_case if args.trace_case is not None else DEFAULT_TRACE_CASES
    rows, report = run_benchmark(cases, controllers, out, workers=args.workers,
                                 progress=progress, plots=not args.no_plots, trace_cases=wanted)
    (out / 'report.md').write_text(report + '\n', encoding='utf-8')
    if not args.quiet:
        print(f'{PROG}: {len(rows)} runs in {time.monotonic() - t0:.1f} s; '
              f'report: {out / "report.md"}')
    return 0


def main(argv: list[str] | None = None) -> int:
    own, _ = split_ros_args(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(own)
    if args.workers < 1:
        parser.error('--workers: must be at least 1')
    if args.limit is not None and args.limit < 1:
        parser.error('--limit: must be at least 1')
    if args.trace_case:
        bad = [c for c in args.trace_case if '/' not in c]
        if bad:
            parser.error(f'--trace-case: expected FAMILY/CASE, got {bad[0]!r}')
    return run_tool(PROG, lambda: compare(args), debug=args.debug)


if __name__ == '__main__':
    sys.exit(main())
