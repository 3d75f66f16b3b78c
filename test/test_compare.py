"""The benchmark suite, ``dpf_compare``'s core (rows, summaries, report) and its command line."""

from __future__ import annotations

import csv
import math
from pathlib import Path as FsPath

import numpy as np
import pytest

from dpf_control.analysis.benchmark import (
    GENERATED,
    RANDOM_FAMILIES,
    benchmark_dir,
    family_files,
    family_text,
)
from dpf_control.analysis.compare import (
    COLUMNS,
    Case,
    CompareError,
    ControllerSpec,
    case_config,
    load_cases,
    load_controllers,
    read_csv,
    report_markdown,
    row_of,
    run_all,
    summarize_rows,
    write_csv,
)
from dpf_control.analysis.metrics import run_series
from dpf_control.analysis.scenario import load_runs
from dpf_control.tools.compare import main

TINY = {'name': 'tiny', 'path': 'start 0 0 0; line 3', 'desired_speed': 1.0,
        'duration': 8.0, 'initial': {'y': 0.2}, 'controller': {'stop_at_end': True}}


def test_generated_families_are_the_generators_output() -> None:
    for name in GENERATED:
        shipped = (benchmark_dir() / f'{name}.yaml').read_text(encoding='utf-8')
        assert shipped == family_text(name), f'{name}.yaml differs: regenerate it'


def test_suite_covers_the_families_and_has_200_random_cases() -> None:
    names = {f.stem for f in family_files()}
    assert {'paper', 'mixed_turns', 'tight_arcs', 'long_straights', 'off_path', 'at_speed',
            'plant_mass', 'plant_friction', 'plant_torque_limit', 'plant_noise'} <= names
    random_cases = [r for f in family_files() if f.stem in RANDOM_FAMILIES
                    for r in load_runs(f)]
    assert len(random_cases) >= 200
    curvatures = {math.copysign(1.0, seg.curvature) for r in random_cases
                  for seg in r.path.segments if seg.curvature != 0.0}
    assert curvatures == {-1.0, 1.0}                       # left and right turns
    assert len({r.path.length for r in random_cases}) > 190    # distinct paths
    away = [r for r in random_cases if r.scenario == 'random_away']
    assert all(abs(math.cos(r.initial_pose[2])) > 0.85 and math.cos(r.initial_pose[2]) < 0
               for r in away)


def test_every_case_configures_every_shipped_controller() -> None:
    controllers = load_controllers()
    assert {c.name for c in controllers} >= {'dynamic', 'rpp', 'stanley', 'tracking'}
    cases = load_cases(family_files())
    assert len(cases) >= 250
    for case in cases:
        for ctl in controllers:
            config = case_config(case, ctl)
            assert config.mode == ctl.overrides['mode']
            assert config.stop_at_end


def test_a_new_controller_is_one_entry_and_its_overrides_win() -> None:
    specs = load_controllers({'controllers': {'dynamic': {'mode': 'path_following'},
                                              'soft': {'mode': 'path_following', 'k_p': 0.5},
                                              'short': {'mode': 'stanley',
                                                        'stop_at_end': False}}})
    case = Case('tiny', load_runs(TINY)[0])
    by_name = {s.name: s for s in specs}
    assert case_config(case, by_name['soft']).gains.k_p == 0.5
    assert case_config(case, by_name['soft']).stop_at_end           # the case's own setting
    assert not case_config(case, by_name['short']).stop_at_end      # overridden
    assert [s.name for s in load_controllers({'controllers': {'a': {}, 'b': {}}}, ['b'])] \
        == ['b']


@pytest.mark.parametrize('data, match', [
    ({'controllers': {'x': {'no_such_param': 1}}}, 'unknown parameter'),
    ({'controllers': {'x': [1, 2]}}, 'expected a mapping'),
    ({'controllers': {}}, 'non-empty'),
    ({'nothing': 1}, 'non-empty'),
])
def test_bad_controller_lists_are_refused(data, match) -> None:
    with pytest.raises(CompareError, match=match):
        load_controllers(data)


def test_a_controller_named_twice_in_a_file_is_refused(tmp_path: FsPath, capsys) -> None:
    """YAML keeps the last of two equal keys: the first controller vanished without a word."""
    listed = tmp_path / 'controllers.yaml'
    listed.write_text('controllers:\n  fast: {mode: stanley}\n  slow: {mode: stanley}\n'
                      '  fast: {mode: regulated_pure_pursuit}\n', encoding='utf-8')
    with pytest.raises(CompareError, match=f"{listed}: key 'fast' given twice \\(line 4\\)"):
        load_controllers(listed)
    assert main(['--controller-file', str(listed), '--out', str(tmp_path / 'out'),
                 '--quiet']) == 1
    err = capsys.readouterr().err
    assert f"dpf_compare: error: {listed}: key 'fast' given twice (line 4)" in err


