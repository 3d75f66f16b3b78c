"""Every controller on every benchmark case, on the pure core: rows, per-family summaries, report.

Controllers are **named configuration overrides** of ``dpf_controller`` (``config/compare.yaml``)::

    controllers:
      dynamic: {mode: path_following}
      rpp: {mode: regulated_pure_pursuit}

applied on top of each case's own ``controller`` section (so a new law is one line). Cases are the
variants of the family files in ``config/benchmark`` (:mod:`dpf_control.analysis.benchmark`). Each
(case, controller) pair is one closed-loop run. The runs of one mode, control period and number
of substeps (the controllers of one mode together) are simulated together on the batch core
(:func:`~dpf_control.core.loop.batch.run_batch`: every case with its own path, start, speed
schedule, plant, noise and duration) in chunks of similar durations (:func:`plan_chunks`: at
most :data:`BATCH_CHUNK` runs and :data:`CHUNK_SAMPLES` samples, cut where
:data:`STEP_OVERHEAD` says fewer, shorter runs pay; :func:`run_chunk`); the rows are those of
:func:`~dpf_control.core.loop.closed_loop.run` on each pair (the same metrics to rounding, a test
checks). A mode without a batch core (``mppi``) and a case whose measured pose could jump by more
than the controller's ``relocate_distance`` between two steps (position noise above
:data:`BATCH_NOISE_FRACTION` of it: the scalar controllers then re-acquire the path, the batch
core never does) run on the scalar core, :data:`CHUNK` runs a chunk (:func:`batchable`); no
shipped case is noisy enough. The chunks go to local worker processes or a Dask cluster
(:mod:`dpf_control.analysis.executor`), finished chunks optionally to disk as they come
(:mod:`dpf_control.analysis.chunk_store`: an interrupted comparison resumes).

Metrics (:mod:`dpf_control.analysis.metrics`, tolerances 5 cm and 1 cm) are taken at the point each
law puts on the path: ``P_l = P_o + (d + L) X`` for the dynamic laws and Stanley (its front point),
base_link ``P_o`` for pure pursuit. Per row:

* ``success``: converged (within 5 cm from some time to the end) and reached the end (within
  5 cm of the path's end, below 5 cm/s, at the last sample);
* ``time_to_5cm``, ``time_to_1cm``: settling times into the bands;
* ``cte_rms_conv``, ``cte_max_conv``: cross-track RMS and max after first entering 5 cm;
* ``speed_error_rms``: RMS of ``v_d - v`` until the steered point is within
  :data:`STOP_ZONE` of the end (how each law stops is its own; the stop is in ``travel_time``);
* ``overshoot``: excursion to the side opposite the initial error;
* ``torque_peak``, ``torque_rms``, ``energy`` (positive mechanical work of the motors);
* ``travel_time``: first time the end is reached (within 5 cm, below 5 cm/s).

Summaries are per controller and family: the success rate and the **median** of each metric
over the family's cases where it is defined (a run that never converges has no settling time;
its failure shows in the success rate).
"""

from __future__ import annotations

import csv
import itertools
import math
import os
import time
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path as FsPath
from typing import TYPE_CHECKING, Any

import numpy as np

from dpf_control.analysis.chunk_store import digest
from dpf_control.analysis.executor import (
    Chunk,
    Executor,
    LocalExecutor,
    PoolExecutor,
    Progress,
    chunk_bounds,
    run_chunks,
)
from dpf_control.analysis.metrics import RunSeries, run_series, run_series_batch, summarize
from dpf_control.analysis.resources import config_file
from dpf_control.analysis.scenario import Run, ScenarioError, load_runs
from dpf_control.core.inputs import InputFileError, load_yaml, read_text
from dpf_control.core.loop import closed_loop
from dpf_control.core.loop.batch import BATCH_MODES, run_batch
from dpf_control.core.modes import reference_lead
from dpf_control.core.nodes.controller_params import PARAMETERS, config_from_values

if TYPE_CHECKING:
    from dpf_control.analysis.chunk_store import ChunkStore

MAX_FILE_BYTES = 1 << 20
"""Largest controller file read (as a scenario file)."""
STOP_ZONE = 2.0
"""Arc length before the path's end (m) from which the speed error is not counted."""
END_DISTANCE = 0.05
END_SPEED = 0.05

