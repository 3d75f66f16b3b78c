"""``make demo``: reproduce the paper's experiments from recorded bags.

Runs every scenario in ``config/scenarios`` (or those named with ``--only``) on the ROS graph
(simulator and controller nodes in lockstep, recorded to MCAP bags; two runs at a time, each on
its own ROS domain), evaluates each bag with :mod:`dpf_control.tools.evaluate` in the worker
that ran it, regenerates the paper's figures (1, 4, 5, 6, 7; the paper's scenarios run the
paper's law) plus the sensor-noise and mixed-path runs and a "real plant" section (the paper's
law against the robust law on plants with friction, delay, mass error and torque limits), a
"slippery floor" section (:mod:`dpf_control.analysis.slippery`: tight arcs on a floor of mu 0.3
on the package's plant with slip and on MuJoCo; ``--slippery off`` leaves it out), and
writes ``report.md`` to the output folder, whose path it prints. The report ends with a short
benchmark (:func:`benchmark_section`: ``dpf_compare`` on the paper's cases and a few families,
pure core; ``--benchmark none`` leaves it out, as ``--only`` does).

The output folder is replaced on each run, but only when it holds nothing but what the demo
writes (``report.md``, ``bags/``, ``figures/``, ``benchmark/``) and is not the working
directory, one of its parents or the home folder; anything else is refused (exit 2), never
deleted.

Exit codes: 0 done; 2 bad arguments (naming the option); 1 a run or the report failed (one
line, ``--debug`` for the traceback); 130 stopped by Ctrl-C or SIGTERM.
``--ros-args ... [--]`` is passed to the nodes of every run.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path as FsPath
from typing import Any, NamedTuple

import numpy as np

from dpf_control.analysis.evaluation import Evaluation, evaluate
from dpf_control.analysis.metrics import RunSeries
from dpf_control.analysis.resources import config_dir
from dpf_control.tools.cli import (
    add_debug_flag,
    check_ros_args,
    run_namespace,
    run_tool,
    sigterm_interrupts,
    split_ros_args,
)
from dpf_control.tools.evaluate import namespace_arg

PROG = 'dpf_demo'
OUTPUTS = frozenset({'report.md', 'bags', 'figures', 'benchmark'})
"""What the demo writes into its output folder (and so may replace)."""
MAX_WORKERS = 16

# (figure id, caption, scenario, variants, plot to show)
FIGURES = [
    ('fig1a', 'Fig. 1(a): trajectory tracking, path of P_o for three desired speeds',
     'paper_3_2_line', ['tt_a', 'tt_b', 'tt_c'], 'path'),
    ('fig1b', 'Fig. 1(b): path following, path of P_o for three desired speeds',
     'paper_3_2_line', ['pf_a', 'pf_b', 'pf_c'], 'path'),
    ('fig4', 'Fig. 4: motion of the reference point, trajectory tracking vs path following '
     '(case C, 1.414 m/s)', 'paper_3_2_line', ['tt_c', 'pf_c'], 'path'),
    ('fig5', 'Fig. 5: forward speed of P_o, trajectory tracking vs path following (case C)',
     'paper_3_2_line', ['tt_c', 'pf_c'], 'speed'),
    ('fig5_back', 'Fig. 5, starting with the heading opposite the line: the tracker stops and '
     'goes, path following does not', 'paper_3_2_line', ['tt_c_back', 'pf_c_back'], 'speed'),
    ('fig6a', 'Fig. 6(a): circle, initial speed 5 m/s, several initial headings (deg), '
     'including the singular -26.6 and 153.4', 'paper_3_3_1_circle',
     ['h-90', 'h-26.6', 'h0', 'h45', 'h90', 'h153.4'], 'path'),
    ('fig6b', 'Fig. 6(b): circle, heading 0, several initial speeds (m/s)',
     'paper_3_3_1_circle', ['v0', 'v1', 'v2.5', 'h0'], 'path'),
    ('fig7a', 'Fig. 7(a): line, plant masses x2 and x0.5 of the model', 'paper_3_3_2_mass_error',
     ['line_x2', 'line_x0.5'], 'cross_track'),
    ('fig7b', 'Fig. 7(b): circle, plant masses x2 and x0.5 of the model: a small constant '
     'offset', 'paper_3_3_2_mass_error', ['circle_x2', 'circle_x0.5'], 'cross_track'),
    ('fig7b_path', 'Fig. 7(b): the same, paths', 'paper_3_3_2_mass_error',
     ['circle_x2', 'circle_x0.5'], 'path'),
    ('noise', 'Sensor noise: cross-track error on the line', 'sensor_noise',
     ['none', 'low', 'high'], 'cross_track'),
    ('mixed', 'Mixed path of lines and arcs, stopped at its end', 'mixed_path', ['mixed_path'],
     'path'),
    ('mixed_speed', 'Mixed path: forward speed (schedule 1.0 then 1.5 m/s, stop at the end)',
     'mixed_path', ['mixed_path'], 'speed'),
    ('real_friction', 'Real plant: mixed path with unmodelled friction (0.3 N m s/rad + 1 N m), '
     'one period of delay, paper vs robust law: cross-track error',
     'real_plant_friction', ['paper', 'robust'], 'cross_track'),
    ('real_friction_speed', 'Real plant: the same, forward speed', 'real_plant_friction',
     ['paper', 'robust'], 'speed'),
    ('real_mass_circle', 'Real plant: the circle of Fig. 7(b), masses x2, paper vs robust law '
     '(the offset goes)', 'real_plant_mass_circle', ['paper', 'robust'], 'cross_track'),
    ('real_tight_arcs', 'Real plant: arcs of R = 0.6 m at 2 m/s with 20 N m motors, paper vs '
     'robust law', 'real_plant_tight_arcs', ['paper', 'robust'], 'path'),
]
REAL_PLANT = ('real_plant_friction', 'real_plant_mass_circle', 'real_plant_tight_arcs')
"""The scenarios of the report's "real plant" section (paper law vs robust law)."""

