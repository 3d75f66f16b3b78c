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
them). The runs go in chunks to ``--workers`` local processes or to the Dask cluster of
``--scheduler tcp://HOST:PORT``; each finished chunk is written to ``OUT/results.parts`` at once,
so an interrupted comparison keeps what finished and ``--resume`` continues it. Exit codes: 0
done, 1 runtime error (one line), 2 usage error, 130 interrupted.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path as FsPath
from typing import Any

from dpf_control.tools.cli import (
    ChunkProgress,
    ToolError,
    add_debug_flag,
    quiet_library_logs,
    run_tool,
    sigterm_interrupts,
    split_ros_args,
)
from dpf_control.tools.sweep import MAX_WORKERS, bounded, scheduler_address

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
    where = parser.add_mutually_exclusive_group()
    where.add_argument('--workers', type=bounded(int, 1, MAX_WORKERS), default=None,
                       help=f'local processes (default: 2; at most {MAX_WORKERS})')
    where.add_argument('--scheduler', type=scheduler_address, metavar='ADDRESS',
                       help='run on the Dask cluster of this scheduler (tcp://HOST:PORT)')
    parser.add_argument('--tune', type=bounded(int, 1, 1000), default=None, metavar='N',
                        help='tune each controller with N candidate parameter sets on half of '
                             'the cases, score on the other half; writes OUT/tuned.yaml')
    parser.add_argument('--seed', type=bounded(int, 0, 2**32 - 1), default=0,
                        help='seed of --tune (the split and the candidates)')
    parser.add_argument('--out', default='out/compare', help='output folder')
    parser.add_argument('--resume', action='store_true',
                        help='continue the interrupted comparison in OUT (same arguments)')
    parser.add_argument('--trace-case', nargs='+', default=None, metavar='FAMILY/CASE',
                        help='cases whose traces are plotted (default: '
                             + ' '.join(DEFAULT_TRACE_CASES) + ', those that run)')
    parser.add_argument('--no-plots', action='store_true', help='write no figures')
    parser.add_argument('--quiet', action='store_true',
                        help='no progress (a bar on a terminal only) and no summary lines')
    return add_debug_flag(parser)


def compare(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from dpf_control.analysis.benchmark import family_files
    from dpf_control.analysis.chunk_store import ChunkStore, StoreError
    from dpf_control.analysis.compare import load_cases, load_controllers, run_benchmark
    from dpf_control.analysis.executor import ClusterError, WorkerDied, make_executor

    suite = FsPath(args.suite) if args.suite else None
    if suite is not None and not suite.is_dir():
        raise ToolError(f'--suite {suite}: not a folder')
    files = family_files(suite)
    if not files:
        raise ToolError(f'no family files (*.yaml) in {suite}')
    controllers = load_controllers(args.controller_file, args.controllers)
    cases = load_cases(files, args.families, args.limit)
    out = FsPath(args.out)
    store = ChunkStore(out / 'results.parts')
    if store.exists() and not args.resume:
        parser.error(f'{out} holds an interrupted comparison ({store.folder}): --resume '
                     'continues it (with the same arguments); remove that folder to start again')
    if args.resume and not store.exists():
        parser.error(f'--resume: {out} holds no interrupted comparison ({store.folder})')
    out.mkdir(parents=True, exist_ok=True)
    total = len(cases) * len(controllers)
    if args.scheduler:
        quiet_library_logs('distributed', debug=args.debug)
    executor = make_executor(args.scheduler, args.workers)     # ClusterError: exit 1
    where = (f'{executor.slots} worker(s) of {args.scheduler}' if args.scheduler
             else f'{args.workers} worker(s)')
    if args.tune is not None:
        return _tune(args, cases, controllers, out, executor)
    progress = ChunkProgress(sys.stderr, show=not args.quiet)
    try:
        if not args.quiet:
            print(f'{PROG}: {len(cases)} cases x {len(controllers)} controllers = {total} '
                  f'runs, {where}', flush=True)
        t0 = time.monotonic()
        wanted = args.trace_case if args.trace_case is not None else DEFAULT_TRACE_CASES
        try:
            rows, report = run_benchmark(cases, controllers, out, executor=executor,
                                         store=store, progress=progress,
                                         plots=not args.no_plots, trace_cases=wanted)
        except StoreError as err:
            parser.error(f'--resume: {err}')
        except (KeyboardInterrupt, WorkerDied, ClusterError) as err:
            progress.close()
            kept = (f'{progress.last[0]} of {total} runs finished are kept in {store.folder}; '
                    '--resume continues the comparison')
            if not isinstance(err, KeyboardInterrupt):
                raise ToolError(f'{err}; the comparison is incomplete: {kept}') from err
            print(f'{PROG}: stopped: {kept}', file=sys.stderr)
            raise
    finally:
        progress.close()
        executor.close()
    if progress.first is not None and progress.first[0] > 0:
        print(f'{PROG}: {progress.first[0]} of {total} runs taken from the interrupted '
              'comparison', file=sys.stderr)
    (out / 'report.md').write_text(report + '\n', encoding='utf-8')
    if not args.quiet:
        print(f'{PROG}: {len(rows)} runs in {time.monotonic() - t0:.1f} s; '
              f'report: {out / "report.md"}')
    return 0


def _tune(args: argparse.Namespace, cases: list[Any], controllers: list[Any], out: FsPath,
          executor: Any) -> int:
    from dpf_control.analysis.compare import run_all
    from dpf_control.analysis.tune import tune, tuned_yaml

    try:
        results = tune(cases, controllers, args.tune, args.seed,
                       lambda c, k: run_all(c, k, executor=executor))
    finally:
        executor.close()
    (out / 'tuned.yaml').write_text(tuned_yaml(results, args.seed, args.tune), encoding='utf-8')
    if not args.quiet:
        for t in results:
            print(f'{PROG}: {t.name}: train {t.train_default:.3g} -> {t.train_best:.3g}, '
                  f'test {t.test_default:.3g} -> {t.test_best:.3g}: {t.overrides}')
        print(f'{PROG}: tuned sets: {out / "tuned.yaml"}')
    return 0


def main(argv: list[str] | None = None) -> int:
    own, _ = split_ros_args(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(own)
    if args.workers is None:      # not argparse's default: --scheduler excludes a given one
        args.workers = 2
    if args.limit is not None and args.limit < 1:
        parser.error('--limit: must be at least 1')
    if args.trace_case:
        bad = [c for c in args.trace_case if '/' not in c]
        if bad:
            parser.error(f'--trace-case: expected FAMILY/CASE, got {bad[0]!r}')

    def body() -> int:
        with sigterm_interrupts():
            return compare(parser, args)

    return run_tool(PROG, body, debug=args.debug)


if __name__ == '__main__':
    sys.exit(main())