METRICS = ('time_to_5cm', 'time_to_1cm', 'cte_rms_conv', 'cte_max_conv', 'speed_error_rms',
           'overshoot', 'torque_peak', 'torque_rms', 'energy', 'travel_time')
"""Per-run metric columns, in report order (all smaller is better)."""

UNITS = {'time_to_5cm': 's', 'time_to_1cm': 's', 'cte_rms_conv': 'cm', 'cte_max_conv': 'cm',
         'speed_error_rms': 'm/s', 'overshoot': 'cm', 'torque_peak': 'N m',
         'torque_rms': 'N m', 'energy': 'J', 'travel_time': 's'}
_SCALE = {'cte_rms_conv': 100.0, 'cte_max_conv': 100.0, 'overshoot': 100.0}

COLUMNS = ('family', 'case', 'engine', 'controller', 'success', 'converged', 'end_reached',
           *METRICS, 'cte_final', 'path_length', 'duration', 'wall_time')


class CompareError(ValueError):
    """A controller list or benchmark file is malformed; the message names it."""


@dataclass(frozen=True)
class ControllerSpec:
    """A named set of ``dpf_controller`` parameter overrides."""

    name: str
    overrides: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Case:
    """One benchmark case: a resolved scenario run and its family."""

    family: str
    run: Run

    @property
    def name(self) -> str:
        return self.run.name


def load_controllers(source: str | os.PathLike[str] | Mapping[str, Any] | None = None,
                     only: Sequence[str] = ()) -> list[ControllerSpec]:
    """The controllers of a ``controllers:`` mapping (file, mapping, or the shipped list)."""
    if source is None:
        source = config_file('compare.yaml')
    if isinstance(source, Mapping):
        data: Any = source
    else:
        name = os.fspath(source)
        try:      # bounded; a controller named twice is refused (YAML keeps the last)
            data = load_yaml(read_text(name, limit=MAX_FILE_BYTES, what='controller file'),
                             name)
        except OSError as err:
            raise CompareError(f'{name}: cannot read: {err.strerror or err}') from err
        except InputFileError as err:
            raise CompareError(str(err)) from err
    table = data.get('controllers') if isinstance(data, Mapping) else None
    if not isinstance(table, Mapping) or not table:
        raise CompareError("expected a non-empty mapping 'controllers: {name: {overrides}}'")
    specs = []
    for name, overrides in table.items():
        overrides = overrides or {}
        if not isinstance(overrides, Mapping):
            raise CompareError(f'controllers.{name}: expected a mapping of parameters')
        unknown = sorted(set(overrides) - set(PARAMETERS))
        if unknown:
            raise CompareError(f'controllers.{name}: unknown parameter(s) {unknown}')
        specs.append(ControllerSpec(str(name), dict(overrides)))
    names = [s.name for s in specs]
    missing = sorted(set(only) - set(names))
    if missing:
        raise CompareError(f'unknown controller(s) {missing}; known: {names}')
    return [s for s in specs if not only or s.name in only]


def load_cases(files: Sequence[str | os.PathLike[str]], families: Sequence[str] = (),
               limit: int | None = None) -> list[Case]:
    """The cases of the family ``files`` (only ``families`` if given; ``limit`` per family)."""
    cases: list[Case] = []
    seen = set()
    for file in files:
        try:
            runs = load_runs(file)
        except ScenarioError as err:
            raise CompareError(str(err)) from err
        family = runs[0].scenario
        seen.add(family)
        if families and family not in families:
            continue
        cases += [Case(family, run) for run in runs[:limit]]
    missing = sorted(set(families) - seen)
    if missing:
        raise CompareError(f'unknown famil(y/ies) {missing}; known: {sorted(seen)}')
    return cases


def case_config(case: Case, controller: ControllerSpec) -> Any:
    """The ``ControllerConfig`` of ``controller`` on ``case`` (its overrides win)."""
    values = {k: default for k, (default, _) in PARAMETERS.items()}
    values.update(case.run.controller)
    values.update(controller.overrides)
    try:
        return config_from_values(values)
    except (TypeError, ValueError) as err:
        raise CompareError(f'controller {controller.name} on {case.family}/{case.name}: '
                           f'{err}') from err