_DOMAIN = None


class DemoRun(NamedTuple):
    """One run of the demo, recorded and evaluated."""

    scenario: str
    name: str
    bag: str
    wall_time: float
    sim_time: float
    messages: int
    lost: int
    evaluation: Evaluation


_STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}


def _init_worker(counter: Any, base: int) -> None:
    """A worker's ROS domain; Ctrl-C is left to the parent, which terminates the workers.

    Workers start with SIGINT and SIGTERM blocked (:func:`_pool`), so none arrives before this.
    """
    global _DOMAIN
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOP_SIGNALS)
    with counter.get_lock():
        _DOMAIN = base + counter.value
        counter.value += 1


def _run_one(task: tuple[str, str, str, list[str], str]) -> DemoRun:
    """Run one variant to its bag and evaluate the bag (in a worker)."""
    from dpf_control.analysis.scenario import load_runs
    from dpf_control.ros.runner import run_scenario

    scenario_file, variant, bag, ros_args, namespace = task
    run = next(r for r in load_runs(scenario_file) if r.name == variant)
    result = run_scenario(run, bag, domain_id=_DOMAIN, ros_args=ros_args, namespace=namespace)
    evaluation = evaluate([bag], names=[run.name], L=run.L, d=run.robot.d, b=run.robot.b,
                          r=run.robot.r, namespace=namespace)[0]
    return DemoRun(run.scenario, run.name, bag, result.wall_time, result.sim_time,
                   result.record.bag.message_count,
                   result.record.dropped + result.lost_odometry, evaluation)


def _plot_one(task: tuple[str, list[tuple[str, RunSeries]], str]) -> dict[str, FsPath]:
    from dpf_control.analysis.plots import plot_runs

    fig_id, runs, fig_dir = task
    return plot_runs(runs, FsPath(fig_dir), prefix=f'{fig_id}_')


def scenario_files(only: Sequence[str] = ()) -> list[FsPath]:
    """The shipped scenario files, or those named in ``only`` (``ValueError`` if unknown)."""
    files = {f.stem: f for f in (config_dir() / 'scenarios').glob('*.yaml')}
    unknown = sorted(set(only) - set(files))
    if unknown:
        raise ValueError(f'unknown scenario(s) {", ".join(unknown)}; the shipped ones are '
                         f'{", ".join(sorted(files))}')
    return [files[name] for name in sorted(files) if not only or name in only]


