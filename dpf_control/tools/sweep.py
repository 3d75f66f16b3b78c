"""``dpf_sweep``: sweep closed-loop runs on the batch core (no ROS graph), write a table and maps.

Examples::

    # the paper's circle (section 3.3.1): P_l starts at (30, 15); headings x initial speeds
    dpf_sweep --place reference --set x=30 y=15 desired_speed=1.414 \\
        --grid heading_deg=-180:180:10 initial_speed=0:5:0.5
    # 10,000 random runs on a line, with mass errors
    dpf_sweep --path "start 0 0 45; line 60" --random 10000 \\
        --range heading_deg=-180:180 m_c_factor=0.5:2 --set x=0.8 y=0.2

    # the same on the Dask cluster of a scheduler (README, "Running on a cluster")
    dpf_sweep --scheduler tcp://HOST:8786 --random 100000 --range heading_deg=-180:180

Writes ``OUT/sweep.csv`` (``--parquet``: also ``OUT/sweep.parquet``) and heat maps
``OUT/heatmap_{converge_time,peak_torque,failed}.png`` over two axes (``--plot X Y``; default
the first two swept parameters). Parameters and result columns: :mod:`dpf_control.analysis.sweep`.

Before it starts it prints how long the sweep should take; it refuses sweeps beyond the limits of
:mod:`dpf_control.analysis.sweep` (a million runs, 1e10 control steps, periods 1e-4 .. 0.1 s) and
options out of range, with the reason.

The chunks run on ``--workers`` local processes or on the cluster of ``--scheduler``; each
finished chunk is in ``OUT/sweep.parts`` at once (one Parquet file), so a stopped sweep keeps
what finished and ``--resume`` (the same arguments) runs only the other chunks. A progress bar
(runs, runs/s, time left, chunks) is shown on a terminal only.

Exit codes: 0 done; 2 bad arguments (the message names the option); 1 a failure while running
or writing (one line, ``--debug`` for the traceback; a dead worker or a lost scheduler says how
many runs are kept); 130 stopped by Ctrl-C or SIGTERM (the local worker processes are
terminated; the finished chunks are kept, no table is written).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from dpf_control.core import validate
from dpf_control.core.errors import PathError
from dpf_control.core.law.controller import ControllerConfig
from dpf_control.core.loop.batch import BATCH_MODES
from dpf_control.tools.cli import add_debug_flag, run_tool, sigterm_interrupts, split_ros_args

if TYPE_CHECKING:
    from dpf_control.analysis.chunk_store import ChunkStore
    from dpf_control.analysis.sweep import SweepSpec

DEFAULT_PATH = 'start 20 10 0; arc 10 360'
"""The paper's circle: centre (20, 20), radius 10, counter-clockwise (section 3.3.1), starting
at its bottom so that from the paper's start (P_l at (30, 15)) most of the lap lies ahead."""
MAX_RUNS = 1_000_000
"""As :data:`dpf_control.analysis.sweep.MAX_RUNS` (kept here so that parsing needs no numpy
import)."""
MAX_WORKERS = 64
MAX_CHUNK = 100_000


def _number(text: str, what: str) -> float:
    """A finite number (:func:`dpf_control.core.validate.number`) as argparse reports errors."""
    return validate.number(text, what, error=argparse.ArgumentTypeError)


def bounded(kind: type, low: float | None, high: float | None, unit: str = '',
            low_open: bool = False) -> Callable[[str], float | int]:
    """An argparse ``type``: a finite ``kind`` in ``[low, high]`` (``(low, high]``)."""
    def convert(text: str) -> float | int:
        try:
            value = kind(text)
        except ValueError:
            what = 'an integer' if kind is int else 'a number'
            raise argparse.ArgumentTypeError(f'{text!r} is not {what}') from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f'{text!r} is not finite')
        too_low = low is not None and (value <= low if low_open else value < low)
        if too_low or (high is not None and value > high):
            lo = '(' if low_open else '['

            def fmt(bound: float | None) -> str:
                return f'{bound:g}' if kind is float else str(bound)
            span = (f'in {lo}{fmt(low)}, {fmt(high)}]' if low is not None and high is not None
                    else f'>= {fmt(low)}' if low is not None else f'<= {fmt(high)}')
            raise argparse.ArgumentTypeError(f'must be {span}{unit}, got {text}')
        return value
    convert.__name__ = kind.__name__
    return convert
def scheduler_address(text: str) -> str:
    """An argparse ``type``: ``tcp://HOST:PORT`` (:func:`dpf_control.analysis.executor.
    check_address`)."""
    from dpf_control.analysis.executor import check_address

    try:
        return check_address(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _value(name: str, text: str, what: str) -> float:
    """A number; for ``law`` also a law's name (its index in ``robust.LAWS``)."""
    if name == 'law':
        from dpf_control.core.law.robust import LAWS
        if text in LAWS:
            return float(LAWS.index(text))
        try:
            float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f'{what}: {text!r} is not a law ({", ".join(LAWS)}) or its index') from None
    return _number(text, what)


