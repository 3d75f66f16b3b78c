"""Parameter sweeps of the closed loop on the batch core (no ROS graph): grids, random samples.

A sweep is a table of runs, one column per swept parameter (:data:`PARAMETERS`), all on one
path; :func:`run_sweep` simulates them with :func:`~dpf_control.core.loop.batch.run_batch` in
chunks (optionally in worker processes) and returns the table with the metrics of
:class:`~dpf_control.core.loop.batch.BatchResult` appended (:data:`METRICS`). Run ``i`` is the
scalar ``closed_loop.run`` with :func:`run_settings` ``(spec, i)``. Every mode of
``dpf_controller`` runs on the batch core: the dynamic laws and the velocity-level peers
(``regulated_pure_pursuit``, ``stanley``: the gains and the law do not apply to them, ``L`` places
Stanley's front point).

Parameters (defaults in brackets):

==================  ===========================================================================
``x``, ``y``        start position (m) of base_link, or of ``P_l`` with ``place='reference'``
                    [the path's start]
``heading_deg``     start heading (deg) [the path's start heading]
``initial_speed``   start forward speed (m/s) [0]
``desired_speed``   ``v_d`` (m/s) [1]
``k_p``, ``k_d``,   outer-loop gains (eqs. 32-33) [the config's]
``k_v``
``L``               reference point ahead of ``P_c`` (m) [the config's]
``m_c_factor``,     plant masses relative to the controller's model (section 3.3.2: 2 = 100 %
``m_w_factor``      modelling error) [1]
``model_m_c_factor``  the controller's model masses relative to the nominal ones [1]
``model_m_w_factor``
``noise_position``  std of the measured x and y (m) [0]; run ``i`` uses seed ``seed + i``
``noise_yaw``       std of the measured yaw (rad) [0]
``wheel_friction``  plant's viscous wheel friction (N m s/rad) [the spec's ``plant_options``]
``coulomb_friction`` plant's dry wheel friction (N m) [the spec's]
``command_delay``   plant's command delay (control periods, an integer) [the spec's]
``payload_mass``,   a payload (kg) at ``(payload_x, payload_y)`` in the frame of base_link (m)
``payload_x``,      [the spec's]
``payload_y``
``law``             the control law, by its index in :data:`dpf_control.core.law.robust.LAWS`
                    (0 = ``paper`` ... 4 = ``adaptive_dob``) [the config's]
==================  ===========================================================================

Limits (:class:`SweepError` beyond): each parameter in its range (:data:`LIMITS`: positions
within 1e6 m, speeds within 100 m/s, gains in ``(0, 1e4]``, mass factors in ``(0, 100]``, ...),
``period`` in ``[1e-4, 0.1]`` s, ``duration`` in
``(0, 3600]`` s and at most :data:`MAX_STEPS` control periods per run, at most :data:`MAX_RUNS`
runs (the table of a million runs is already about 200 MB in memory and on disk) and at most
:data:`MAX_TOTAL_STEPS` control steps in all (about three hours on one worker at the
:data:`STEPS_PER_SECOND` a worker manages). :func:`estimate_seconds` says how long a sweep
will take.

Where the chunks run is :mod:`dpf_control.analysis.executor`'s business (local processes or a
Dask cluster); with a :class:`~dpf_control.analysis.chunk_store.ChunkStore` each finished chunk
is on disk at once, so an interrupted sweep (Ctrl-C, SIGTERM, a dead worker) keeps what
finished and resumes without redoing it. Interrupting :func:`run_sweep` stops the local workers
at once; a local worker that dies (killed, out of memory) is a :class:`WorkerDied`, not a hang.

No printing and no argv here: :mod:`dpf_control.tools.sweep` is the command line.
"""

from __future__ import annotations

import csv
import itertools
import math
import os
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from dpf_control.analysis.chunk_store import digest
from dpf_control.analysis.executor import (
    Chunk,
    Executor,
    LocalExecutor,
    Progress,
    WorkerDied,
    chunk_bounds,
    run_chunks,
)
from dpf_control.analysis.scenario import CONTROL_PERIOD_RANGE, MAX_STEPS
from dpf_control.core.law.controller import ControllerConfig
from dpf_control.core.law.robust import LAWS
from dpf_control.core.loop.batch import run_batch
from dpf_control.core.paths.path import GeometricPath
from dpf_sim.noise import NoiseOptions
from dpf_sim.params import PlantOptions

