"""Sweeps: the importable core against single scalar runs, and the ``dpf_sweep`` command line."""

from __future__ import annotations

import csv
import math
import os

import numpy as np
import pytest

from dpf_control.analysis.sweep import (
    METRICS,
    PARAMETERS,
    SweepError,
    SweepSpec,
    grid,
    random_sample,
    run_settings,
    run_sweep,
    write_csv,
)
from dpf_control.core.law.controller import ControllerConfig
from dpf_control.core.loop import closed_loop
from dpf_control.core.paths.path import GeometricPath
from dpf_control.core.paths.pathspec import parse_spec_text
from dpf_control.tools.sweep import main
from dpf_sim.params import PlantOptions

CIRCLE = parse_spec_text('start 30 20 90; arc 10 360')
MIXED = parse_spec_text('start 0 0 0; line 4; arc 3 90; line 3')
PNG = b'\x89PNG\r\n\x1a\n'


def scalar_metrics(trace: closed_loop.Trace, path: GeometricPath, e: float, tol: float = 0.05
                   ) -> dict[str, float]:
    """The sweep's metrics computed from a whole scalar trace. The cross-track ``h`` is the
    true one, of ``P_l = P_o + e X`` to the controller's segment (``trace.h1`` is measured)."""
    h = np.array([path.segments[seg].project(x + e * math.cos(yaw), y + e * math.sin(yaw))
                  .distance for x, y, yaw, seg in zip(trace.x, trace.y, trace.yaw,
                                                      trace.segment, strict=True)])
    bad = np.flatnonzero(~(np.abs(h) < tol))
    last = -1 if bad.size == 0 else int(bad[-1])
    converge = math.nan if last == len(trace.t) - 1 else float(trace.t[last + 1])
    after = h[last + 1:]
    return {'converge_time': converge, 'peak_torque': float(np.max(np.abs(trace.tau))),
            'rms_cross_track': math.sqrt(float(np.mean(after**2))) if after.size else math.nan,
            'final_h1': float(h[-1]), 'final_speed': float(trace.v[-1]),
            'final_segment': float(trace.segment[-1])}


def check_against_scalar(spec: SweepSpec, runs: dict, table: dict) -> None:
    for i in range(len(table['run'])):
        settings = run_settings(spec, runs, i)
        trace = closed_loop.run(spec.path, **settings)
        e = settings['config'].model.d + settings['config'].L
        if settings['noise'] is None:
            np.testing.assert_allclose(trace.h1, [
                spec.path.segments[s].project(x + e * math.cos(a), y + e * math.sin(a)).distance
                for x, y, a, s in zip(trace.x, trace.y, trace.yaw, trace.segment, strict=True)],
                rtol=0.0, atol=1e-12)
        for name, value in scalar_metrics(trace, spec.path, e, spec.tolerance).items():
            got = float(table[name][i])
            if math.isnan(value):
                assert math.isnan(got), (name, i)
            else:
                assert got == pytest.approx(value, rel=1e-9, abs=1e-9), (name, i)


def test_grid_runs_agree_with_single_scalar_runs() -> None:
    spec = SweepSpec(path=CIRCLE, config=ControllerConfig(stop_at_end=False), duration=12.0,
                     place='reference')
    runs = grid({'heading_deg': [-26.6, 0.0, 153.4], 'initial_speed': [0.0, 5.0]})
    runs.update(x=[30.0] * 6, y=[15.0] * 6, desired_speed=[1.414] * 6)
    table = run_sweep(spec, runs)
    assert list(table) == ['run', *PARAMETERS, *METRICS]
    assert table['heading_deg'].tolist() == [-26.6, -26.6, 0.0, 0.0, 153.4, 153.4]
    assert table['initial_speed'].tolist() == [0.0, 5.0] * 3
    assert table['k_p'].tolist() == [1.0] * 6                 # defaults fill the rest
    check_against_scalar(spec, runs, table)
    # place='reference' puts P_l (here P_c, L = 0) at (x, y)
    x, y, yaw = run_settings(spec, runs, 4)['initial_pose']
    assert (x + 0.3 * math.cos(yaw), y + 0.3 * math.sin(yaw)) == pytest.approx((30.0, 15.0))
    assert math.degrees(yaw) == pytest.approx(153.4)


