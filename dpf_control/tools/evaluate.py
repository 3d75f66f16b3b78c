"""`dpf_eval`: evaluate recorded runs offline (metrics table, JSON, plots, markdown report).

Layers: :func:`build_parser` (argparse) -> :func:`run_eval` (the command: reads, computes,
writes files, prints, returns the exit code) -> :func:`evaluate` (logic: bags in, evaluations
out; no printing) on top of :mod:`dpf_control.analysis.runlog`,
:mod:`dpf_control.analysis.metrics` and
:mod:`dpf_control.analysis.plots`.

Examples::

    dpf_eval out/line_v1 out/line_v2                  # table of both runs
    dpf_eval out/line_v1 --json > metrics.json
    dpf_eval out/run* --plots figs --report report.md

Exit codes (as every tool, :mod:`dpf_control.tools.cli`): 0 ok; 2 a usage error (argparse's,
``--name`` not once per bag, ``--b``/``--r`` not positive, a bad ``--path-spec``); 1 a bag that
cannot be evaluated (missing, damaged, a required topic missing: ``/odom``, ``/path`` unless
``--path-spec``) or an output that cannot be written: one line ``dpf_eval: error: ...`` on
stderr, a traceback only with ``--debug``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path as FsPath
from typing import Any, TextIO

from dpf_control.analysis.evaluation import evaluate, write_report
from dpf_control.analysis.metrics import format_table
from dpf_control.analysis.runlog import RunLogError
from dpf_control.core.paths.path import GeometricPath
from dpf_control.tools.cli import add_debug_flag, run_tool
from dpf_sim.params import RobotParams

__all__ = ['build_parser', 'main', 'run_eval']

_ROBOT = RobotParams()


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='dpf_eval',
        description='Evaluate recorded runs offline: cross-track error of P_l, settling times, '
                    'progress, speed error, overshoot, torques, energy, singularity, end of '
                    'path. Several bags are compared side by side and overlaid in the plots.',
        epilog='Exit codes: 0 ok, 1 a bag that cannot be evaluated or an output that cannot be '
               'written, 2 a usage error.')
    parser.add_argument('bags', nargs='+', metavar='BAG', help='rosbag2 directories')
    parser.add_argument('--json', action='store_true',
                        help='print the metrics as JSON instead of the table')
    parser.add_argument('--plots', metavar='DIR', help='write PNG figures into DIR')
    parser.add_argument('--report', metavar='FILE.md',
                        help='write a markdown report (figures into --plots DIR, else into '
                             'FILE_plots/ next to it)')
    parser.add_argument('--L', type=float, default=0.0, dest='L',
                        help='reference point P_l = P_c + L X (m, default 0)')
    parser.add_argument('--d', type=float, default=_ROBOT.d,
                        help=f'distance P_o -> P_c (m, default {_ROBOT.d})')
    parser.add_argument('--b', type=float, default=_ROBOT.b,
                        help=f'half track (m, default {_ROBOT.b})')
    parser.add_argument('--r', type=float, default=_ROBOT.r,
                        help=f'wheel radius (m, default {_ROBOT.r})')
    parser.add_argument('--speed', type=float, default=None,
                        help='desired speed (m/s) before the first /desired_speed message or '
                             'if there is none (default: unknown)')
    parser.add_argument('--path-spec', metavar='SPEC',
                        help='the desired path, as a path file or spec text (e.g. '
                             '"start 0 0 0; line 10"), instead of the bags\' /path')
    parser.add_argument('--name', action='append', dest='names', metavar='NAME',
                        help='run name, once per bag in order (default: bag directory names)')
    parser.add_argument('--namespace', metavar='NS', type=namespace_arg,
                        help="the robot's namespace in the bags (/r1: topics /r1/odom, ...; "
                             'default: the only one in each bag)')
    return add_debug_flag(parser)


def namespace_arg(text: str) -> str:
    """argparse type of ``--namespace``: made absolute, checked as ROS checks it."""
    from dpf_control.bags.topics import check_namespace

    try:
        return check_namespace(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from err


def _load_path_spec(spec: str) -> GeometricPath:
    from dpf_control.core.paths.pathspec import load_path_file, parse_spec_text

    if FsPath(spec).is_file():
        return load_path_file(spec)
    return parse_spec_text(spec)


def run_eval(
    bags: Sequence[str | os.PathLike[str]],
    *,
    as_json: bool = False,
    plots: str | os.PathLike[str] | None = None,
    report: str | os.PathLike[str] | None = None,
    L: float = 0.0,
    d: float = _ROBOT.d,
    b: float = _ROBOT.b,
    r: float = _ROBOT.r,
    speed: float | None = None,
    path_spec: str | None = None,
    names: Sequence[str] | None = None,
    namespace: str | None = None,
    stdout: TextIO | None = None,
    stderr: TextIO | None = None,
) -> int:
    """The ``dpf_eval`` command: evaluate ``bags``, print the table (or JSON), write plots and
    the report. Returns the exit code (0 ok, 2 a usage error, 1 a bag or output error; the
    error reported on ``stderr`` in one line)."""
    out = stdout or sys.stdout
    err = stderr or sys.stderr

    def fail(message: str, code: int = 2) -> int:
        print(f'dpf_eval: error: {message}', file=err)
        return code

    if names is not None and len(names) != len(bags):
        return fail(f'--name given {len(names)} times for {len(bags)} bags')
    if not (b > 0.0 and r > 0.0):
        return fail(f'--b and --r must be positive, got {b} and {r}')
    path = None
    if path_spec is not None:
        from dpf_control.core.errors import PathError

        try:
            path = _load_path_spec(path_spec)
        except (PathError, OSError) as exc:
            return fail(f'--path-spec {path_spec!r}: {exc}')
    try:
        evaluations = evaluate(bags, names=names, L=L, d=d, b=b, r=r, speed=speed, path=path,
                               namespace=namespace)
    except RunLogError as exc:
        return fail(str(exc), 1)

    images: dict[str, FsPath] | None = None
    plot_dir = plots
    if plot_dir is None and report is not None:
        rep = FsPath(report)
        plot_dir = rep.with_name(f'{rep.stem}_plots')
    try:
        if plot_dir is not None:
            from dpf_control.analysis.plots import plot_runs

            images = plot_runs([(ev.name, ev.series) for ev in evaluations], plot_dir)
        if report is not None:
            write_report(evaluations, report, images=images)
    except OSError as exc:
        return fail(f'cannot write output: {exc}', 1)

    if as_json:
        doc: dict[str, Any] = {'runs': [ev.to_dict() for ev in evaluations]}
        if images:
            doc['plots'] = {k: str(v) for k, v in images.items()}
        if report is not None:
            doc['report'] = str(report)
        print(json.dumps(doc, indent=2, allow_nan=False), file=out)
    else:
        print(format_table([(ev.name, ev.metrics) for ev in evaluations]), file=out)
        if images:
            print(f'plots: {", ".join(str(p) for p in images.values())}', file=out)
        if report is not None:
            print(f'report: {report}', file=out)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Console entry point; returns the exit code (``--help``: 0, usage errors: 2)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error (2, message printed by argparse)
        return int(exc.code) if isinstance(exc.code, int) else 2
    return run_tool('dpf_eval', lambda: run_eval(
        args.bags, as_json=args.json, plots=args.plots, report=args.report, L=args.L, d=args.d,
        b=args.b, r=args.r, speed=args.speed, path_spec=args.path_spec, names=args.names,
        namespace=args.namespace),
        debug=args.debug)


if __name__ == '__main__':
    sys.exit(main())