def _split(item: str) -> tuple[str, str]:
    from dpf_control.analysis.sweep import PARAMETERS

    name, sep, value = item.partition('=')
    if not sep or not name or not value:
        raise argparse.ArgumentTypeError(f'{item!r}: expected NAME=VALUE')
    if name not in PARAMETERS:
        raise argparse.ArgumentTypeError(f'{item!r}: unknown parameter {name!r}; known: '
                                         + ', '.join(PARAMETERS))
    return name, value


def parse_axis(item: str) -> tuple[str, list[float]]:
    """``NAME=START:STOP:STEP`` (STOP included), ``NAME=V1,V2,...`` or ``NAME=V``."""
    name, text = _split(item)
    if ':' in text:
        parts = text.split(':')
        if len(parts) != 3:
            raise argparse.ArgumentTypeError(f'{item!r}: expected {name}=START:STOP:STEP')
        start, stop, step = (_number(p, item) for p in parts)
        if step <= 0.0 or stop < start:
            raise argparse.ArgumentTypeError(f'{item!r}: need STEP > 0 and STOP >= START')
        count = math.floor((stop - start) / step + 1e-9) + 1
        if count > MAX_RUNS:
            raise argparse.ArgumentTypeError(f'{item!r}: {count} values is too many')
        return name, [start + k * step for k in range(count)]
    return name, [_value(name, v, item) for v in text.split(',')]


def parse_range(item: str) -> tuple[str, tuple[float, float]]:
    """``NAME=LOW:HIGH``."""
    name, text = _split(item)
    parts = text.split(':')
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f'{item!r}: expected {name}=LOW:HIGH')
    low, high = (_number(p, item) for p in parts)
    if high < low:
        raise argparse.ArgumentTypeError(f'{item!r}: need LOW <= HIGH')
    return name, (low, high)


def parse_value(item: str) -> tuple[str, float]:
    """``NAME=VALUE``."""
    name, text = _split(item)
    return name, _value(name, text, item)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='dpf_sweep', description='Sweep closed-loop runs on the batch core (no ROS).',
        epilog='Parameters: x y heading_deg initial_speed desired_speed k_p k_d k_v L '
               'm_c_factor m_w_factor model_m_c_factor model_m_w_factor noise_position '
               'noise_yaw wheel_friction coulomb_friction command_delay payload_mass payload_x '
               'payload_y law (a name: paper, integral, dob, adaptive, adaptive_dob; or its '
               'index) (see dpf_control.analysis.sweep).')
    where = parser.add_mutually_exclusive_group()
    where.add_argument('--path', metavar='SPEC', help='path spec text, e.g. "start 0 0 0; line '
                       f'20; arc 5 90" (default: the paper\'s circle "{DEFAULT_PATH}")')
    where.add_argument('--path-file', metavar='FILE', help='path file (YAML or spec text)')
    runs = parser.add_mutually_exclusive_group()
    runs.add_argument('--grid', nargs='+', action='extend', type=parse_axis, default=[],
                      metavar='AXIS',
                      help='grid axes NAME=START:STOP:STEP (stop included) or NAME=V1,V2,..')
    runs.add_argument('--random', type=bounded(int, 1, MAX_RUNS), metavar='N',
                      help='N runs sampled uniformly in the --range ranges')
    parser.add_argument('--range', nargs='+', action='extend', type=parse_range, default=[],
                        dest='ranges', metavar='RANGE', help='NAME=LOW:HIGH for --random')
    parser.add_argument('--set', nargs='+', action='extend', type=parse_value, default=[],
                        dest='fixed', metavar='NAME=VALUE', help='fixed parameter values')
    parser.add_argument('--place', choices=('base', 'reference'), default='base',
                        help='x, y place base_link (default) or the reference point P_l')
    parser.add_argument('--mode', choices=BATCH_MODES, default='path_following',
                        help='the controller (default: path_following; every mode with a '
                        'batch core)')
    parser.add_argument('--no-stop', action='store_true', help='do not stop at the path end')
    parser.add_argument('--duration', type=bounded(float, 0.0, 3600.0, ' s', low_open=True),
                        default=20.0, help='simulated s (20; at most 3600)')
    parser.add_argument('--period', type=bounded(float, 1e-4, 0.1, ' s'), default=0.01,
                        help='control period s (0.01; 1e-4 .. 0.1)')
    parser.add_argument('--substeps', type=bounded(int, 1, 100), default=1,
                        help='RK4 steps per period (1; at most 100)')
    parser.add_argument('--tolerance', type=bounded(float, 0.0, 1e3, ' m', low_open=True),
                        default=0.05, help='converged when |h_1| stays below this (m, 0.05)')
    parser.add_argument('--hold', type=bounded(float, 0.0, 3600.0, ' s'), default=0.0,
                        help='and has done so for at least this long at the end (s, 0)')
    parser.add_argument('--seed', type=bounded(int, 0, 2**32 - 1), default=0,
                        help='random sample and noise seed')
    where_runs = parser.add_mutually_exclusive_group()
    where_runs.add_argument('--workers', type=bounded(int, 1, MAX_WORKERS), default=None,
                            help='local processes (default: 2)')
    where_runs.add_argument('--scheduler', type=scheduler_address, metavar='ADDRESS',
                            help='run the chunks on the Dask cluster of this scheduler '
                                 '(tcp://HOST:PORT; see the README, "Running on a cluster")')
    parser.add_argument('--chunk', type=bounded(int, 1, MAX_CHUNK), default=1000,
                        help='runs per batch (1000)')
    parser.add_argument('--out', default='out/sweep', help='output folder (out/sweep); '
                        'finished chunks go to OUT/sweep.parts until the sweep is done')
    parser.add_argument('--resume', action='store_true',
                        help='continue the interrupted sweep in OUT (the same arguments; its '
                             'finished chunks are not run again)')
    parser.add_argument('--parquet', action='store_true', help='also write sweep.parquet')
    plot = parser.add_mutually_exclusive_group()
    plot.add_argument('--plot', nargs=2, metavar=('X', 'Y'), help='heat map axes')
    plot.add_argument('--no-plot', action='store_true', help='write no figures')
    parser.add_argument('--quiet', action='store_true',
                        help='no estimate and no progress bar on stderr (the bar is shown on '
                             'a terminal only)')
    return add_debug_flag(parser)