def run_all(out: FsPath, pool: Any, files: Sequence[FsPath],
            ros_args: Sequence[str] = (), namespace: str = '/') -> list[DemoRun]:
    """Run and evaluate every variant of the scenario ``files`` into ``out/bags``, the robot
    in ``namespace`` (its topics ``<namespace>/odom`` ... in the bags)."""
    from dpf_control.analysis.scenario import load_runs

    runs = [(file, run) for file in files for run in load_runs(file)]
    # longest first keeps both workers busy to the end
    runs.sort(key=lambda fr: -fr[1].duration)
    tasks = [(os.fspath(file), run.name, os.fspath(out / 'bags' / run.scenario / run.name),
              list(ros_args), namespace) for file, run in runs]
    (out / 'bags').mkdir(parents=True, exist_ok=True)
    results = []
    for i, res in enumerate(pool.imap_unordered(_run_one, tasks), 1):
        print(f'  [{i:2d}/{len(tasks)}] {res.scenario}/{res.name}: {res.sim_time:.1f} s '
              f'simulated in {res.wall_time:.2f} s, {res.messages} messages, {res.lost} lost',
              flush=True)
        results.append(res)
    return results


def real_plant_table(results: Sequence[DemoRun]) -> list[str]:
    """The "real plant" section: per scenario and law, the targets of the robust law
    (:func:`dpf_control.analysis.plant_study.path_metrics`: largest ``|h|`` within 3 s of an arc
    transition and on the steady parts, steady speed error, after the first convergence within
    5 mm), the final ``|h|`` and the peak torque."""
    import math

    from dpf_control.analysis.plant_study import path_metrics

    lines = ['## Real plant: the paper\'s law against the robust law', '',
             'Same plants, same paths; `paper` is the exact law of the paper, `robust` the '
             'default (`adaptive_dob`). `|h|` of `P_l` after its first convergence within 5 mm '
             '(`nan`: never within 5 mm; `-`: no arc transition); the robust law\'s targets: '
             '< 50 mm at transitions, < 5 mm steady, speed error < 1 %.', '',
             '| scenario | law | transitions max (mm) | steady max (mm) | speed error (%) | '
             'mean v / v_d after 10 s | final (mm) | peak torque (N m) |',
             '|---|---|---|---|---|---|---|---|']
    order = {name: i for i, name in enumerate(REAL_PLANT)}
    for res in sorted(results, key=lambda r: (order[r.scenario], r.name)):
        series, m = res.evaluation.series, res.evaluation.metrics
        v_d = series.v_d[np.isfinite(series.v_d)]
        target = float(v_d[-1]) if v_d.size else math.nan
        pm = path_metrics(series.path, series, target, e=series.d + series.L,
                          speed_change=0.0, stops=bool(series.v[-1] < 0.5 * target))
        trans = '-' if len(series.path.segments) < 2 else f"{1000 * pm['transition_peak']:.1f}"
        cruise = (series.t > 10.0) & (series.segment < len(series.path.segments) - 1) \
            if series.v[-1] < 0.5 * target else series.t > 10.0
        ratio = float(np.mean(series.v[cruise])) / target if cruise.any() else math.nan
        lines.append(f"| {res.scenario} | {res.name} | {trans} | "
                     f"{1000 * pm['steady_peak']:.1f} | {100 * pm['speed_error']:.2f} | "
                     f'{ratio:.2f} | {1000 * m.cte_final:.1f} | {m.torque_peak:.1f} |')
    return [*lines, '']


