"""``make demo``: reproduce the paper's experiments from recorded bags.

Runs every scenario in ``config/scenarios`` on the ROS graph (simulator and controller nodes
in lockstep, recorded to MCAP bags; two runs at a time, each on its own ROS domain), evaluates
the bags with :mod:`dpf_control.tools.eval_cli`, regenerates the paper's figures (1, 4, 5, 6,
7) plus the sensor-noise and mixed-path runs, and writes ``report.md`` to the output folder,
whose path it prints.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import sys
import time
from pathlib import Path as FsPath

from dpf_control.resources import config_dir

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
]

_DOMAIN = None


def _init_worker(counter, base: int) -> None:  # type: ignore[no-untyped-def]
    global _DOMAIN
    with counter.get_lock():
        _DOMAIN = base + counter.value
        counter.value += 1


def _run_one(task: tuple[str, str, str]) -> tuple[str, str, str, float, float, int, int]:
    from dpf_control.runner import run_scenario
    from dpf_control.scenario import load_runs

    scenario_file, variant, bag = task
    run = next(r for r in load_runs(scenario_file) if r.name == variant)
    result = run_scenario(run, bag, domain_id=_DOMAIN)
    return (run.scenario, run.name, bag, result.wall_time, result.sim_time,
            result.record.bag.message_count, result.record.dropped + result.lost_odometry)


def run_all(out: FsPath, workers: int = 2) -> list[tuple[str, str, str, float, float, int, int]]:
    """Run every variant of every shipped scenario into ``out/bags``."""
    from dpf_control.scenario import load_runs

    tasks = []
    for file in sorted((config_dir() / 'scenarios').glob('*.yaml')):
        for run in load_runs(file):
            bag = out / 'bags' / run.scenario / run.name
            tasks.append((os.fspath(file), run.name, os.fspath(bag)))
    (out / 'bags').mkdir(parents=True, exist_ok=True)
    base = int(os.environ.get('DPF_DOMAIN_BASE', 1 + (os.getpid() % 100) * 2))
    ctx = mp.get_context('spawn')
    counter = ctx.Value('i', 0)
    # longest first keeps both workers busy to the end
    tasks.sort(key=lambda t: -next(r.duration for r in load_runs(t[0]) if r.name == t[1]))
    with ctx.Pool(workers, initializer=_init_worker, initargs=(counter, base)) as pool:
        results = []
        for i, res in enumerate(pool.imap_unordered(_run_one, tasks), 1):
            print(f'  [{i:2d}/{len(tasks)}] {res[0]}/{res[1]}: {res[4]:.1f} s simulated in '
                  f'{res[3]:.2f} s, {res[5]} messages, {res[6]} lost', flush=True)
            results.append(res)
    return results


def write_report(out: FsPath, results: list, wall: float) -> FsPath:  # type: ignore[type-arg]
    from dpf_control.metrics import format_table
    from dpf_control.plots import plot_runs
    from dpf_control.scenario import load_runs
    from dpf_control.tools.eval_cli import evaluate

    by_scenario: dict[str, list[tuple[str, str]]] = {}
    for scenario, name, bag, *_ in results:
        by_scenario.setdefault(scenario, []).append((name, bag))
    evaluations = {}
    files = {os.fspath(f.stem): f for f in (config_dir() / 'scenarios').glob('*.yaml')}
    lines = ['# dpf_control demo: the paper\'s experiments, reproduced from recorded bags', '',
             f'{len(results)} closed-loop runs (simulator and controller nodes in lockstep, '
             f'recorded to MCAP) in {wall:.1f} s of wall time. Bags under `bags/`.', '']
    for scenario in sorted(by_scenario):
        order = [r.name for r in load_runs(files[scenario])]
        runs = sorted(by_scenario[scenario], key=lambda nb: order.index(nb[0]))
        first = next(r for r in load_runs(files[scenario]))
        evs = evaluate([bag for _, bag in runs], names=[n for n, _ in runs], L=first.L,
                       d=first.robot.d, b=first.robot.b, r=first.robot.r)
        for ev in evs:
            evaluations[(scenario, ev.name)] = ev
        lines += [f'## {scenario}', '', first.description, '',
                  format_table([(e.name, e.metrics) for e in evs], markdown=True), '']
    lines += ['## Figures', '']
    fig_dir = out / 'figures'
    for fig_id, caption, scenario, variants, kind in FIGURES:
        runs = [(v, evaluations[(scenario, v)].series) for v in variants
                if (scenario, v) in evaluations]
        if not runs:
            continue
        pngs = plot_runs(runs, fig_dir, prefix=f'{fig_id}_')
        rel = pngs[kind].relative_to(out)
        lines += [f'### {caption}', '', f'![{fig_id}]({rel.as_posix()})', '']
    report = out / 'report.md'
    report.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    return report


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='dpf_demo', description=__doc__.splitlines()[0])
    parser.add_argument('--out', default='out/demo', help='output folder (default: out/demo)')
    parser.add_argument('--workers', type=int, default=2, help='runs at a time (default: 2)')
    args = parser.parse_args(argv)
    out = FsPath(args.out).resolve()
    if out.exists():
        import shutil

        shutil.rmtree(out)
    out.mkdir(parents=True)
    t0 = time.monotonic()
    print(f'dpf_control demo: running the shipped scenarios into {out}', flush=True)
    results = run_all(out, workers=max(1, args.workers))
    runs_wall = time.monotonic() - t0
    report = write_report(out, results, runs_wall)
    print(f'runs: {runs_wall:.1f} s; evaluation and figures: '
          f'{time.monotonic() - t0 - runs_wall:.1f} s')
    print(f'report: {report}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
