"""``dpf_run SCENARIO.yaml``: run a scenario on the ROS graph, record it, and evaluate it.

Starts the simulator and controller nodes (one process by default, ``--processes`` for one
process each), publishes the scenario's path and speed, records a bag per run (MCAP), runs in
lockstep for the scenario's duration in simulated time and prints the evaluation and the bags'
paths. A scenario with ``variants`` makes one run (and bag) per variant; ``--variant`` picks.

``--overwrite`` replaces a bag only where this tool writes bags (inside ``--bag``, or under
``out/runs``) and only a folder that holds nothing but a bag (``metadata.yaml`` and ``.mcap``
files); anything else is refused, never deleted. ``--ros-args ... [--]`` is passed to the nodes.

Exit codes: 0 done; 2 bad arguments or scenario (the message names the option or the key);
1 a run failed, or the scenario file cannot be read; 130 stopped by Ctrl-C or SIGTERM (the bag
is closed and the node processes are ended).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path as FsPath

from dpf_control.analysis.scenario import Run, ScenarioError, ScenarioFileError, load_runs
from dpf_control.tools.cli import (
    ToolError,
    add_debug_flag,
    check_ros_args,
    run_namespace,
    run_tool,
    sigterm_interrupts,
    split_ros_args,
)
from dpf_control.tools.evaluate import namespace_arg

PROG = 'dpf_run'
DEFAULT_ROOT = FsPath('out') / 'runs'
BAG_FILES = ('metadata.yaml',)
BAG_SUFFIXES = ('.mcap', '.mcap.damaged')


class UnsafeRemoval(ValueError):
    """``--overwrite`` was asked to remove something that is not a bag of this tool."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG, description='Run a scenario: simulator + controller in lockstep, '
        'recorded to MCAP bags, then evaluated.',
        epilog='ROS arguments: --ros-args ... [--] (passed to the nodes).')
    parser.add_argument('scenario', help='scenario YAML file (see config/scenarios/)')
    parser.add_argument('--bag', help='bag directory (a folder of bags for several variants; '
                        'default: out/runs/<scenario>[/<variant>])')
    parser.add_argument('--variant', action='append', default=None,
                        help='run only this variant (repeatable)')
    parser.add_argument('--processes', action='store_true',
                        help='simulator and controller as separate processes')
    parser.add_argument('--overwrite', action='store_true',
                        help='replace existing bags (only folders holding just a bag)')
    parser.add_argument('--json', action='store_true', help='print the metrics as JSON')
    parser.add_argument('--log-level', default='warn', choices=['debug', 'info', 'warn', 'error'],
                        help='log level of the nodes (default: warn)')
    parser.add_argument('--namespace', type=namespace_arg, default=None, metavar='NS',
                        help="the robot's namespace: every node of the run in it, the bag's "
                             'topics under it (/r1/odom, ...; default: that of a --ros-args '
                             '-r __ns:=NS, else none, /)')
    return add_debug_flag(parser)


def bag_locations(runs: list[Run], bag: str | None, single: bool) -> tuple[FsPath, list[FsPath]]:
    """The output root (what ``--overwrite`` may remove inside) and the bag of each run."""
    if bag:
        root = FsPath(bag)
        return root, [root] if single else [root / run.name for run in runs]
    folder = DEFAULT_ROOT / runs[0].scenario
    return DEFAULT_ROOT, [folder] if single else [folder / run.name for run in runs]


def looks_like_bag(folder: FsPath) -> bool:
    """A real folder holding only a bag: ``metadata.yaml`` and ``.mcap`` files, one at least."""
    if folder.is_symlink() or not folder.is_dir():
        return False
    entries = list(folder.iterdir())
    return (any(e.name.endswith('.mcap') for e in entries)
            and all(e.is_file() and not e.is_symlink()
                    and (e.name in BAG_FILES or e.name.endswith(BAG_SUFFIXES))
                    for e in entries))