if TYPE_CHECKING:
    from dpf_control.analysis.chunk_store import ChunkStore

__all__ = [
    'METRICS',
    'PARAMETERS',
    'SweepError',
    'SweepSpec',
    'WorkerDied',
    'check_size',
    'estimate_seconds',
    'grid',
    'random_sample',
    'run_settings',
    'run_sweep',
    'write_csv',
    'write_parquet',
]

PLANT_AXES = ('wheel_friction', 'coulomb_friction', 'command_delay', 'payload_mass',
              'payload_x', 'payload_y')
"""Sweep parameters that are :class:`~dpf_sim.params.PlantOptions` fields."""
PARAMETERS = ('x', 'y', 'heading_deg', 'initial_speed', 'desired_speed', 'k_p', 'k_d', 'k_v',
              'L', 'm_c_factor', 'm_w_factor', 'model_m_c_factor', 'model_m_w_factor',
              'noise_position', 'noise_yaw', *PLANT_AXES, 'law')
"""Names of the parameters a sweep can vary (see the module docstring)."""
METRICS = ('converge_time', 'peak_torque', 'rms_cross_track', 'final_h1', 'final_speed',
           'align_time', 'final_segment', 'finished', 'failure', 'failed')
"""Result columns appended by :func:`run_sweep` (see
:class:`~dpf_control.core.loop.batch.BatchResult`)."""
PLACES = ('base', 'reference')
LIMITS: dict[str, tuple[float, float, bool, str]] = {
    'x': (-1e6, 1e6, False, ' m'), 'y': (-1e6, 1e6, False, ' m'),
    'heading_deg': (-720.0, 720.0, False, ' deg'),
    'initial_speed': (-100.0, 100.0, False, ' m/s'),
    'desired_speed': (-100.0, 100.0, False, ' m/s'),
    'k_p': (0.0, 1e4, True, ''), 'k_d': (0.0, 1e4, True, ''), 'k_v': (0.0, 1e4, True, ''),
    'L': (-1e3, 1e3, False, ' m'),
    'm_c_factor': (0.0, 100.0, True, ''), 'm_w_factor': (0.0, 100.0, True, ''),
    'model_m_c_factor': (0.0, 100.0, True, ''), 'model_m_w_factor': (0.0, 100.0, True, ''),
    'noise_position': (0.0, 10.0, False, ' m'), 'noise_yaw': (0.0, math.pi, False, ' rad'),
    'wheel_friction': (0.0, 100.0, False, ' N m s/rad'),
    'coulomb_friction': (0.0, 100.0, False, ' N m'),
    'command_delay': (0.0, 100.0, False, ' periods'),
    'payload_mass': (0.0, 1e4, False, ' kg'),
    'payload_x': (-100.0, 100.0, False, ' m'), 'payload_y': (-100.0, 100.0, False, ' m'),
    'law': (0.0, float(len(LAWS) - 1), False, ' (index in robust.LAWS)'),
}
"""Range of each parameter: ``(low, high, low excluded, unit)``."""
PERIOD_RANGE = CONTROL_PERIOD_RANGE
"""Shortest and longest control period (s): those of scenarios."""
MAX_DURATION = 3600.0
MAX_RUNS = 1_000_000
MAX_TOTAL_STEPS = 10_000_000_000
"""Most control steps (runs x steps per run) in one sweep."""
STEPS_PER_SECOND = 1_000_000
"""Control steps a worker simulates per second (robots x steps, batches of 1000 runs): a rough
figure for :func:`estimate_seconds`; ``make bench`` row ``core.sweep.runs_per_s`` measures it
on the machine at hand."""


class SweepError(ValueError):
    """A sweep that cannot be built or run: unknown parameter, bad value, bad range."""


