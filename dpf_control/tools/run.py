"""``dpf_run SCENARIO.yaml``: run a scenario on the ROS graph, record it, and evaluate it.

Starts the simulator and controller nodes (one process by default, ``--processes`` for one
process each), publishes the scenario's path and speed, records a bag per run (MCAP), runs in
lockstep for the scenario's duration in simulated time and prints the evaluation and the bags'
paths. A scenario with ``variants`` makes one run (and bag) per variant; ``--variant`` picks.

Exit codes: 0 done; 2 bad arguments or scenario (the message names the key); 1 a run failed.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path as FsPath

from dpf_control.scenario import Run, ScenarioError, load_runs


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='dpf_run', description='Run a scenario: simulator + controller in lockstep, '
        'recorded to MCAP bags, then evaluated.')
    parser.add_argument('scenario', help='scenario YAML file (see config/scenarios/)')
    parser.add_argument('--bag', help='bag directory (a folder of bags for several variants; '
                        'default: out/runs/<scenario>[/<variant>])')
    parser.add_argument('--variant', action='append', default=None,
                        help='run only this variant (repeatable)')
    parser.add_argument('--processes', action='store_true',
                        help='simulator and controller as separate processes')
    parser.add_argument('--overwrite', action='store_true', help='replace existing bags')
    parser.add_argument('--json', action='store_true', help='print the metrics as JSON')
    parser.add_argument('--log-level', default='warn', choices=['debug', 'info', 'warn', 'error'],
                        help='log level of the nodes (default: warn)')
    return parser


def bag_locations(runs: list[Run], bag: str | None, single: bool) -> list[FsPath]:
    root = FsPath(bag) if bag else FsPath('out') / 'runs' / runs[0].scenario
    if single and bag:
        return [root]
    return [root / run.name for run in runs] if not single else [root]


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        runs = load_runs(args.scenario)
    except ScenarioError as err:
        parser.error(str(err))
    if args.variant:
        unknown = sorted(set(args.variant) - {r.name for r in runs})
        if unknown:
            parser.error(f'unknown variant(s) {unknown}; the scenario has '
                         f'{[r.name for r in runs]}')
        runs = [r for r in runs if r.name in args.variant]
    bags = bag_locations(runs, args.bag, single=len(runs) == 1)
    for bag in bags:
        if bag.exists():
            if not args.overwrite:
                parser.error(f'{bag} exists: choose another --bag or pass --overwrite')
            shutil.rmtree(bag)
        bag.parent.mkdir(parents=True, exist_ok=True)

    from dpf_control.runner import RunError, run_scenario
    from dpf_control.tools.eval_cli import evaluate

    results = []
    for run, bag in zip(runs, bags, strict=True):
        t0 = time.monotonic()
        try:
            result = run_scenario(run, bag, processes=args.processes, log_level=args.log_level)
        except RunError as err:
            print(f'dpf_run: {run.title}: {err}', file=sys.stderr)
            return 1
        results.append(result)
        rec = result.record
        print(f'{run.title}: {result.sim_time:.2f} s simulated in {time.monotonic() - t0:.2f} '
              f's wall ({result.steps_per_second:.0f} steps/s), {rec.bag.message_count} '
              f'messages recorded, {rec.dropped} dropped, {result.lost_odometry} '
              f'states missing -> {bag}', file=sys.stderr)
    evaluations = evaluate([r.bag for r in results], names=[r.run.name for r in results],
                           L=runs[0].L, d=runs[0].robot.d, b=runs[0].robot.b,
                           r=runs[0].robot.r)
    if args.json:
        print(json.dumps([e.to_dict() for e in evaluations], indent=2))
    else:
        from dpf_control.metrics import format_table

        print(format_table([(e.name, e.metrics) for e in evaluations]))
        for r in results:
            print(f'bag: {r.bag}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