def remove_old_bag(bag: FsPath, root: FsPath) -> None:
    """Remove the bag ``bag`` inside the output folder ``root``; :class:`UnsafeRemoval` else.

    Refused: a symbolic link; a path that resolves outside ``root`` (or to the working
    directory, one of its parents, or the home folder); a folder that holds anything but a bag.
    """
    if bag.is_symlink():
        raise UnsafeRemoval(f'{bag} is a symbolic link; not removing it')
    target, top = bag.resolve(), root.resolve()
    if target != top and top not in target.parents:
        raise UnsafeRemoval(f'{bag} is outside the output folder {root}; not removing it')
    cwd = FsPath.cwd().resolve()
    protected = {cwd, *cwd.parents, FsPath.home().resolve(), FsPath(target.anchor)}
    if target in protected:
        raise UnsafeRemoval(f'{bag} is the working directory, one of its parents or the home '
                            'folder; not removing it')
    if not target.is_dir():
        raise UnsafeRemoval(f'{bag} is not a folder; not removing it')
    if not looks_like_bag(target):
        raise UnsafeRemoval(f'{bag} holds more than a bag (only metadata.yaml and .mcap files '
                            'are replaced); remove it yourself or choose another --bag')
    shutil.rmtree(target)


def make_folder(folder: FsPath) -> None:
    """Create ``folder`` (and its parents); :class:`ToolError` saying why it cannot be."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        blocker = next((p for p in (folder, *folder.parents) if p.exists() and not p.is_dir()),
                       None)
        why = f'{blocker} is not a folder' if blocker else (err.strerror or str(err))
        raise ToolError(f'cannot create the bag folder {folder}: {why}') from err
    if not os.access(folder, os.W_OK):
        raise ToolError(f'cannot write the bag: {folder} is not writable')


def main(argv: list[str] | None = None) -> int:
    own, ros_args = split_ros_args(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(own)
    check_ros_args(parser, ros_args)

    def body() -> int:
        with sigterm_interrupts():
            return run(parser, args, ros_args)

    return run_tool(PROG, body, debug=args.debug)


def run(parser: argparse.ArgumentParser, args: argparse.Namespace, ros_args: list[str]) -> int:
    namespace = run_namespace(parser, args.namespace, ros_args)
    try:
        runs = load_runs(args.scenario)
    except ScenarioFileError as err:
        raise ToolError(str(err)) from err
    except ScenarioError as err:
        parser.error(str(err))
    if args.variant:
        unknown = sorted(set(args.variant) - {r.name for r in runs})
        if unknown:
            parser.error(f'--variant: unknown variant(s) {unknown}; the scenario has '
                         f'{[r.name for r in runs]}')
        runs = [r for r in runs if r.name in args.variant]
    root, bags = bag_locations(runs, args.bag, single=len(runs) == 1)
    for bag in bags:
        if bag.exists() or bag.is_symlink():
            if not args.overwrite:
                parser.error(f'{bag} exists: choose another --bag or pass --overwrite')
            try:
                remove_old_bag(bag, root)
            except UnsafeRemoval as err:
                parser.error(f'--overwrite: {err}')
    for bag in bags:
        make_folder(bag.parent)

    from dpf_control.analysis.evaluation import evaluate
    from dpf_control.ros.runner import RunError, run_scenario

    results = []
    for run_, bag in zip(runs, bags, strict=True):
        t0 = time.monotonic()
        try:
            result = run_scenario(run_, bag, processes=args.processes,
                                  log_level=args.log_level, ros_args=ros_args,
                                  catch_signals=True, namespace=namespace)
        except RunError as err:
            raise ToolError(f'{run_.title}: {err}') from err
        results.append(result)
        rec = result.record
        print(f'{run_.title}: {result.sim_time:.2f} s simulated in {time.monotonic() - t0:.2f} '
              f's wall ({result.steps_per_second:.0f} steps/s), {rec.bag.message_count} '
              f'messages recorded, {rec.dropped} dropped, {result.lost_odometry} '
              f'states missing -> {bag}', file=sys.stderr)
    evaluations = evaluate([r.bag for r in results], names=[r.run.name for r in results],
                           L=runs[0].L, d=runs[0].robot.d, b=runs[0].robot.b,
                           r=runs[0].robot.r, namespace=namespace)
    if args.json:
        print(json.dumps([e.to_dict() for e in evaluations], indent=2))
    else:
        from dpf_control.analysis.metrics import format_table

        print(format_table([(e.name, e.metrics) for e in evaluations]))
        for r in results:
            print(f'bag: {r.bag}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