def simulate(case: Case, controller: ControllerSpec) -> RunSeries:
    """The closed-loop run of ``controller`` on ``case``, as metric series at its point."""
    run = case.run
    config = case_config(case, controller)
    engine = run.engine if run.engine != 'native' or run.plant.slip else None
    trace = closed_loop.run(
        run.path, config, plant_params=run.robot, plant_options=run.plant,
        initial_pose=run.initial_pose, initial_speed=run.initial_speed,
        desired_speed=run.speed_at, duration=run.duration, period=run.control_period,
        substeps=run.substeps, noise=run.noise, engine=engine)
    v_d = np.array([run.speed_at(float(t)) for t in trace.t])
    p = run.robot
    return run_series(trace.t, trace.x, trace.y, trace.yaw, trace.v, trace.w, trace.tau, v_d,
                      run.path, b=p.b, r=p.r, d=p.d, L=reference_lead(config) - p.d)


def row_of(case: Case, controller: ControllerSpec, series: RunSeries,
           wall: float) -> dict[str, Any]:
    """The CSV row of one run (module docstring)."""
    cruise = series.s < series.path.length - STOP_ZONE
    cruise_series = replace(series, v_d=np.where(cruise, series.v_d, np.nan))
    m = summarize(cruise_series)
    ex, ey = series.path.end
    at_end = ((np.hypot(series.x_l - ex, series.y_l - ey) <= END_DISTANCE)
              & (np.abs(series.v) < END_SPEED))
    travel = float(series.t[np.argmax(at_end)] - series.t[0]) if at_end.any() else math.nan
    converged = math.isfinite(m.time_to_5cm)
    return {
        'family': case.family, 'case': case.name, 'engine': case.run.engine,
        'controller': controller.name,
        'success': bool(converged and m.end_reached), 'converged': converged,
        'end_reached': m.end_reached, 'time_to_5cm': m.time_to_5cm,
        'time_to_1cm': m.time_to_1cm, 'cte_rms_conv': m.cte_rms_converged,
        'cte_max_conv': m.cte_max_converged, 'speed_error_rms': m.speed_error_rms,
        'overshoot': m.overshoot, 'torque_peak': m.torque_peak, 'torque_rms': m.torque_rms,
        'energy': m.energy_positive, 'travel_time': travel, 'cte_final': m.cte_final,
        'path_length': m.path_length, 'duration': m.duration, 'wall_time': wall,
    }


def run_one(task: tuple[Case, ControllerSpec]) -> dict[str, Any]:
    """Simulate and evaluate one (case, controller) pair on the scalar core."""
    case, controller = task
    t0 = time.perf_counter()
    series = simulate(case, controller)
    return row_of(case, controller, series, time.perf_counter() - t0)


CHUNK = 4
"""Runs per chunk on the scalar core (fewer when there are fewer than two chunks per worker)."""
BATCH_CHUNK = 400
"""Most runs simulated together in one chunk on the batch core."""
CHUNK_SAMPLES = 1_000_000
"""Most samples (runs x control steps) in one batch chunk: its histories take about 160 bytes
a sample until the metrics are taken."""
STEP_OVERHEAD = 150.0
"""The fixed cost of a batch step (numpy's per-call overhead) in runs' worth of per-run cost:
chunks are cut where that model says the steps of fewer, shorter runs pay."""
BATCH_NOISE_FRACTION = 0.05
"""A case with a position noise std above this fraction of ``relocate_distance`` runs on the
scalar core (:func:`batchable`)."""
STORE_KIND = 'dpf_compare'
"""What a comparison's :class:`~dpf_control.analysis.chunk_store.ChunkStore` says it holds."""

Task = tuple[Case, ControllerSpec]


def batchable(case: Case, controller: ControllerSpec) -> bool:
    """Whether the pair runs on the batch core (module docstring): its mode has one, and the
    position noise cannot make the measured pose jump by ``relocate_distance`` between two
    steps (the scalar controllers then re-acquire the path, the batch core never does)."""
    config = case_config(case, controller)
    return (config.mode in BATCH_MODES and case.run.engine == 'native'
            and not case.run.plant.slip
            and case.run.noise.position <= BATCH_NOISE_FRACTION * config.relocate_distance)


def batch_key(case: Case, controller: ControllerSpec) -> tuple[Any, ...]:
    """What the runs of one batch share: the mode, the control period and the substeps (the
    controllers of one mode, e.g. two laws, share a batch: each robot has its own
    configuration, and a batch step's fixed cost is paid once for them)."""
    config = case_config(case, controller)
    return (config.mode, case.run.control_period, case.run.substeps)


def _steps(task: Task) -> int:
    run = task[0].run
    return round(run.duration / run.control_period) + 1