def test_gains_masses_and_noise_per_run_in_workers() -> None:
    """Different configs, plant and model masses and noise per run, in two processes."""
    spec = SweepSpec(path=MIXED, duration=8.0, seed=5)
    runs = {'k_p': [1.0, 2.0, 1.0, 0.5], 'L': [0.0, 0.2, -0.8, 0.0],
            'desired_speed': [1.0, 1.0, -1.0, 2.0], 'm_c_factor': [1.0, 2.0, 1.0, 0.5],
            'model_m_w_factor': [1.0, 1.0, 3.0, 1.0], 'noise_position': [0.0, 0.0, 0.02, 0.0],
            'y': [0.5, -0.5, 0.3, 0.0]}
    serial = run_sweep(spec, runs)
    parallel = run_sweep(spec, runs, workers=2, chunk=1)
    for name in METRICS:
        np.testing.assert_array_equal(serial[name], parallel[name])
    check_against_scalar(spec, runs, serial)
    assert run_settings(spec, runs, 2)['noise'].seed == 7
    assert run_settings(spec, runs, 1)['plant_params'].m_c == 60.0


def test_plant_effect_and_law_axes_agree_with_single_scalar_runs() -> None:
    """The new axes: friction (viscous, dry), command delay, payload, law (by index)."""
    spec = SweepSpec(path=MIXED, config=ControllerConfig(stop_at_end=False), duration=8.0)
    runs = grid({'law': [0.0, 2.0, 4.0], 'coulomb_friction': [0.0, 1.0]})
    runs.update(wheel_friction=[0.3] * 6, command_delay=[1.0, 0.0] * 3,
                payload_mass=[0.0, 0.0, 10.0, 0.0, 0.0, 15.0], payload_y=[0.1] * 6,
                m_c_factor=[2.0] * 6, y=[0.5] * 6)
    table = run_sweep(spec, runs)
    check_against_scalar(spec, runs, table)
    settings = run_settings(spec, runs, 5)
    assert settings['config'].law.law == 'adaptive_dob'
    assert settings['plant_options'] == PlantOptions(
        wheel_friction=0.3, coulomb_friction=1.0, payload_mass=15.0, payload_y=0.1)
    assert run_settings(spec, runs, 0)['plant_options'].command_delay == 1
    # the laws differ on this plant: the robust ones end nearer the path than the paper's
    assert abs(table['final_h1'][4]) < abs(table['final_h1'][0])
    for bad in ({'law': [1.5]}, {'law': [7.0]}, {'command_delay': [0.5]},
                {'payload_mass': [-1.0]}):
        with pytest.raises(SweepError, match='run 0'):
            run_sweep(spec, bad)


def test_random_sample_is_seeded_and_in_range() -> None:
    a = random_sample({'heading_deg': (-90.0, 90.0), 'k_d': (2.0, 3.0)}, 200, seed=3)
    b = random_sample({'heading_deg': (-90.0, 90.0), 'k_d': (2.0, 3.0)}, 200, seed=3)
    np.testing.assert_array_equal(a['heading_deg'], b['heading_deg'])
    assert a['k_d'].min() >= 2.0 and a['k_d'].max() <= 3.0
    assert np.ptp(a['heading_deg']) > 150.0


def test_core_errors() -> None:
    spec = SweepSpec(path=CIRCLE)
    with pytest.raises(SweepError, match='unknown parameter'):
        grid({'speed': [1.0]})
    with pytest.raises(SweepError, match='singular'):
        run_sweep(spec, {'L': [-0.3]})
    with pytest.raises(SweepError, match='one length'):
        run_sweep(spec, {'k_p': [1.0, 2.0], 'k_d': [2.0]})
    with pytest.raises(SweepError, match=r'parameter k_p must be in \(0, 10000\]'):
        run_sweep(spec, {'k_p': [1.0, -1.0]})
    with pytest.raises(SweepError, match='place'):
        SweepSpec(path=CIRCLE, place='centre')