def test_unknown_names_are_refused() -> None:
    with pytest.raises(CompareError, match='unknown controller'):
        load_controllers(None, ['nope'])
    with pytest.raises(CompareError, match='unknown famil'):
        load_cases(family_files(), ['nope'])
    case = Case('tiny', load_runs(TINY)[0])
    with pytest.raises(CompareError, match='controller bad on tiny/tiny'):
        case_config(case, ControllerSpec('bad', {'mode': 'nope'}))


def test_row_metrics_of_a_known_motion() -> None:
    """``P_o`` along y = 0.5 exp(-t/2) at 1 m/s to x = 10, then at rest (metrics' example)."""
    t = np.round(np.arange(0.0, 15.0 + 1e-9, 0.01), 10)
    moving = t < 10.0
    x = np.where(moving, t, 10.0)
    y = 0.5 * np.exp(-t / 2.0)
    v = np.where(moving, 1.0, 0.0)
    zero = np.zeros_like(t)
    tau = np.column_stack([np.full_like(t, 2.0), np.full_like(t, -1.0)])
    case = Case('synthetic', load_runs({**TINY, 'path': 'start 0 0 0; line 10'})[0])
    series = run_series(t, x, y, zero, v, zero, tau, 1.0, case.run.path, d=0.3, L=-0.3)
    row = row_of(case, ControllerSpec('c'), series, 0.0)
    assert row['success'] and row['converged'] and row['end_reached']
    assert row['time_to_5cm'] == pytest.approx(2.0 * math.log(10.0), abs=1e-3)
    assert row['time_to_1cm'] == pytest.approx(2.0 * math.log(50.0), abs=1e-3)
    assert row['travel_time'] == pytest.approx(10.0)
    assert row['speed_error_rms'] == pytest.approx(0.0)     # the stop is not speed error
    assert row['torque_peak'] == 2.0
    assert row['overshoot'] == 0.0
    assert set(row) == set(COLUMNS)


def test_summaries_are_success_rates_and_medians_of_defined_values() -> None:
    base = {k: math.nan for k in COLUMNS}
    rows = [{**base, 'family': 'f', 'case': str(i), 'controller': 'c', 'success': ok,
             'time_to_5cm': t5} for i, (ok, t5) in enumerate(
                 [(True, 1.0), (True, 3.0), (False, math.nan), (True, 2.0)])]
    rows.append({**base, 'family': 'g', 'case': 'x', 'controller': 'c', 'success': False,
                 'time_to_5cm': 10.0})
    summary = summarize_rows(rows)
    assert summary[('c', 'f')]['success'] == 0.75
    assert summary[('c', 'f')]['time_to_5cm'] == 2.0
    assert summary[('c', 'all')]['success'] == 0.6
    assert summary[('c', 'all')]['time_to_5cm'] == 2.5
    assert math.isnan(summary[('c', 'g')]['travel_time'])


def test_processes_reproduce_the_scalar_run_and_csv_round_trips(tmp_path: FsPath) -> None:
    cases = [Case('tiny', run) for run in load_runs({**TINY, 'variants': [
        {'name': 'a'}, {'name': 'b', 'initial': {'y': -0.3}}]})]
    controllers = load_controllers({'controllers': {'rpp': {'mode': 'regulated_pure_pursuit'},
                                                    'dynamic': {'mode': 'path_following'}}})
    one = run_all(cases, controllers, workers=1)
    two = run_all(cases, controllers, workers=2)
    assert [(r['case'], r['controller']) for r in one] == [
        ('a', 'rpp'), ('a', 'dynamic'), ('b', 'rpp'), ('b', 'dynamic')]
    for a, b in zip(one, two, strict=True):
        assert {k: v for k, v in a.items() if k != 'wall_time'} == pytest.approx(
            {k: v for k, v in b.items() if k != 'wall_time'}, nan_ok=True)
    write_csv(one, tmp_path / 'r.csv')
    back = read_csv(tmp_path / 'r.csv')
    assert back[0]['success'] is one[0]['success']
    assert back[0]['time_to_5cm'] == pytest.approx(one[0]['time_to_5cm'], rel=1e-5)
    text = report_markdown(one, controllers, wall=1.0, workers=1)
    assert '2 cases in 1 families, 2 controllers: 4 closed-loop runs' in text
    assert '| rpp | 100 % |' in text and '## tiny (2 cases)' in text