def write_report(out: FsPath, results: Sequence[DemoRun], wall: float, pool: Any,
                 files: Sequence[FsPath],
                 benchmark: dict[str, int | None] | None = None, slippery: bool = False
                 ) -> FsPath:
    """``out/report.md``: a metrics table per scenario and the figures (drawn in ``pool``),
    with ``slippery`` the "slippery floor" section (:mod:`dpf_control.analysis.slippery`, run
    in ``pool``)."""
    from dpf_control.analysis.metrics import format_table
    from dpf_control.analysis.scenario import load_runs

    by_scenario: dict[str, list[DemoRun]] = {}
    for res in results:
        by_scenario.setdefault(res.scenario, []).append(res)
    evaluations = {(res.scenario, res.name): res.evaluation for res in results}
    lines = ['# dpf_control demo: the paper\'s experiments, reproduced from recorded bags', '',
             f'{len(results)} closed-loop runs (simulator and controller nodes in lockstep, '
             f'recorded to MCAP), run and evaluated in {wall:.1f} s of wall time. Bags under '
             f'`bags/`.', '']
    for file in files:
        runs = load_runs(file)
        scenario = runs[0].scenario
        order = [r.name for r in runs]
        evs = [res.evaluation for res in sorted(by_scenario.get(scenario, []),
                                                 key=lambda res: order.index(res.name))]
        lines += [f'## {scenario}', '', runs[0].description, '',
                  format_table([(e.name, e.metrics) for e in evs], markdown=True), '']
    real = [res for res in results if res.scenario in REAL_PLANT]
    if real:
        lines += real_plant_table(real)
    lines += ['## Figures', '']
    fig_dir = out / 'figures'
    figures = [(fig_id, caption, kind, [(v, evaluations[(scenario, v)].series)
                                         for v in variants if (scenario, v) in evaluations])
               for fig_id, caption, scenario, variants, kind in FIGURES]
    figures = [f for f in figures if f[3]]
    drawn = pool.map(_plot_one, [(fig_id, runs, os.fspath(fig_dir))
                                 for fig_id, _, _, runs in figures])
    for (fig_id, caption, kind, _), pngs in zip(figures, drawn, strict=True):
        rel = pngs[kind].relative_to(out)
        lines += [f'### {caption}', '', f'![{fig_id}]({rel.as_posix()})', '']
    if slippery:
        from dpf_control.analysis import slippery as floor

        floor_runs = floor.run_all(pool.map)
        lines += floor.section(floor_runs, fig_dir / 'slippery_floor.png',
                               'figures/slippery_floor.png')
    lines += benchmark_section(out, pool, benchmark)
    report = out / 'report.md'
    report.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    return report


BENCHMARK_FAMILIES = {'paper': None, 'mixed_turns': 3, 'off_path': 4, 'tight_arcs': 3}
"""The short benchmark of the demo: family -> cases (``None``: all)."""
SCALAR_CASES = 2
"""A controller without a batch core (MPPI: the scalar core, about 0.16 s of CPU per simulated
second) runs on this many of the short benchmark's cases only: the shortest, of different
families (the others run every case on the batch core)."""


def scalar_cases(cases: Sequence[Any], count: int = SCALAR_CASES) -> list[str]:
    """``FAMILY/CASE`` keys of the ``count`` shortest ``cases``, one a family at most."""
    keys: list[str] = []
    families: set[str] = set()
    for case in sorted(cases, key=lambda c: c.run.duration):
        if case.family not in families and len(keys) < count:
            families.add(case.family)
            keys.append(f'{case.family}/{case.name}')
    return keys


def benchmark_section(out: FsPath, pool: Any, families: dict[str, int | None] | None,
                      ) -> list[str]:
    """Report lines of ``dpf_compare`` on a few ``families`` (the velocity-level peers and the
    dynamic laws on the pure core), with its CSV and figures under ``out/benchmark``."""
    if not families:
        return []
    from dpf_control.analysis.benchmark import family_files
    from dpf_control.analysis.compare import (
        batchable,
        load_cases,
        load_controllers,
        run_benchmark,
    )

    files = family_files()
    cases = [case for family, limit in families.items()
             for case in load_cases(files, [family], limit)]
    controllers = load_controllers()
    trace_case = next((c for c in cases if c.family == 'off_path'), cases[0])
    short = scalar_cases(cases)
    only = {c.name: short for c in controllers if not batchable(cases[0], c)}
    _, text = run_benchmark(cases, controllers, out / 'benchmark', workers=1, pool=pool,
                            trace_cases=[f'{trace_case.family}/{trace_case.name}'],
                            prefix='benchmark/', level=2, only=only,
                            title='Benchmark (short): the dynamic laws and their velocity-level '
                            'peers')
    lines = [text, '']
    if only:
        lines += [f'{", ".join(sorted(only))} (no batch core: the scalar core) on '
                  f'{", ".join(short)} only.', '']
    return [*lines, 'The full suite: `dpf_compare` (README, "Baselines and benchmark").', '']
