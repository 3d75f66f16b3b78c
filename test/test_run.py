"""``dpf_run``: a scenario on the ROS graph, recorded and evaluated; same as the pure core."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from dpf_control.analysis.runlog import read_run
from dpf_control.analysis.scenario import load_runs
from dpf_control.core.loop import closed_loop
from dpf_control.core.nodes.controller_params import DEFAULTS, config_from_values
from dpf_control.ros.runner import recorded_stamps, run_scenario
from dpf_control.tools import run as run_cli

pytestmark = pytest.mark.ros

SCENARIO = {
    'name': 'short', 'path': 'start 0 0 0; line 4; arc 2 90; line 2', 'desired_speed': 1.0,
    'duration': 6.0, 'initial': {'x': -0.5, 'y': 0.3, 'yaw_deg': 0.0},
    'controller': {'stop_at_end': True},
}


def core_trace(run):
    values = dict(DEFAULTS)
    values.update(run.controller)
    return closed_loop.run(run.path, config_from_values(values), plant_params=run.robot,
                           initial_pose=run.initial_pose, desired_speed=run.speed_at,
                           duration=run.duration, period=run.control_period,
                           substeps=run.substeps)


@pytest.mark.parametrize('processes', [False, True])
def test_run_records_the_same_closed_loop_as_the_core(tmp_path, processes) -> None:
    from conftest import DOMAIN_ID

    (run,) = load_runs(SCENARIO)
    result = run_scenario(run, tmp_path / 'bag', processes=processes, domain_id=DOMAIN_ID)
    assert result.sim_time == pytest.approx(6.0)
    assert result.record.dropped == 0
    log = read_run(tmp_path / 'bag')
    trace = core_trace(run)
    # every step recorded in one process; across processes a loaded machine may make the
    # recorder miss a few (reported by the runner as lost), but not the start: the run
    # begins once the recorder gets the simulator's messages
    stamps = recorded_stamps(tmp_path / 'bag', '/odom')
    assert result.lost_odometry == len(trace.t) - len(stamps)
    assert len(stamps) >= (len(trace.t) if not processes else 0.9 * len(trace.t))
    assert 0 in stamps
    # the first state may be in the bag only before the path (the robot waiting for it),
    # where the evaluation leaves it out
    assert len(log.t) >= len(stamps) - 1 and log.t[0] <= run.control_period + 1e-9
    index = np.rint(log.t / run.control_period).astype(int)
    np.testing.assert_allclose(log.t, trace.t[index], atol=1e-9)
    # the ROS loop and the pure loop are the same computation
    assert np.max(np.hypot(log.x - trace.x[index], log.y - trace.y[index])) < 1e-6


def test_cli_prints_summary_and_bag(tmp_path, capsys) -> None:
    scenario = tmp_path / 'short.yaml'
    import yaml

    scenario.write_text(yaml.safe_dump({**SCENARIO, 'variants': [{'name': 'a'}, {'name': 'b',
                                        'desired_speed': 0.5}]}))
    code = run_cli.main([str(scenario), '--bag', str(tmp_path / 'bags'), '--json',
                         '--ros-args', '--log-level', 'error', '--'])
    out = capsys.readouterr()
    assert code == 0, out.err
    data = json.loads(out.out)
    assert [d['name'] for d in data] == ['a', 'b']
    a, b = data[0]['metrics'], data[1]['metrics']
    # the 9.14 m path is not done in 6 s from rest; the run at half the speed gets about half
    # as far (both start 0.5 m before the path and accelerate from rest)
    assert a['path_length'] == pytest.approx(6.0 + math.pi) == b['path_length']
    assert a['end_reached'] is False and b['end_reached'] is False
    assert 4.0 < a['progress'] < 6.0 and 1.5 < b['progress'] < 3.0
    assert (tmp_path / 'bags' / 'a' / 'metadata.yaml').exists()
    assert (tmp_path / 'bags' / 'b' / 'metadata.yaml').exists()
    # refusing to overwrite
    assert run_cli_subprocess(str(scenario), '--bag', str(tmp_path / 'bags')).returncode == 2


def run_cli_subprocess(*args: str, cwd: os.PathLike[str] | None = None
                       ) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'dpf_control.tools.run', *args],
                          capture_output=True, text=True, timeout=60, env=dict(os.environ),
                          cwd=cwd)


def write_scenario(path, **changes) -> str:
    import yaml

    path.write_text(yaml.safe_dump({**SCENARIO, **changes}))
    return str(path)


def test_a_scenario_named_dotdot_with_overwrite_deletes_nothing(tmp_path) -> None:
    """The name makes the bag folder out/runs/<name>: '../..' was the working directory."""
    work = tmp_path / 'work'
    (work / 'out' / 'runs').mkdir(parents=True)
    (work / 'keep.txt').write_text('precious')
    scenario = write_scenario(work / 'evil.yaml', name='../..')
    proc = run_cli_subprocess(scenario, '--overwrite', cwd=work)
    assert proc.returncode == 2, proc.stderr
    assert "name: '../..' is not a plain name" in proc.stderr
    assert (work / 'keep.txt').read_text() == 'precious'
    variant = write_scenario(work / 'evil2.yaml', variants=[{'name': '../../..'}])
    proc = run_cli_subprocess(variant, '--overwrite', '--bag', 'out', cwd=work)
    assert proc.returncode == 2 and 'variants[0].name' in proc.stderr
    assert (work / 'keep.txt').exists()


def usage_error(argv: list[str], capsys) -> str:
    with pytest.raises(SystemExit) as stop:
        run_cli.main(argv)
    assert stop.value.code == 2
    return capsys.readouterr().err


def test_overwrite_never_removes_a_folder_that_is_not_a_bag(tmp_path, capsys) -> None:
    precious = tmp_path / 'precious'
    precious.mkdir()
    (precious / 'notes.txt').write_text('precious')
    (precious / 'x.mcap').write_bytes(b'')
    scenario = write_scenario(tmp_path / 's.yaml')
    err = usage_error([scenario, '--bag', str(precious), '--overwrite'], capsys)
    assert '--overwrite' in err and 'holds more than a bag' in err
    assert (precious / 'notes.txt').exists()
    # the same as one variant's folder of several
    several = write_scenario(tmp_path / 'v.yaml', variants=[{'name': 'a'}, {'name': 'b'}])
    (tmp_path / 'out' / 'a').mkdir(parents=True)
    (tmp_path / 'out' / 'a' / 'thesis.tex').write_text('precious')
    err = usage_error([several, '--bag', str(tmp_path / 'out'), '--overwrite'], capsys)
    assert 'holds more than a bag' in err
    assert (tmp_path / 'out' / 'a' / 'thesis.tex').exists()


def test_remove_old_bag_removes_only_a_bag_inside_the_output_folder(tmp_path, monkeypatch
                                                                      ) -> None:
    root = tmp_path / 'runs'
    bag = root / 'run1'
    bag.mkdir(parents=True)
    (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: {}')
    (bag / 'run1.mcap').write_bytes(b'\x89MCAP0\r\n')
    outside = tmp_path / 'elsewhere'
    outside.mkdir()
    for name in ('metadata.yaml', 'elsewhere.mcap'):
        (outside / name).write_text('')
    with pytest.raises(run_cli.UnsafeRemoval, match='outside the output folder'):
        run_cli.remove_old_bag(root / '..' / 'elsewhere', root)
    (root / 'link').symlink_to(outside)
    with pytest.raises(run_cli.UnsafeRemoval, match='symbolic link'):
        run_cli.remove_old_bag(root / 'link', root)
    monkeypatch.chdir(bag)
    with pytest.raises(run_cli.UnsafeRemoval, match='working directory'):
        run_cli.remove_old_bag(bag, root)
    monkeypatch.chdir(tmp_path)
    (root / 'file').write_text('')
    with pytest.raises(run_cli.UnsafeRemoval, match='not a folder'):
        run_cli.remove_old_bag(root / 'file', root)
    empty = root / 'empty'
    empty.mkdir()
    with pytest.raises(run_cli.UnsafeRemoval, match='holds more than a bag'):
        run_cli.remove_old_bag(empty, root)
    run_cli.remove_old_bag(bag, root)
    assert not bag.exists() and outside.exists() and (outside / 'metadata.yaml').exists()


@pytest.mark.parametrize('content,code,needle', [
    (b'\x89MCAP0\r\n\xff\xfe\x00\x01', 2, 'not a text file'),
    (None, 1, 'cannot read'),
    ('control_period: 10', 2, 'control_period: must be <= 0.1 s'),
    ('control_period: 1.0e-9', 2, 'control_period: must be >= 0.0001 s'),
])
def test_bad_scenario_files_are_one_line(tmp_path, content, code, needle) -> None:
    path = tmp_path / 'scenario.yaml'
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif content is not None:
        path.write_text('name: s\npath: line 3\ndesired_speed: 1\nduration: 10\n'
                        + content + '\n')
    proc = run_cli_subprocess(str(path))
    assert proc.returncode == code, proc.stderr
    assert needle in proc.stderr
    assert 'Traceback' not in proc.stderr
    if code == 1:
        assert proc.stderr.count('\n') == 1 and proc.stderr.startswith('dpf_run: error: ')


def test_bad_scenario_is_a_usage_error(tmp_path) -> None:
    bad = tmp_path / 'bad.yaml'
    bad.write_text('name: x\npath: line 3\ndesired_speed: fast\nduration: 1\n')
    proc = run_cli_subprocess(str(bad))
    assert proc.returncode == 2
    assert 'desired_speed' in proc.stderr


@pytest.mark.parametrize('how', [['--ros-args', '-r', '__ns:=/r2', '--'],
                                 ['--namespace', '/r2', '--ros-args', '-r', '__ns:=/r2', '--']])
def test_a_namespace_given_as_a_ros_remap_is_the_run_s_namespace(tmp_path, capsys, how) -> None:
    """``-r __ns:=/r2`` puts every node of the run under /r2; the evaluation looked for the
    robot in / and the run, complete, exited 1."""
    from dpf_control.bags.bag_summary import describe_bag

    scenario = tmp_path / 'short.yaml'
    import yaml

    scenario.write_text(yaml.safe_dump({**SCENARIO, 'duration': 2.0}))
    code = run_cli.main([str(scenario), '--bag', str(tmp_path / 'bag'), '--json', *how])
    out = capsys.readouterr()
    assert code == 0, out.err
    (evaluation,) = json.loads(out.out)
    assert evaluation['metrics']['duration'] == pytest.approx(2.0, abs=0.02)
    topics = set(describe_bag(tmp_path / 'bag').topics)
    assert {'/r2/odom', '/r2/wheel_torques'} <= topics and '/odom' not in topics


def test_a_namespace_and_a_ros_remap_that_disagree_are_refused(tmp_path, capsys) -> None:
    scenario = tmp_path / 'short.yaml'
    import yaml

    scenario.write_text(yaml.safe_dump(SCENARIO))
    with pytest.raises(SystemExit) as stop:
        run_cli.main([str(scenario), '--bag', str(tmp_path / 'bag'), '--namespace', '/r1',
                      '--ros-args', '-r', '__ns:=/r2'])
    assert stop.value.code == 2
    assert '--namespace /r1 and --ros-args -r __ns:=/r2 disagree' in capsys.readouterr().err