def read_csv(path: str) -> tuple[list[str], list[list[str]]]:
    with open(path, newline='', encoding='utf-8') as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def test_main_writes_csv_and_heat_maps(tmp_path: os.PathLike[str],
                                       capsys: pytest.CaptureFixture[str]) -> None:
    out = os.path.join(tmp_path, 'sweep')
    code = main(['--place', 'reference', '--set', 'x=30', 'y=15', 'desired_speed=1.414',
                 '--grid', 'heading_deg=-30:30:30', 'initial_speed=0,2.5', '--duration', '6',
                 '--no-stop', '--workers', '2', '--chunk', '2', '--out', out])
    assert code == 0
    header, rows = read_csv(os.path.join(out, 'sweep.csv'))
    assert header == ['run', *PARAMETERS, *METRICS]
    assert len(rows) == 6
    col = {name: [row[j] for row in rows] for j, name in enumerate(header)}
    assert [float(v) for v in col['heading_deg']] == [-30.0, -30.0, 0.0, 0.0, 30.0, 30.0]
    assert set(col['failed']) <= {'0', '1'}
    spec = SweepSpec(path=CIRCLE, config=ControllerConfig(stop_at_end=False), duration=6.0,
                     place='reference')
    runs = grid({'heading_deg': [-30.0, 0.0, 30.0], 'initial_speed': [0.0, 2.5]})
    runs.update(x=[30.0] * 6, y=[15.0] * 6, desired_speed=[1.414] * 6)
    table = run_sweep(spec, runs)
    for name in ('peak_torque', 'final_h1', 'rms_cross_track', 'converge_time'):
        assert [float(v) for v in col[name]] == pytest.approx(table[name].tolist(), nan_ok=True)
    for figure in ('converge_time', 'peak_torque', 'failed'):
        with open(os.path.join(out, f'heatmap_{figure}.png'), 'rb') as f:
            assert f.read(8) == PNG
    captured = capsys.readouterr()
    assert '6 runs' in captured.out
    assert 'dpf_sweep: 6 runs x 600 steps, about ' in captured.err


def test_every_set_grid_and_range_option_counts(tmp_path: os.PathLike[str]) -> None:
    """Options given more than once add up (argparse kept only the last one of each)."""
    out = os.path.join(tmp_path, 'sets')
    assert main(['--path', 'start 0 0 0; line 30', '--set', 'x=1', '--set', 'y=0.5',
                 '--grid', 'k_p=1,2', '--grid', 'k_d=2.5,3', '--duration', '0.2', '--quiet',
                 '--workers', '1', '--no-plot', '--out', out]) == 0
    header, rows = read_csv(os.path.join(out, 'sweep.csv'))
    col = {name: [float(row[j]) for row in rows] for j, name in enumerate(header)}
    assert col['x'] == [1.0] * 4 and col['y'] == [0.5] * 4
    assert col['k_p'] == [1.0, 1.0, 2.0, 2.0] and col['k_d'] == [2.5, 3.0, 2.5, 3.0]


def test_main_random_sample_with_scatter(tmp_path: os.PathLike[str]) -> None:
    out = os.path.join(tmp_path, 'random')
    code = main(['--path', 'start 0 0 0; line 30', '--random', '5', '--range',
                 'heading_deg=-90:90', 'm_c_factor=1:2', '--duration', '3', '--quiet',
                 '--workers', '1', '--out', out])
    assert code == 0
    header, rows = read_csv(os.path.join(out, 'sweep.csv'))
    factors = [float(row[header.index('m_c_factor')]) for row in rows]
    assert len(rows) == 5 and all(1.0 <= f <= 2.0 for f in factors)
    assert os.path.exists(os.path.join(out, 'heatmap_failed.png'))


def test_csv_round_trip(tmp_path: os.PathLike[str]) -> None:
    table = {'run': np.arange(3), 'a': np.array([0.1, math.nan, -1e-300]),
             'ok': np.array([True, False, True])}
    name = os.path.join(tmp_path, 't.csv')
    write_csv(table, name)
    header, rows = read_csv(name)
    assert header == ['run', 'a', 'ok']
    assert [float(r[1]) for r in rows][::2] == [0.1, -1e-300]
    assert rows[1][1] == 'nan' and [r[2] for r in rows] == ['1', '0', '1']