def test_cli_writes_csv_report_and_figures(tmp_path: FsPath, capsys) -> None:
    out = tmp_path / 'out'
    code = main(['--families', 'tight_arcs', '--limit', '1', '--controllers', 'rpp', 'stanley',
                 '--workers', '1', '--out', str(out), '--trace-case',
                 'tight_arcs/hairpins_r1.5', '--quiet'])
    assert code == 0
    with open(out / 'results.csv', newline='') as f:
        rows = list(csv.DictReader(f))
    assert [(r['case'], r['controller']) for r in rows] == [
        ('hairpins_r1.5', 'rpp'), ('hairpins_r1.5', 'stanley')]
    report = (out / 'report.md').read_text()
    assert '## tight_arcs (1 cases)' in report and '| stanley |' in report
    assert (out / 'families.png').stat().st_size > 1000
    assert (out / 'traces_tight_arcs_hairpins_r1.5.png').stat().st_size > 1000
    assert 'traces_tight_arcs_hairpins_r1.5.png' in report


@pytest.mark.parametrize('argv, code, message', [
    (['--workers', '0'], 2, '--workers'),
    (['--workers', '1000'], 2, 'argument --workers: must be in [1, 64], got 1000'),
    (['--limit', '0'], 2, '--limit'),
    (['--trace-case', 'nofamily'], 2, '--trace-case'),
    (['--families', 'nope'], 1, 'dpf_compare: error: unknown famil'),
    (['--suite', '/nonexistent'], 1, 'dpf_compare: error: --suite /nonexistent'),
    (['--controllers', 'nope'], 1, 'dpf_compare: error: unknown controller'),
])
def test_cli_errors(argv, code, message, tmp_path: FsPath, capsys) -> None:
    if code == 2:
        with pytest.raises(SystemExit) as exc:
            main([*argv, '--out', str(tmp_path)])
        assert exc.value.code == 2
    else:
        assert main([*argv, '--out', str(tmp_path), '--quiet']) == 1
    err = capsys.readouterr().err
    assert message in err
    assert 'Traceback' not in err


def test_demo_benchmark_section(tmp_path: FsPath) -> None:
    from dpf_control.tools import demo
    text = '\n'.join(demo.benchmark_section(tmp_path, None, {'tight_arcs': 1}))
    assert text.startswith('## Benchmark (short)')
    assert '### tight_arcs (1 cases)' in text and '| rpp |' in text
    traces = 'traces_tight_arcs_hairpins_r1.5.png'
    assert f'![Traces on tight_arcs/hairpins_r1.5](benchmark/{traces})' in text
    for name in ('results.csv', 'families.png', traces):
        assert (tmp_path / 'benchmark' / name).stat().st_size > 500
    assert demo.benchmark_section(tmp_path, None, None) == []


def test_cli_debug_shows_the_traceback_and_ros_args_are_accepted(tmp_path: FsPath,
                                                                  capsys) -> None:
    assert main(['--families', 'nope', '--out', str(tmp_path), '--quiet', '--debug',
                 '--ros-args', '-p', 'x:=1']) == 1
    err = capsys.readouterr().err
    assert 'Traceback' in err and err.rstrip().endswith(
        "dpf_compare: error: unknown famil(y/ies) ['nope']; known: " + str(
            sorted(f.stem for f in family_files())))


def test_an_interrupted_comparison_keeps_its_chunks_and_resume_completes_it(
        tmp_path: FsPath, capsys) -> None:
    """Stopped after one chunk (the runs of one controller batched together): that chunk is
    on disk; ``dpf_compare --resume`` (the same arguments) takes it as it is (its rows, wall
    times included) and runs the others only."""
    from dpf_control.analysis.chunk_store import ChunkStore
    from dpf_control.analysis.executor import LocalExecutor

    out = tmp_path / 'out'
    argv = ['--families', 'tight_arcs', 'off_path', '--limit', '2', '--controllers', 'rpp',
            'stanley', '--workers', '1', '--out', str(out), '--no-plots', '--quiet']
    cases = load_cases(family_files(), ['tight_arcs', 'off_path'], 2)
    controllers = load_controllers(None, ['rpp', 'stanley'])
    store = ChunkStore(out / 'results.parts')

    def stop_after_one(runs, total, done, count) -> None:
        if done == 1:
            raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        run_all(cases, controllers, executor=LocalExecutor(1), store=store,
                progress=stop_after_one)
    (kept,) = store.finished()
    kept_rows = store.read(kept)
    assert len(kept_rows) == 4                         # one controller's four runs

    with pytest.raises(SystemExit) as stop:             # not lost by a run without --resume
        main(argv)
    assert stop.value.code == 2
    assert 'holds an interrupted comparison' in capsys.readouterr().err
    assert main([*argv, '--resume']) == 0
    assert '4 of 8 runs taken from the interrupted comparison' in capsys.readouterr().err
    assert not store.folder.exists()
    rows = read_csv(out / 'results.csv')
    assert [(r['case'], r['controller']) for r in rows] == [
        (c.name, ctl.name) for c in cases for ctl in controllers]
    by_key = {(r['case'], r['controller']): r for r in rows}
    for row in kept_rows:                                 # taken, not run again
        assert by_key[(row['case'], row['controller'])]['wall_time'] == pytest.approx(
            row['wall_time'], rel=1e-5)
    fresh = run_all(cases, controllers, workers=1)
    for got, want in zip(rows, fresh, strict=True):     # results.csv keeps 6 digits
        for key, value in want.items():
            if isinstance(value, float) and key != 'wall_time':
                assert got[key] == pytest.approx(value, rel=1e-5, nan_ok=True), key
            elif key != 'wall_time':
                assert got[key] == value, key
    with pytest.raises(SystemExit) as stop:
        main([*argv, '--resume'])
    assert stop.value.code == 2