@dataclass(frozen=True)
class SweepSpec:
    """Everything but the runs: the path, the base controller and the simulation settings."""

    path: GeometricPath
    config: ControllerConfig = field(default_factory=ControllerConfig)
    duration: float = 20.0
    period: float = 0.01
    substeps: int = 1
    place: str = 'base'
    tolerance: float = 0.05
    hold: float = 0.0
    seed: int = 0
    plant_options: PlantOptions | None = None

    def __post_init__(self) -> None:
        if self.place not in PLACES:
            raise SweepError(f'place must be one of {PLACES}, got {self.place!r}')
        for name in ('duration', 'period', 'tolerance', 'hold'):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value < 0.0 or (name == 'period' and value == 0.0):
                raise SweepError(f'{name} must be a finite number'
                                 f' {"> 0" if name == "period" else ">= 0"}, got {value}')
        low, high = PERIOD_RANGE
        if not low <= self.period <= high:
            raise SweepError(f'period must be in [{low:g}, {high:g}] s, got {self.period:g}')
        if not 0.0 < self.duration <= MAX_DURATION:
            raise SweepError(f'duration must be in (0, {MAX_DURATION:g}] s, '
                             f'got {self.duration:g}')
        if self.steps > MAX_STEPS:
            raise SweepError(f'duration {self.duration:g} s at period {self.period:g} s is '
                             f'{self.steps} steps per run; at most {MAX_STEPS}')
        if int(self.substeps) != self.substeps or not 1 <= self.substeps <= 100:
            raise SweepError(f'substeps must be an integer in [1, 100], got {self.substeps}')

    @property
    def steps(self) -> int:
        """Control steps of one run (states ``0 .. steps``)."""
        return round(self.duration / self.period)

    def defaults(self) -> dict[str, float]:
        """The value of each parameter a sweep does not vary."""
        g, start = self.config.gains, self.path.start
        return {'x': start[0], 'y': start[1],
                'heading_deg': math.degrees(self.path.start_heading), 'initial_speed': 0.0,
                'desired_speed': 1.0, 'k_p': g.k_p, 'k_d': g.k_d, 'k_v': g.k_v,
                'L': self.config.L, 'm_c_factor': 1.0, 'm_w_factor': 1.0,
                'model_m_c_factor': 1.0, 'model_m_w_factor': 1.0, 'noise_position': 0.0,
                'noise_yaw': 0.0,
                **{k: float(getattr(self.plant_options or PlantOptions(), k))
                   for k in PLANT_AXES},
                'law': float(LAWS.index(self.config.law.law))}


def estimate_seconds(runs: int, steps: int, workers: int = 1,
                     rate: float = STEPS_PER_SECOND, local: bool = True) -> float:
    """Rough wall time of ``runs`` runs of ``steps`` control steps on ``workers`` processes
    (``local``: of this machine, so at most as many as its cores count)."""
    if local:
        workers = min(workers, os.cpu_count() or 1)
    return runs * (steps + 1) / (rate * max(1, workers))


def check_size(runs: int, steps: int) -> None:
    """:class:`SweepError` when a sweep is too large (:data:`MAX_RUNS`, total steps)."""
    if runs > MAX_RUNS:
        raise SweepError(f'{runs} runs is too many (at most {MAX_RUNS})')
    total = runs * (steps + 1)
    if total > MAX_TOTAL_STEPS:
        hours = estimate_seconds(runs, steps) / 3600.0
        raise SweepError(f'{runs} runs of {steps} steps is {total:.3g} control steps, about '
                         f'{hours:.0f} h on one worker; at most {MAX_TOTAL_STEPS:.0e} in one '
                         'sweep (split it, or shorten the runs)')


def _check_names(names: Iterator[str] | Sequence[str]) -> None:
    unknown = sorted(set(names) - set(PARAMETERS))
    if unknown:
        raise SweepError(f'unknown parameter(s) {unknown}; known: {", ".join(PARAMETERS)}')


def grid(axes: Mapping[str, Sequence[float]]) -> dict[str, np.ndarray]:
    """All combinations of the axis values (the first axis varies slowest)."""
    _check_names(list(axes))
    for name, values in axes.items():
        if len(values) == 0:
            raise SweepError(f'axis {name} has no values')
    combos = list(itertools.product(*(list(map(float, v)) for v in axes.values())))
    return {name: np.array([c[j] for c in combos]) for j, name in enumerate(axes)}


def random_sample(ranges: Mapping[str, tuple[float, float]], count: int, seed: int = 0
                  ) -> dict[str, np.ndarray]:
    """``count`` runs with each parameter uniform in its ``(low, high)`` range."""
    _check_names(list(ranges))
    if count < 1:
        raise SweepError(f'need at least one run, got {count}')
    rng = np.random.default_rng(seed)
    out = {}
    for name, (low, high) in ranges.items():
        if not (math.isfinite(low) and math.isfinite(high) and low <= high):
            raise SweepError(f'range of {name} must be finite with low <= high, got '
                             f'{low}:{high}')
        out[name] = rng.uniform(low, high, count)
    return out