def exit_code(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as stop:
        return int(stop.code or 0)


@pytest.mark.parametrize('argv', [
    ['--grid', 'speed=0:1:0.5'],                                  # unknown parameter
    ['--grid', 'heading_deg=0:10'],                               # no step
    ['--grid', 'heading_deg=10:0:1'],                             # stop < start
    ['--grid', 'heading_deg=0:10:0'],                             # zero step
    ['--grid', 'k_p=a,b'],                                        # not numbers
    ['--range', 'k_p=1:2'],                                       # --range without --random
    ['--random', '10'],                                           # --random without --range
    ['--random', '0', '--range', 'k_p=1:2'],
    ['--random', '3', '--range', 'k_p=2:1'],
    ['--grid', 'k_p=1,2', '--random', '3'],                       # both
    ['--grid', 'k_p=1,2', '--set', 'k_p=3'],                      # given twice
    ['--set', 'law=paper', '--set', 'law=dob'],                   # ... in two --set
    ['--set', 'law=paper', 'law=dob'],                            # ... in one --set
    ['--grid', 'k_p=1,2', '--grid', 'k_p=3,4'],
    ['--random', '3', '--range', 'k_p=1:2', '--range', 'k_p=2:3'],
    ['--grid', 'k_p=1,2', 'k_d=2,3', '--plot', 'k_p', 'L'],       # not a swept axis
    ['--path', 'start 0 0 0; line -1'],                           # bad path
    ['--set', 'L=-0.3'],                                          # singular L = -d
    ['--set', 'k_p=inf'],
    ['--period', '0'],
    ['--workers', '0'],
    ['--grid', 'law=pid'],                                        # not a law
    ['--set', 'law=9'],                                           # no such law index
    ['--set', 'command_delay=1.5'],                               # not an integer
])
def test_bad_arguments_exit_2(argv: list[str], tmp_path: os.PathLike[str],
                              capsys: pytest.CaptureFixture[str]) -> None:
    assert exit_code([*argv, '--out', os.fspath(tmp_path), '--duration', '0.1']) == 2
    assert 'error' in capsys.readouterr().err
    assert not os.path.exists(os.path.join(tmp_path, 'sweep.csv'))


def test_parquet_needs_pyarrow(tmp_path: os.PathLike[str]) -> None:
    argv = ['--parquet', '--duration', '0.1', '--out', os.fspath(tmp_path), '--quiet']
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        assert exit_code(argv) == 2
    else:
        assert exit_code(argv) == 0
        assert os.path.exists(os.path.join(tmp_path, 'sweep.parquet'))


@pytest.mark.ros
def test_sweep_agrees_with_single_runs_of_the_ros_loop(tmp_path) -> None:
    """The batch sweep and the simulator + controller nodes (recorded) give the same runs
    (the controller node on odometry alone, ``protect: false``, as the batch law runs: with
    joint states the traction limit of ``traction.mu`` 1, 16.9 N m a wheel, cuts the 150 N m
    the first case asks)."""
    import math

    from conftest import DOMAIN_ID

    from dpf_control.analysis.scenario import load_runs
    from dpf_control.analysis.sweep import SweepSpec, run_sweep
    from dpf_control.bags.reader import read_deserialized
    from dpf_control.core.paths.pathspec import parse_spec_text
    from dpf_control.ros.runner import run_scenario

    circle = 'start 20 10 0; arc 10 360'
    headings, speeds = [0.0, 153.4], [5.0, 2.0]
    spec = SweepSpec(path=parse_spec_text(circle), duration=8.0, period=0.01, substeps=2,
                     place='reference')
    table = run_sweep(spec, {'heading_deg': headings, 'initial_speed': speeds,
                             'x': [30.0, 30.0], 'y': [15.0, 15.0], 'desired_speed': [1.414] * 2})
    for i, (heading, speed) in enumerate(zip(headings, speeds, strict=True)):
        (run,) = load_runs({
            'name': f'h{i}', 'path': circle, 'desired_speed': 1.414, 'duration': 8.0,
            'substeps': 2, 'controller': {'stop_at_end': spec.config.stop_at_end,
                                          'protect': False,
                                          'gains': 'paper'},     # the sweep's ControllerConfig
            'initial': {'point': 'reference', 'x': 30.0, 'y': 15.0, 'yaw_deg': heading,
                        'speed': speed}})
        bag = tmp_path / f'h{i}'
        run_scenario(run, bag, domain_id=DOMAIN_ID)
        torques = [list(m.msg.data) for m in read_deserialized(bag, ['/wheel_torques'])]
        peak = max(max(abs(a), abs(b)) for a, b in torques[:800])
        assert peak == pytest.approx(table['peak_torque'][i], rel=1e-9)
        last = [m.msg for m in read_deserialized(bag, ['/odom'])][-1]
        yaw = 2 * math.atan2(last.pose.pose.orientation.z, last.pose.pose.orientation.w)
        assert last.twist.twist.linear.x == pytest.approx(table['final_speed'][i], abs=1e-9)
        e = run.robot.d + run.L
        x_l = last.pose.pose.position.x + e * math.cos(yaw)
        y_l = last.pose.pose.position.y + e * math.sin(yaw)
        h = 10.0 - math.hypot(x_l - 20.0, y_l - 20.0)     # left of a CCW circle is positive
        assert h == pytest.approx(table['final_h1'][i], abs=1e-9)


@pytest.mark.parametrize('argv,needle', [
    (['--period', '1e-9'], 'argument --period: must be in [0.0001, 0.1] s, got 1e-9'),
    (['--period', '10'], 'argument --period: must be in [0.0001, 0.1] s'),
    (['--duration', '1e9'], 'argument --duration: must be in (0, 3600] s'),
    (['--duration', '0'], 'argument --duration: must be in (0, 3600] s'),
    (['--duration', '3600', '--period', '0.001'], '3600000 steps per run; at most 1000000'),
    (['--grid', 'heading_deg=0:1:1e-7'], 'values is too many'),
    (['--grid', 'heading_deg=0:360:1', 'k_p=1:5:0.0001'], '--grid: 14440361 runs is too many'),
    (['--random', '10000000', '--range', 'k_p=1:2'], 'argument --random: must be in [1, 1000000]'),
    (['--random', '1000000', '--range', 'k_p=1:2', '--duration', '600'],
     '--random: 1000000 runs of 60000 steps is 6e+10 control steps, about 17 h on one worker'),
    (['--substeps', '1000'], 'argument --substeps: must be in [1, 100]'),
    (['--workers', '1000'], 'argument --workers: must be in [1, 64]'),
    (['--chunk', '0'], 'argument --chunk: must be in [1, 100000]'),
    (['--seed', '-1'], 'argument --seed'),
    (['--tolerance', 'nan'], "argument --tolerance: 'nan' is not finite"),
    (['--hold', '5', '--duration', '1'], '--hold 5 is longer than --duration 1'),
])
def test_out_of_range_options_name_the_option(argv, needle, tmp_path, capsys) -> None:
    assert exit_code([*argv, '--out', os.fspath(tmp_path / 'x'), '--quiet']) == 2
    err = capsys.readouterr().err
    assert 'usage:' in err and needle in err
    assert not os.path.exists(tmp_path / 'x')


@pytest.mark.parametrize('argv', [
    ['--path-file', '/nonexistent/path.yaml'],
    ['--out', '/dev/null/sweep'],
])
def test_runtime_errors_are_one_line_exit_1(argv, tmp_path) -> None:
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, '-m', 'dpf_control.tools.sweep', '--duration', '0.1',
                           '--quiet', *(['--out', os.fspath(tmp_path)] if '--out' not in argv
                                        else []), *argv],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, proc.stderr
    assert proc.stderr.startswith('dpf_sweep: error: ') and proc.stderr.count('\n') == 1
    assert 'Traceback' not in proc.stderr