def _cuts(steps: Sequence[int], size: int, samples: int) -> list[int]:
    """Where to cut runs sorted by decreasing steps into chunks: the least modelled work
    ``sum steps_first * (STEP_OVERHEAD + runs)`` (a batch runs as long as its longest run),
    at most ``size`` runs and ``samples`` samples a chunk (dynamic programming)."""
    m = len(steps)
    best = [0.0] + [math.inf] * m
    start = [0] * (m + 1)
    for j in range(1, m + 1):
        for i in range(j - 1, -1, -1):
            count = j - i
            if count > size or (count > 1 and count * steps[i] > samples):
                break
            cost = best[i] + steps[i] * (STEP_OVERHEAD + count)
            if cost < best[j]:
                best[j], start[j] = cost, i
    cuts, j = [], m
    while j > 0:
        cuts.append(start[j])
        j = start[j]
    return sorted(cuts)


def plan_chunks(tasks: Sequence[Task], size: int = BATCH_CHUNK, samples: int = CHUNK_SAMPLES,
                scalar: int = CHUNK, slots: int = 1) -> list[list[int]]:
    """The tasks (indices) in chunks, the most work first: the batchable ones by
    :func:`batch_key`, each group in order of duration and cut (:func:`_cuts`) into chunks of
    at most ``size`` runs and ``samples`` samples; the others, longest first, ``scalar`` a chunk
    (fewer when there are fewer than two chunks per slot)."""
    groups: dict[tuple[Any, ...], list[int]] = {}
    alone = []
    for i, (case, controller) in enumerate(tasks):
        if batchable(case, controller):
            groups.setdefault(batch_key(case, controller), []).append(i)
        else:
            alone.append(i)
    chunks = []
    for members in groups.values():
        members.sort(key=lambda i: -_steps(tasks[i]))
        cuts = _cuts([_steps(tasks[i]) for i in members], size, samples)
        chunks += [members[a:b] for a, b in zip(cuts, [*cuts[1:], len(members)], strict=True)]
    alone.sort(key=lambda i: -_steps(tasks[i]))
    chunks += [alone[a:b] for a, b in chunk_bounds(len(alone), scalar, slots)]
    batched = {i for members in groups.values() for i in members}

    def work(c: list[int]) -> float:   # a scalar step costs about what 5 runs add to a batch's
        longest = max(_steps(tasks[i]) for i in c)
        return longest * (STEP_OVERHEAD + len(c) if c[0] in batched else 5.0 * len(c))

    return sorted(chunks, key=lambda c: -work(c))


def _speed_table(runs: Sequence[Run], t: np.ndarray) -> np.ndarray:
    """``(steps, N)``: each run's ``speed_at`` at the times ``t`` (its schedule's steps)."""
    out = np.empty((len(t), len(runs)))
    for i, run in enumerate(runs):
        column = np.full(len(t), run.speed_schedule[0][1])
        for t_i, v_i in run.speed_schedule:
            column[t >= t_i] = v_i
        out[:, i] = column
    return out


def run_chunk(tasks: Sequence[Task]) -> list[dict[str, Any]]:
    """The rows of the (case, controller) pairs of one chunk (a worker's job): one batch of
    them on the batch core (one :func:`batch_key`), or each on the scalar core."""
    if not batchable(*tasks[0]):
        return [run_one(task) for task in tasks]
    t0 = time.perf_counter()
    keys = {batch_key(*task) for task in tasks}
    if len(keys) != 1 or not all(batchable(*task) for task in tasks):
        raise ValueError(f'a batch chunk holds one batch key, got {sorted(map(str, keys))}')
    runs = [case.run for case, _ in tasks]
    configs = [case_config(case, controller) for case, controller in tasks]
    first = runs[0]
    period = first.control_period
    samples = [round(run.duration / period) + 1 for run in runs]
    steps = max(samples)
    t = np.arange(steps) * period
    speeds = _speed_table(runs, t)
    constant = all(len(run.speed_schedule) == 1 for run in runs)

    def speed_at(time_s: float) -> np.ndarray:     # run_batch asks at t = k period
        return speeds[min(round(time_s / period), steps - 1)]

    result = run_batch(
        [run.path for run in runs], configs,
        initial_poses=[run.initial_pose for run in runs],
        initial_speeds=[run.initial_speed for run in runs],
        desired_speeds=speeds[0] if constant else speed_at,
        plant_params=[run.robot for run in runs], plant_options=[run.plant for run in runs],
        duration=(steps - 1) * period, period=period, substeps=first.substeps,
        noise=[run.noise for run in runs],
        record_fields=('x', 'y', 'yaw', 'v', 'w', 'tau_r', 'tau_l'))
    rec = result.records
    leads = [reference_lead(cfg) for cfg in configs]
    series = run_series_batch(
        t, rec['x'], rec['y'], rec['yaw'], rec['v'], rec['w'], rec['tau_r'], rec['tau_l'],
        speeds, [run.path for run in runs], samples, b=[run.robot.b for run in runs],
        r=[run.robot.r for run in runs], d=[run.robot.d for run in runs],
        L=[lead - run.robot.d for lead, run in zip(leads, runs, strict=True)])
    wall = (time.perf_counter() - t0) / len(tasks)
    return [row_of(case, controller, one, wall)
            for (case, controller), one in zip(tasks, series, strict=True)]