def format_seconds(seconds: float) -> str:
    """``12 s``, ``3.5 min``, ``2.1 h``."""
    if seconds < 90.0:
        return f'{seconds:.2g} s' if seconds < 10.0 else f'{seconds:.0f} s'
    if seconds < 5400.0:
        return f'{seconds / 60.0:.1f} min'
    return f'{seconds / 3600.0:.1f} h'


def main(argv: list[str] | None = None) -> int:
    own, _ros_args = split_ros_args(sys.argv[1:] if argv is None else argv)  # no node here
    parser = build_parser()
    args = parser.parse_args(own)
    if args.workers is None:      # not argparse's default: --scheduler excludes a given one
        args.workers = min(2, os.cpu_count() or 1)

    def body() -> int:
        with sigterm_interrupts():
            return sweep_main(parser, args)

    return run_tool('dpf_sweep', body, debug=args.debug)


def sweep_main(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from dpf_control.analysis import sweep
    from dpf_control.core.paths.pathspec import load_path_file, parse_spec_text

    if args.ranges and args.random is None:
        parser.error('--range needs --random N')
    if args.random is not None and not args.ranges:
        parser.error('--random needs at least one --range NAME=LOW:HIGH')
    swept = [name for name, _ in args.grid] + [name for name, _ in args.ranges]
    fixed = dict(args.fixed)
    given = [name for name, _ in args.fixed] + swept
    for names, what in ((swept, 'swept'), (given, 'given')):
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            parser.error(f'parameter(s) {repeated} {what} more than once')
    count = math.prod(len(v) for _, v in args.grid) if args.grid else (args.random or 1)
    steps = round(args.duration / args.period)
    if steps > sweep.MAX_STEPS:
        parser.error(f'--duration {args.duration:g} at --period {args.period:g} is {steps} '
                     f'steps per run; at most {sweep.MAX_STEPS}')
    if args.hold > args.duration:
        parser.error(f'--hold {args.hold:g} is longer than --duration {args.duration:g}')
    try:
        sweep.check_size(count, steps)
    except sweep.SweepError as err:
        parser.error(f'{"--grid" if args.grid else "--random"}: {err}')
    if args.plot and (args.plot[0] not in swept or args.plot[1] not in swept
                      or args.plot[0] == args.plot[1]):
        parser.error(f'--plot needs two different swept parameters, got {args.plot}')
    if args.parquet:
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            parser.error('--parquet needs pyarrow, which is not installed')
    from dpf_control.analysis.chunk_store import ChunkStore, StoreError

    store = ChunkStore(os.path.join(args.out, 'sweep.parts'))
    if store.exists() and not args.resume:
        parser.error(f'{args.out} holds an interrupted sweep ({store.folder}): --resume '
                     'continues it (with the same arguments); remove that folder to start again')
    if args.resume and not store.exists():
        parser.error(f'--resume: {args.out} holds no interrupted sweep ({store.folder})')
    try:
        path = (load_path_file(args.path_file) if args.path_file
                else parse_spec_text(args.path or DEFAULT_PATH))
        config = ControllerConfig(mode=args.mode, stop_at_end=not args.no_stop)
        spec = sweep.SweepSpec(path=path, config=config, duration=args.duration,
                               period=args.period, substeps=args.substeps, place=args.place,
                               tolerance=args.tolerance, hold=args.hold, seed=args.seed)
        runs: dict[str, Any] = {}
        if args.grid:
            runs.update(sweep.grid(dict(args.grid)))
        elif args.random is not None:
            runs.update(sweep.random_sample(dict(args.ranges), args.random, args.seed))
        n = len(next(iter(runs.values()))) if runs else 1
        for name, value in fixed.items():
            runs[name] = [value] * n
        os.makedirs(args.out, exist_ok=True)        # fail before the work, not after it
        table, wall, workers, taken = run(args, spec, runs, store, n, steps)
    except (sweep.SweepError, PathError, StoreError) as err:
        if isinstance(err, PathError) and isinstance(err.__cause__, OSError):
            raise                                   # an unreadable file: exit 1
        parser.error(f'--resume: {err}' if isinstance(err, StoreError) else str(err))
    written = [os.path.join(args.out, 'sweep.csv')]
    sweep.write_csv(table, written[0])
    if args.parquet:
        written.append(os.path.join(args.out, 'sweep.parquet'))
        sweep.write_parquet(table, written[-1])
    store.remove()                                  # the table holds every chunk now
    axes = args.plot or [name for name in swept if len(set(table[name].tolist())) > 1][:2]
    if axes and not args.no_plot:
        from dpf_control.analysis.sweep_plots import plot_sweep

        written += plot_sweep(table, axes[0], axes[1] if len(axes) > 1 else None, args.out,
                              scatter=args.random is not None)
    failed = int(table['failed'].sum())
    ran = n - taken
    earlier = f' ({taken} taken from the interrupted sweep)' if taken else ''
    print(f'{n} runs of {args.duration:g} s at {args.period:g} s{earlier}: {ran} in {wall:.1f} s '
          f'({ran / wall:.0f} runs/s, {ran * (steps + 1) / wall / 1e6:.2f} M control steps/s, '
          f'{workers}); failed: {failed}')
    for name in written:
        print(name)
    return 0


def run(args: argparse.Namespace, spec: SweepSpec, runs: dict, store: ChunkStore, n: int,
        steps: int) -> tuple[dict, float, str, int]:
    """Run the sweep on the executor the arguments name: the table, its wall time, where it
    ran and how many runs were taken from the store. An interruption, a dead worker or a lost
    scheduler says what is kept in the store."""
    from dpf_control.analysis import sweep
    from dpf_control.analysis.executor import ClusterError, WorkerDied, make_executor
    from dpf_control.tools.cli import ChunkProgress, ToolError, quiet_library_logs

    if args.scheduler:
        quiet_library_logs('distributed', debug=args.debug)
    executor = make_executor(args.scheduler, args.workers)   # ClusterError: exit 1
    progress = ChunkProgress(sys.stderr, show=not args.quiet)
    where = (f'{executor.slots} worker(s) of {args.scheduler}' if args.scheduler
             else f'{args.workers} worker(s)')
    try:
        if not args.quiet:
            estimate = sweep.estimate_seconds(n, steps, executor.slots,
                                              local=not args.scheduler)
            print(f'dpf_sweep: {n} runs x {steps} steps, about {format_seconds(estimate)} with '
                  f'{where}{"" if args.scheduler else " on free cores"} (Ctrl-C stops)',
                  file=sys.stderr)
        start = time.perf_counter()
        table = sweep.run_sweep(spec, runs, chunk=args.chunk, executor=executor, store=store,
                                progress=progress)
        wall = time.perf_counter() - start
    except (KeyboardInterrupt, WorkerDied, ClusterError) as err:
        progress.close()
        kept = (f'{progress.last[0]} of {n} runs finished are kept in {store.folder}; '
                '--resume continues the sweep')
        if not isinstance(err, KeyboardInterrupt):
            raise ToolError(f'{err}; the sweep is incomplete: {kept}') from err
        print(f'dpf_sweep: stopped: {kept}', file=sys.stderr)
        raise
    finally:
        progress.close()
        executor.close()
    taken = progress.first[0] if progress.first is not None else 0
    if taken:
        print(f'dpf_sweep: {taken} of {n} runs taken from the interrupted sweep',
              file=sys.stderr)
    return table, wall, where, taken


if __name__ == '__main__':
    sys.exit(main())