def test_core_refuses_absurd_sweeps() -> None:
    with pytest.raises(SweepError, match=r'period must be in \[0.0001, 0.1\] s'):
        SweepSpec(path=CIRCLE, period=1e-9)
    with pytest.raises(SweepError, match='steps per run'):
        SweepSpec(path=CIRCLE, duration=3600.0, period=1e-3)
    from dpf_control.analysis.sweep import MAX_RUNS, check_size, estimate_seconds

    with pytest.raises(SweepError, match='too many'):
        check_size(MAX_RUNS + 1, 10)
    with pytest.raises(SweepError, match='control steps'):
        check_size(MAX_RUNS, 2000 * 10)
    check_size(MAX_RUNS, 2000)
    # the estimate is linear in the work and shared by the workers
    assert estimate_seconds(1000, 1999, workers=1, rate=1e6) == pytest.approx(2.0)
    assert estimate_seconds(1000, 1999, workers=1, rate=1e6) >= estimate_seconds(1000, 1999, 2)


@pytest.mark.parametrize('argv,needle', [
    (['--set', 'x=1e300'], 'x must be in [-1e+06, 1e+06] m'),
    (['--set', 'k_p=1e300'], 'k_p must be in (0, 10000]'),
    (['--grid', 'desired_speed=1,1e9'], 'desired_speed must be in [-100, 100] m/s'),
    (['--random', '3', '--range', 'noise_yaw=0:10'], 'noise_yaw must be in [0, 3.14159] rad'),
    (['--set', 'm_c_factor=1000'], 'm_c_factor must be in (0, 100]'),
])
def test_parameter_values_out_of_range_are_usage_errors(argv, needle, tmp_path, capsys) -> None:
    assert exit_code([*argv, '--out', os.fspath(tmp_path / 'x'), '--quiet', '--duration',
                      '0.1']) == 2
    err = capsys.readouterr().err
    assert 'usage:' in err and needle in err, err