def replaceable(out: FsPath) -> str | None:
    """Why the existing folder ``out`` must not be replaced, or ``None`` when it may be."""
    target = out.resolve()
    cwd = FsPath.cwd().resolve()
    if out.is_symlink():
        return f'{out} is a symbolic link'
    if target in {cwd, *cwd.parents, FsPath.home().resolve()}:
        return f'{out} is the working directory, one of its parents or the home folder'
    if not target.is_dir():
        return f'{out} exists and is not a folder'
    extra = sorted(e.name for e in target.iterdir() if e.name not in OUTPUTS)
    if extra:
        shown = ', '.join(extra[:3]) + (', ...' if len(extra) > 3 else '')
        return (f'{out} holds more than a demo output ({shown}); choose another --out or '
                'remove it yourself')
    return None


def workers_count(text: str) -> int:
    """An argparse ``type``: an integer in ``[1, MAX_WORKERS]``."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not an integer') from None
    if not 1 <= value <= MAX_WORKERS:
        raise argparse.ArgumentTypeError(f'must be in [1, {MAX_WORKERS}], got {value}')
    return value


def main(argv: list[str] | None = None) -> int:
    own, ros_args = split_ros_args(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.splitlines()[0],
                                     epilog='ROS arguments: --ros-args ... [--] (passed to '
                                     'the nodes of every run).')
    parser.add_argument('--out', default='out/demo', help='output folder (default: out/demo; '
                        'replaced only if it holds just a previous demo output)')
    parser.add_argument('--workers', type=workers_count, default=2,
                        help='runs at a time (default: 2)')
    parser.add_argument('--only', nargs='+', default=[], metavar='SCENARIO',
                        help='run only these shipped scenarios (file names without .yaml)')
    parser.add_argument('--benchmark', choices=('short', 'none'), default=None,
                        help='add the short benchmark of the peers (default: short, none '
                             'with --only)')
    parser.add_argument('--slippery', choices=('on', 'off'), default=None,
                        help='add the slippery-floor section (tight arcs on mu 0.3, the '
                             'package\'s plant with slip and MuJoCo; default: on, off with '
                             '--only)')
    parser.add_argument('--namespace', type=namespace_arg, default=None, metavar='NS',
                        help="the robot's namespace in every run (default: that of a "
                             '--ros-args -r __ns:=NS, else none, /)')
    add_debug_flag(parser)
    args = parser.parse_args(own)
    check_ros_args(parser, ros_args)
    benchmark = args.benchmark or ('none' if args.only else 'short')
    slippery = (args.slippery or ('off' if args.only else 'on')) == 'on'
    try:
        files = scenario_files(args.only)
    except ValueError as err:
        parser.error(f'argument --only: {err}')
    out = FsPath(args.out)
    if out.exists() or out.is_symlink():
        reason = replaceable(out)
        if reason is not None:
            parser.error(f'argument --out: {reason}')

    def body() -> int:
        with sigterm_interrupts():
            return run_demo(out.resolve(), args.workers, files, ros_args,
                            BENCHMARK_FAMILIES if benchmark == 'short' else None,
                            namespace=namespace, slippery=slippery)

    namespace = run_namespace(parser, args.namespace, ros_args)
    return run_tool(PROG, body, debug=args.debug)


def run_demo(out: FsPath, workers: int, files: Sequence[FsPath], ros_args: Sequence[str],
             benchmark: dict[str, int | None] | None = None, *, namespace: str = '/',
             slippery: bool = False) -> int:
    """Replace ``out`` by the runs of ``files``, their report and figures, the slippery-floor
    section with ``slippery``, and the short benchmark of ``benchmark``'s families (none when
    ``None``)."""
    if out.exists():
        import shutil

        shutil.rmtree(out)
    out.mkdir(parents=True)
    t0 = time.monotonic()
    print(f'dpf_control demo: running the shipped scenarios into {out}', flush=True)
    base = int(os.environ.get('DPF_DOMAIN_BASE', 1 + (os.getpid() % 100) * 2))
    ctx = mp.get_context('spawn')
    counter = ctx.Value('i', 0)
    held = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)   # until the pool exists
    try:
        pool = ctx.Pool(workers, initializer=_init_worker, initargs=(counter, base))
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, held)
    with pool:
        results = run_all(out, pool, files, ros_args, namespace)
        runs_wall = time.monotonic() - t0
        report = write_report(out, results, runs_wall, pool, files, benchmark, slippery)
    print(f'runs and their evaluation: {runs_wall:.1f} s; report and figures: '
          f'{time.monotonic() - t0 - runs_wall:.1f} s')
    print(f'report: {report}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
