"""Scenario files: the shipped ones load; bad keys and values name the key."""

from __future__ import annotations

import math

import pytest

from dpf_control.resources import config_dir
from dpf_control.scenario import ScenarioError, load_runs

BASE = {'name': 's', 'path': 'line 5', 'desired_speed': 1.0, 'duration': 2.0}


@pytest.mark.parametrize('file', sorted((config_dir() / 'scenarios').glob('*.yaml')),
                         ids=lambda f: f.stem)
def test_shipped_scenarios_load(file) -> None:
    runs = load_runs(file)
    assert runs and all(r.duration > 0 for r in runs)
    assert len({r.name for r in runs}) == len(runs)


def test_reference_point_start_and_variants_merge() -> None:
    runs = load_runs({**BASE, 'initial': {'point': 'reference', 'x': 0.8, 'y': 0.2,
                                          'yaw_deg': 90.0},
                      'controller': {'L': 0.2, 'k_p': 2.0},
                      'variants': [{'name': 'a'}, {'name': 'b', 'controller': {'k_p': 3.0},
                                                   'initial': {'speed': 1.5}}]})
    a, b = runs
    # P_l = P_o + (d + L) X with d = 0.3, L = 0.2, heading 90 deg
    assert a.initial_pose[0] == pytest.approx(0.8)
    assert a.initial_pose[1] == pytest.approx(0.2 - 0.5)
    assert a.initial_pose[2] == pytest.approx(math.pi / 2)
    assert a.controller == {'L': 0.2, 'k_p': 2.0}
    assert b.controller == {'L': 0.2, 'k_p': 3.0}       # nested keys merged
    assert b.initial_speed == 1.5 and b.initial_pose == a.initial_pose


def test_speed_schedule() -> None:
    (run,) = load_runs({**BASE, 'desired_speed': [[1.0, 0.5], [3.0, 2.0]]})
    assert run.speed_schedule == ((0.0, 0.0), (1.0, 0.5), (3.0, 2.0))
    assert run.speed_at(0.5) == 0.0 and run.speed_at(2.0) == 0.5 and run.speed_at(9) == 2.0


def test_mass_factors_scale_the_plant() -> None:
    (run,) = load_runs({**BASE, 'plant': {'m_c_factor': 2.0, 'm_w_factor': 2.0}})
    assert run.robot.m_c == 60.0 and run.robot.m_w == 2.0


@pytest.mark.parametrize('change,needle', [
    ({'colour': 'red'}, "unknown key(s) ['colour']"),
    ({'duration': -1}, 'duration: must be positive'),
    ({'duration': 'long'}, 'duration: expected a number'),
    ({'desired_speed': float('nan')}, 'desired_speed: must be finite'),
    ({'desired_speed': [[0, 1], [0, 2]]}, 'schedule times must increase'),
    ({'path': 'line -5'}, 'path:'),
    ({'initial': {'z': 1}}, "initial: unknown key(s) ['z']"),
    ({'initial': {'point': 'nose'}}, 'initial.point'),
    ({'plant': {'m_c_factor': 0}}, 'plant.m_c_factor: must be positive'),
    ({'robot': {'r': -0.1}}, 'robot: r must be positive'),
    ({'controller': {'gain': 1}}, "controller: unknown key(s) ['gain']"),
    ({'controller': {'L': -0.3}}, 'singular'),
    ({'noise': {'position': -1}}, 'noise position'),
    ({'substeps': 0}, 'substeps'),
    ({'variants': [{'name': 'a'}, {'name': 'a'}]}, 'duplicate name'),
    ({'variants': [{'name': 'a', 'duration': 0}]}, 'variants[0] (a): duration'),
])
def test_bad_values_name_the_key(change, needle) -> None:
    with pytest.raises(ScenarioError) as err:
        load_runs({**BASE, **change})
    assert needle in str(err.value)


def test_missing_required_key_and_bad_file(tmp_path) -> None:
    with pytest.raises(ScenarioError, match="missing required key 'duration'"):
        load_runs({k: v for k, v in BASE.items() if k != 'duration'})
    bad = tmp_path / 'bad.yaml'
    bad.write_text('name: [unclosed\n')
    with pytest.raises(ScenarioError, match='not valid YAML'):
        load_runs(bad)
    with pytest.raises(ScenarioError, match='cannot read'):
        load_runs(tmp_path / 'missing.yaml')