def _complete(spec: SweepSpec, runs: Mapping[str, Sequence[float] | np.ndarray]
              ) -> dict[str, np.ndarray]:
    _check_names(list(runs))
    lengths = {len(v) for v in runs.values()}
    if len(lengths) > 1:
        raise SweepError(f'all run columns must have one length, got {sorted(lengths)}')
    n = lengths.pop() if lengths else 1
    if n == 0:
        raise SweepError('no runs')
    table = {}
    for name, default in spec.defaults().items():
        values = np.asarray(runs[name], dtype=float) if name in runs else np.full(n, default)
        if not np.all(np.isfinite(values)):
            raise SweepError(f'parameter {name} must be finite')
        low, high, open_low, unit = LIMITS[name]
        bad = (values <= low if open_low else values < low) | (values > high)
        if bad.any():
            index = int(np.flatnonzero(bad)[0])
            raise SweepError(f'parameter {name} must be in {"(" if open_low else "["}{low:g}, '
                             f'{high:g}]{unit}, got {values[index]:g} (run {index})')
        table[name] = values
    return table


class _Builder:
    """Controller configs, plant params and noise of runs, cached by their values."""

    def __init__(self, spec: SweepSpec) -> None:
        self.spec = spec
        self._configs: dict[tuple[float, ...], ControllerConfig] = {}

    def config(self, row: Mapping[str, float], index: int) -> ControllerConfig:
        key = tuple(row[k] for k in ('k_p', 'k_d', 'k_v', 'L', 'model_m_c_factor',
                                     'model_m_w_factor', 'law'))
        cfg = self._configs.get(key)
        if cfg is None:
            base = self.spec.config
            try:
                gains = replace(base.gains, k_p=row['k_p'], k_d=row['k_d'], k_v=row['k_v'])
                model = base.model.with_mass_factors(row['model_m_c_factor'],
                                                     row['model_m_w_factor'])
                code = row['law']
                if code != int(code) or not 0 <= code < len(LAWS):
                    raise ValueError(f'law must be an index 0..{len(LAWS) - 1} into {LAWS}, '
                                     f'got {code}')
                law = replace(base.law, law=LAWS[int(code)])
                cfg = replace(base, gains=gains, L=row['L'], model=model, law=law)
            except ValueError as err:
                raise SweepError(f'run {index}: {err}') from err
            self._configs[key] = cfg
        return cfg


def run_settings(spec: SweepSpec, runs: Mapping[str, Sequence[float] | np.ndarray],
                 index: int) -> dict[str, Any]:
    """Keyword arguments of ``closed_loop.run(spec.path, **settings)`` for run ``index``."""
    table = _complete(spec, runs)
    row = {name: float(col[index]) for name, col in table.items()}
    return _settings(spec, _Builder(spec), row, index)


def _settings(spec: SweepSpec, builder: _Builder, row: Mapping[str, float], index: int
              ) -> dict[str, Any]:
    cfg = builder.config(row, index)
    yaw = math.radians(row['heading_deg'])
    x, y = row['x'], row['y']
    if spec.place == 'reference':
        e = cfg.model.d + cfg.L
        x, y = x - e * math.cos(yaw), y - e * math.sin(yaw)
    try:
        plant = cfg.model.with_mass_factors(row['m_c_factor'], row['m_w_factor'])
        noise = NoiseOptions(position=row['noise_position'], yaw=row['noise_yaw'],
                             seed=spec.seed + index)
        delay = row['command_delay']
        if delay != int(delay):
            raise ValueError(f'command_delay must be an integer, got {delay}')
        axes: dict[str, Any] = {k: row[k] for k in PLANT_AXES if k != 'command_delay'}
        options = replace(spec.plant_options or PlantOptions(), **axes,
                          command_delay=int(delay))
    except ValueError as err:
        raise SweepError(f'run {index}: {err}') from err
    return {'config': cfg, 'plant_params': plant, 'plant_options': options,
            'initial_pose': (x, y, yaw), 'initial_speed': row['initial_speed'],
            'desired_speed': row['desired_speed'], 'duration': spec.duration,
            'period': spec.period, 'substeps': int(spec.substeps),
            'noise': noise if noise.enabled else None}