def run_all(cases: Sequence[Case], controllers: Sequence[ControllerSpec], *,
            workers: int = 2, progress: Progress | None = None, pool: Any = None,
            executor: Executor | None = None, store: ChunkStore | None = None,
            chunk: int = CHUNK, batch_chunk: int = BATCH_CHUNK,
            only: Mapping[str, Collection[str]] | None = None) -> list[dict[str, Any]]:
    """Rows of every controller on every case, in (case, controller) order; ``only``: the
    controllers (by name) that run on some cases only, each with those cases' ``FAMILY/CASE``
    keys (their other pairs are left out).

    The runs go in chunks (:func:`plan_chunks`: batches of at most ``batch_chunk`` runs on the
    batch core, ``chunk`` runs on the scalar core) to ``executor`` (default: a ``pool`` given,
    else a :class:`~dpf_control.analysis.executor.LocalExecutor` of ``workers`` processes), the
    most work first. With ``store`` each finished chunk is written as it arrives, and a store
    that holds this comparison (interrupted) is resumed: the finished chunks are read back, not
    run. ``progress(runs_done, runs_total, chunks_done, chunks_total)`` as for
    :func:`~dpf_control.analysis.executor.run_chunks`.
    """
    for case in cases:   # configuration errors before any simulation
        for controller in controllers:
            case_config(case, controller)
    only = only or {}
    tasks = [(case, ctl) for case in cases for ctl in controllers
             if ctl.name not in only or f'{case.family}/{case.name}' in only[ctl.name]]
    own = executor is None and pool is None
    run_on: Executor = (executor if executor is not None else PoolExecutor(pool)
                        if pool is not None else LocalExecutor(max(1, workers)))
    try:
        planned = plan_chunks(tasks, batch_chunk, scalar=chunk, slots=run_on.slots)
        order = [i for members in planned for i in members]     # the chunks, one after another
        ordered = [tasks[i] for i in order]
        if store is not None and store.exists():
            info = store.resume(STORE_KIND, digest(ordered))
            bounds = [(int(a), int(b)) for a, b in info['bounds']]
        else:
            edges = np.cumsum([0] + [len(members) for members in planned]).tolist()
            bounds = list(itertools.pairwise(edges))
            if store is not None:
                store.start(STORE_KIND, digest(ordered), [f'runs-{a}-{b}' for a, b in bounds],
                            {'bounds': bounds, 'runs': len(ordered)})
        chunks = [Chunk(f'runs-{a}-{b}', run_chunk, (ordered[a:b],), b - a) for a, b in bounds]
        results = run_chunks(run_on, chunks, store=store, progress=progress)
    finally:
        if own:
            run_on.close()
    rows: list[dict[str, Any] | None] = [None] * len(tasks)
    for (start, _), part in zip(bounds, results, strict=True):
        for j, row in enumerate(part):
            rows[order[start + j]] = row
    return [r for r in rows if r is not None]


def family_label(row: Mapping[str, Any]) -> str:
    """A row's family in the summaries: ``family`` on the package's plant, ``family@engine``
    on another engine."""
    engine = row.get('engine')
    if not isinstance(engine, str) or engine in ('', 'native'):   # rows of older results too
        return row['family']
    return f"{row['family']}@{engine}"