def test_the_readme_controller_examples_are_accepted() -> None:
    """Every ``name: {mode: ...}`` controller line the README shows works as it is written
    (its ``law: robust`` was refused: there is no law of that name)."""
    import re

    import yaml

    readme = (FsPath(__file__).resolve().parents[1] / 'README.md').read_text(encoding='utf-8')
    examples = re.findall(r'`([A-Za-z_]\w*): (\{mode:[^`}]*\})`', readme)
    assert examples, 'the README shows no controller line'
    case = Case('tiny', load_runs(TINY)[0])
    for name, text in examples:
        overrides = yaml.safe_load(' '.join(text.split()))
        (spec,) = load_controllers({'controllers': {name: overrides}})
        case_config(case, spec)


def test_the_traction_family_runs_both_engines_off_the_batch_core() -> None:
    """Slipping wheels and MuJoCo run on the scalar core, given joint states; the engine is a
    column and the summaries keep the engines apart (``traction@mujoco``)."""
    from dpf_control.analysis.compare import batchable, family_label

    cases = load_cases(family_files(), ['traction'])
    assert {c.run.engine for c in cases} == {'native', 'mujoco'}
    assert all(c.run.plant.slip and c.run.plant.torque_limit == 20.0 for c in cases)
    (robust,) = load_controllers(only=['robust'])
    assert not any(batchable(c, robust) for c in cases)
    picked = [c for c in cases if c.name in ('tight_mu0.4_native', 'tight_mu0.4_mujoco')]
    rows = run_all(picked, [robust], workers=1)
    assert {r['engine'] for r in rows} == {'native', 'mujoco'}
    assert all(r['success'] and r['torque_peak'] <= 20.0 + 1e-9 for r in rows), rows
    assert {family_label(r) for r in rows} == {'traction', 'traction@mujoco'}
    assert {k[1] for k in summarize_rows(rows)} == {'all', 'traction', 'traction@mujoco'}


def test_a_controller_on_fewer_cases_says_so_and_is_not_best_of_its_families() -> None:
    """A controller run on some of the cases only (``run_all(only=...)``, the demo's MPPI):
    its line says on how many, and the best-per-family table leaves it out of those families
    where it did not run every case."""
    from dpf_control.analysis.compare import (
        METRICS,
        best_table,
        summarize_rows,
        summary_table,
    )

    metrics = dict.fromkeys(METRICS, 1.0)
    rows = [dict(metrics, controller='full', family='f', case=c, success=True) for c in 'ab']
    rows.append(dict(metrics, controller='part', family='f', case='a', success=True,
                     energy=0.1))
    summary = summarize_rows(rows)
    table = summary_table(summary, ['full', 'part'], 'f')
    assert '| full | 100 % |' in table and '| part (1 of 2 cases) | 100 % |' in table
    assert best_table(summary, ['full', 'part'], ['f']).splitlines()[-1] == (
        '| f | full | full | full | full | full | full | full |')


def test_the_paper_circle_cases_start_where_the_paper_does() -> None:
    """Every circle case of the ``paper`` family starts at (30, 15) (a variant's ``initial``
    replaces its base's whole: one giving only a heading started at the line's (0.8, 0.2))."""
    circles = [c for c in load_cases(family_files(), ['paper']) if c.name.startswith('circle')]
    assert len(circles) == 8
    for case in circles:
        x, y, _ = case.run.initial_pose
        assert math.hypot(x - 30.0, y - 15.0) < 1.0, (case.name, x, y)