def _run_chunk(job: tuple[SweepSpec, dict[str, np.ndarray], int]) -> dict[str, np.ndarray]:
    """Simulate the runs ``start .. start + len`` of a completed table (a worker's task)."""
    spec, table, start = job
    builder = _Builder(spec)
    n = len(next(iter(table.values())))
    settings = [_settings(spec, builder, {k: float(v[j]) for k, v in table.items()},
                          start + j) for j in range(n)]
    noise = [s['noise'] or NoiseOptions() for s in settings]
    result = run_batch(
        spec.path, [s['config'] for s in settings],
        initial_poses=[s['initial_pose'] for s in settings],
        initial_speeds=table['initial_speed'], desired_speeds=table['desired_speed'],
        plant_params=[s['plant_params'] for s in settings],
        plant_options=[s['plant_options'] for s in settings], duration=spec.duration,
        period=spec.period,
        substeps=int(spec.substeps), noise=noise, converge_tolerance=spec.tolerance,
        hold=spec.hold)
    return result.columns()


def run_sweep(spec: SweepSpec, runs: Mapping[str, Sequence[float] | np.ndarray], *,
              workers: int = 1, chunk: int = 1000, executor: Executor | None = None,
              store: ChunkStore | None = None, progress: Progress | None = None
              ) -> dict[str, np.ndarray]:
    """Simulate every run; returns the table: ``run`` (index), the parameters, the metrics.

    The runs go in chunks of at most ``chunk`` to ``executor`` (default: a
    :class:`~dpf_control.analysis.executor.LocalExecutor` of ``workers`` processes), fewer per
    chunk when there are fewer than two chunks per worker. With ``store``
    (:class:`~dpf_control.analysis.chunk_store.ChunkStore`) each finished chunk is written to
    disk as it arrives; a store that holds this sweep already (interrupted) is resumed: its
    chunks are cut again as they were, and those finished are read back, not run.
    ``progress(runs_done, runs_total, chunks_done, chunks_total)`` is called before the first
    chunk (with what the store holds) and after each.
    """
    if workers < 1 or chunk < 1:
        raise SweepError(f'workers and chunk must be >= 1, got {workers}, {chunk}')
    table = _complete(spec, runs)
    n = len(table['x'])
    check_size(n, spec.steps)
    _Builder(spec).config({k: float(v[0]) for k, v in table.items()}, 0)  # fail early
    own = executor is None
    run_on = LocalExecutor(workers) if executor is None else executor
    try:
        if store is not None and store.exists():
            info = store.resume(STORE_KIND, digest(spec, table))
            bounds = [(int(a), int(b)) for a, b in info['bounds']]
        else:
            bounds = chunk_bounds(n, chunk, run_on.slots)
            if store is not None:
                store.start(STORE_KIND, digest(spec, table), [_key(a, b) for a, b in bounds],
                            {'bounds': bounds, 'runs': n})
        chunks = [Chunk(_key(a, b), _run_chunk, ((spec, {k: v[a:b] for k, v in table.items()},
                                                  a),), b - a) for a, b in bounds]
        parts = run_chunks(run_on, chunks, store=store, progress=progress)
    finally:
        if own:
            run_on.close()
    out: dict[str, np.ndarray] = {'run': np.arange(n)}
    out.update(table)
    for name in METRICS:
        out[name] = np.concatenate([p[name] for p in parts])
    return out


STORE_KIND = 'dpf_sweep'
"""What a sweep's :class:`~dpf_control.analysis.chunk_store.ChunkStore` says it holds."""


def _key(start: int, stop: int) -> str:
    return f'runs-{start}-{stop}'


# --- writing ------------------------------------------------------------------------------------

def _cell(value: Any) -> str:
    if isinstance(value, bool | np.bool_):
        return '1' if value else '0'
    if isinstance(value, int | np.integer):
        return str(int(value))
    return repr(float(value))


def write_csv(table: Mapping[str, np.ndarray], path: str | os.PathLike[str]) -> None:
    """The table as CSV: a header row, floats written to round trip (``nan`` for none)."""
    names = list(table)
    with open(path, 'w', newline='', encoding='utf-8') as f:
        writer = csv.writer(f)
        writer.writerow(names)
        columns = [table[name].tolist() for name in names]
        for row in zip(*columns, strict=True):
            writer.writerow([_cell(v) for v in row])


def write_parquet(table: Mapping[str, np.ndarray], path: str | os.PathLike[str]) -> None:
    """The table as Parquet (needs ``pyarrow``; :class:`ImportError` without it)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.table({k: np.asarray(v) for k, v in table.items()}), os.fspath(path))