def summarize_rows(rows: Sequence[Mapping[str, Any]], by_family: bool = True
                   ) -> dict[tuple[str, str], dict[str, float]]:
    """``{(controller, family or 'all'): {'cases', 'success', metric medians...}}``."""
    groups: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
    for row in rows:
        groups.setdefault((row['controller'], 'all'), []).append(row)
        if by_family:
            groups.setdefault((row['controller'], family_label(row)), []).append(row)
    out = {}
    for key, group in groups.items():
        stats: dict[str, float] = {'cases': float(len(group)),
                                   'success': float(np.mean([r['success'] for r in group]))}
        for metric in METRICS:
            values = np.array([float(r[metric]) for r in group], dtype=float)
            values = values[np.isfinite(values)]
            stats[metric] = float(np.median(values)) if len(values) else math.nan
        out[key] = stats
    return out


def write_csv(rows: Sequence[Mapping[str, Any]], path: str | os.PathLike[str]) -> None:
    """All rows, columns :data:`COLUMNS`."""
    with open(path, 'w', newline='', encoding='utf-8') as f:
        writer = csv.DictWriter(f, fieldnames=list(COLUMNS))
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (f'{v:.6g}' if isinstance(v, float) else v)
                             for k, v in row.items()})


def read_csv(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """Rows written by :func:`write_csv`, with numbers and booleans restored."""
    with open(path, newline='', encoding='utf-8') as f:
        rows = list(csv.DictReader(f))
    out = []
    for row in rows:
        typed: dict[str, Any] = {}
        for k, v in row.items():
            if k in ('family', 'case', 'engine', 'controller'):
                typed[k] = v
            elif v in ('True', 'False'):
                typed[k] = v == 'True'
            else:
                typed[k] = float(v)
        out.append(typed)
    return out


def _cell(metric: str, value: float) -> str:
    if not math.isfinite(value):
        return '-'
    value *= _SCALE.get(metric, 1.0)
    return f'{value:.3g}' if abs(value) < 100 else f'{value:.0f}'


def summary_table(summary: Mapping[tuple[str, str], Mapping[str, float]],
                  controllers: Sequence[str], family: str) -> str:
    """Markdown table: one line per controller, success and the metric medians (a controller
    run on fewer of the cases than the others says on how many)."""
    head = ['controller', 'success'] + [f'{m} ({UNITS[m]})' for m in METRICS]
    lines = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    most = max((summary[(c, family)]['cases'] for c in controllers if (c, family) in summary),
               default=0.0)
    for name in controllers:
        stats = summary.get((name, family))
        if stats is None:
            continue
        label = (name if stats['cases'] == most
                 else f'{name} ({stats["cases"]:.0f} of {most:.0f} cases)')
        cells = [label, f'{100.0 * stats["success"]:.0f} %']
        cells += [_cell(m, stats[m]) for m in METRICS]
        lines.append('| ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def best_table(summary: Mapping[tuple[str, str], Mapping[str, float]],
               controllers: Sequence[str], families: Sequence[str]) -> str:
    """Markdown: per family, the controller with the highest success rate and the best
    (smallest) median of the headline metrics (ties: all named), among the controllers run on
    all of the family's cases."""
    metrics = ('success', 'cte_rms_conv', 'speed_error_rms', 'time_to_5cm', 'travel_time',
               'torque_peak', 'energy')
    lines = ['| family | ' + ' | '.join(metrics) + ' |', '|' + '---|' * (len(metrics) + 1)]
    for family in families:
        cells = [family]
        most = max((summary[(c, family)]['cases'] for c in controllers
                    if (c, family) in summary), default=0.0)
        every = [c for c in controllers
                 if (c, family) in summary and summary[(c, family)]['cases'] == most]
        for metric in metrics:
            vals = {c: summary[(c, family)][metric] for c in every
                    if math.isfinite(summary[(c, family)][metric])}
            if not vals:
                cells.append('-')
                continue
            pick = max if metric == 'success' else min
            best = pick(vals.values())
            cells.append(', '.join(c for c, v in vals.items() if math.isclose(v, best)))
        lines.append('| ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def report_markdown(rows: Sequence[Mapping[str, Any]], controllers: Sequence[ControllerSpec],
                    *, wall: float, workers: int, title: str = 'Path-following benchmark',
                    figures: Mapping[str, str] | None = None, level: int = 1) -> str:
    """The markdown report: overview, best per family, one table per family, figures."""
    names = [c.name for c in controllers]
    families = list(dict.fromkeys(family_label(r) for r in rows))
    cases = len({(r['family'], r['case']) for r in rows})
    summary = summarize_rows(rows)
    h = '#' * level
    lines = [f'{h} {title}', '',
             f'{cases} cases in {len(families)} families, {len(names)} controllers: '
             f'{len(rows)} closed-loop runs on the pure core in {wall:.1f} s of wall time '
             f'({workers} worker(s)).', '',
             'Controllers (parameter overrides of `dpf_controller`): '
             + '; '.join(f'**{c.name}** `{dict(c.overrides)}`' for c in controllers) + '.', '',
             'Success: converged within 5 cm and reached the end (within 5 cm, at rest). Other '
             'columns: medians over the cases where the metric is defined; cross-track after '
             'first entering 5 cm; speed error until 2 m before the end; energy = positive '
             'work of the motors; travel time = time to reach the end at rest.', '',
             f'{h}# All cases', '', summary_table(summary, names, 'all'), '',
             f'{h}# Best per family', '', best_table(summary, names, families), '']
    for family in families:
        count = len({r['case'] for r in rows if family_label(r) == family})
        lines += [f'{h}# {family} ({count} cases)', '', summary_table(summary, names, family), '']
    for caption, rel in (figures or {}).items():
        lines += [f'{h}# {caption}', '', f'![{caption}]({rel})', '']
    return '\n'.join(lines)


def trace_figures(cases: Sequence[Case], controllers: Sequence[ControllerSpec],
                  wanted: Sequence[str], out: FsPath, prefix: str = '',
                  only: Mapping[str, Collection[str]] | None = None) -> dict[str, str]:
    """Traces of every controller on each wanted case (``FAMILY/CASE``; missing ones are
    skipped; a controller of ``only`` on its own cases only), as PNGs in ``out``:
    ``{caption: prefix + file name}``."""
    only = only or {}
    from dpf_control.analysis.compare_plots import plot_traces

    figures = {}
    by_key = {f'{c.family}/{c.name}': c for c in cases}
    for key in wanted:
        case = by_key.get(key)
        if case is None:
            continue
        runs = [(ctl.name, simulate(case, ctl)) for ctl in controllers
                if ctl.name not in only or key in only[ctl.name]]
        name = f'traces_{case.family}_{case.name}.png'
        plot_traces(runs, f'{key}: cross-track error and speed', out / name)
        figures[f'Traces on {key}'] = prefix + name
    return figures


def run_benchmark(cases: Sequence[Case], controllers: Sequence[ControllerSpec], out: FsPath, *,
                  workers: int = 2, pool: Any = None, progress: Any = None, plots: bool = True,
                  trace_cases: Sequence[str] = (), prefix: str = '',
                  title: str = 'Path-following benchmark', level: int = 1,
                  executor: Executor | None = None, store: ChunkStore | None = None,
                  only: Mapping[str, Collection[str]] | None = None,
                  ) -> tuple[list[dict[str, Any]], str]:
    """Run every controller on every case, write ``out/results.csv`` and the figures
    (``families.png``, one trace figure per ``trace_cases`` entry), and return the rows and
    the markdown report (figure links are ``prefix`` + file name). ``dpf_compare`` and the
    demo's short benchmark both run this; ``executor``, ``pool``, ``store``, ``only`` as for
    :func:`run_all` (the store is removed once ``results.csv`` is written; a controller of
    ``only`` is drawn on the trace cases among its own)."""
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    own = executor is None and pool is None
    run_on: Executor = (executor if executor is not None else PoolExecutor(pool)
                        if pool is not None else LocalExecutor(max(1, workers)))
    try:
        rows = run_all(cases, controllers, progress=progress, executor=run_on, store=store,
                       only=only)
        used = run_on.slots
    finally:
        if own:
            run_on.close()
    wall = time.monotonic() - t0
    write_csv(rows, out / 'results.csv')
    if store is not None:
        store.remove()
    figures: dict[str, str] = {}
    if plots:
        from dpf_control.analysis.compare_plots import plot_families

        names = [c.name for c in controllers]
        families = list(dict.fromkeys(family_label(r) for r in rows))
        plot_families(summarize_rows(rows), names, families, out / 'families.png')
        figures['Success and cross-track RMS per family'] = prefix + 'families.png'
        figures.update(trace_figures(cases, controllers, trace_cases, out, prefix, only))
    report = report_markdown(rows, controllers, wall=wall, workers=used, title=title,
                             figures=figures, level=level)
    return rows, report
