"""Scenario files: the shipped ones load; bad keys and values name the key."""

from __future__ import annotations

import math

import pytest

from dpf_control.analysis.resources import config_dir
from dpf_control.analysis.scenario import ScenarioError, load_runs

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
    ({'duration': 'long'}, 'duration: must be a number'),
    ({'desired_speed': float('nan')}, 'desired_speed: must be finite'),
    ({'desired_speed': [[0, 1], [0, 2]]}, 'schedule times must increase'),
    ({'path': 'line -5'}, 'path:'),
    ({'initial': {'z': 1}}, "initial: unknown key(s) ['z']"),
    ({'initial': {'point': 'nose'}}, 'initial.point'),
    ({'plant': {'m_c_factor': 0}}, 'plant.m_c_factor: must be positive'),
    ({'robot': {'r': -0.1}}, 'robot: r must be positive'),
    ({'controller': {'gain': 1}}, "controller: unknown key(s) ['gain']"),
    ({'controller': {'L': -0.3}}, 'singular'),
    ({'noise': {'position': -1}}, 'noise.position: must be >= 0'),
    ({'substeps': 0}, 'substeps'),
    ({'variants': [{'name': 'a'}, {'name': 'a'}]}, 'duplicate name'),
    ({'variants': [{'name': 'a', 'duration': 0}]}, 'variants[0] (a): duration'),
    ({'engine': 'gazebo'}, 'engine: expected one of native, mujoco'),
    ({'plant': {'slip': 'yes'}}, 'plant.slip: expected true or false'),
    ({'plant': {'slip': True, 'mu': 0}}, 'plant.mu: must be >= 0.001'),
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


@pytest.mark.parametrize('name', ['../..', '..', '.', 'a/b', '/tmp', 'x y', '', '-rf',
                                  'a\\b', 'x' * 65, 'é'])
def test_scenario_and_variant_names_must_be_plain_names(name) -> None:
    """Names become folder names of the bags: a path in a name must be refused."""
    with pytest.raises(ScenarioError, match=r"name: .* is not a plain name"):
        load_runs({**BASE, 'name': name})
    with pytest.raises(ScenarioError, match=r"variants\[1\]\.name: .* is not a plain name"):
        load_runs({**BASE, 'variants': [{'name': 'ok'}, {'name': name}]})


@pytest.mark.parametrize('change,needle', [
    ({'control_period': 10}, 'control_period: must be <= 0.1 s'),
    ({'control_period': 1e-9}, 'control_period: must be >= 0.0001 s'),
    ({'control_period': 0.1, 'controller': {'k_p': 25.0, 'k_d': 10.0}},
     'control_period: 0.1 s is too long for the gains'),
    ({'duration': 1e9}, 'duration: 1e+09 s at a control period of 0.01 s is 100000000000 steps'),
    ({'duration': 1000.0, 'control_period': 1e-4}, '10000000 steps; at most 1000000'),
    ({'substeps': 1000}, 'substeps: must be <= 100'),
    ({'desired_speed': 1e9}, "desired_speed: must be in [-6, 6] m/s (the controller's max_"),
    ({'desired_speed': [[0, 1], [1, -7]]}, 'desired_speed[1] v: must be in [-6, 6] m/s'),
    ({'desired_speed': [[0, 1], [1, 'x']]}, 'desired_speed[1] v: must be a number'),
    ({'desired_speed': 7, 'controller': {'max_speed': 8.0}}, None),
    ({'initial': {'speed': 50}}, 'initial.speed: must be in [-6, 6] m/s'),
    ({'initial': {'x': 1e300}}, 'initial.x: must be in [-1e+06, 1e+06] m'),
    ({'initial': {'yaw_deg': 1e9}}, 'initial.yaw_deg: must be in [-360, 360]'),
    ({'noise': {'position': 1e9}}, 'noise.position: must be <= 10'),
    ({'noise': {'seed': 1.5}}, 'noise.seed: expected an integer'),
    ({'noise': {'seed': -1}}, 'noise.seed: must be in [0, 4294967295]'),
    ({'plant': {'m_c_factor': 1e9}}, 'plant.m_c_factor: must be <= 100'),
    ({'plant': {'wheel_friction': 1e9}}, 'plant.wheel_friction: must be <= 100'),
    ({'plant': {'torque_limit': 1e-9}}, 'plant.torque_limit: must be >= 0.001'),
    ({'description': ['a']}, 'description: expected a string'),
    ({'robot': {'m_c': 1e300}}, "robot.m_c: must be within a factor 1000 of the LABMATE's 30"),
    ({'robot': {'r': 1e-9}}, 'robot.r: must be within a factor 1000'),
])
def test_values_out_of_range_are_refused_with_the_reason(change, needle) -> None:
    if needle is None:      # within the limits
        assert load_runs({**BASE, **change})
        return
    with pytest.raises(ScenarioError) as err:
        load_runs({**BASE, **change})
    assert needle in str(err.value)


def test_limits_allow_the_paper_settings() -> None:
    (run,) = load_runs({**BASE, 'control_period': 0.1, 'duration': 1000.0,
                        'desired_speed': [[0, -6.0], [1.0, 0.0]], 'substeps': 100,
                        'controller': {'L': -1.0},
                        'initial': {'speed': -6.0, 'yaw_deg': -360.0, 'x': 1e6},
                        'noise': {'seed': 2**32 - 1}})
    assert run.control_period == 0.1 and run.noise.seed == 2**32 - 1


def test_binary_and_huge_files_are_one_clear_error(tmp_path) -> None:
    binary = tmp_path / 'bag.mcap'
    binary.write_bytes(b'\x89MCAP0\r\n' + bytes(range(256)) * 4)
    with pytest.raises(ScenarioError, match='not a text file') as err:
        load_runs(binary)
    assert '\n' not in str(err.value)
    huge = tmp_path / 'huge.yaml'
    huge.write_text('name: x\n' + '#' * (2 << 20) + '\n')
    with pytest.raises(ScenarioError, match='larger than 1 MiB'):
        load_runs(huge)
    broken = tmp_path / 'broken.yaml'
    broken.write_text('name: x\npath: [unclosed\n')
    with pytest.raises(ScenarioError, match=r'not valid YAML: .*line \d+') as err:
        load_runs(broken)
    assert '\n' not in str(err.value)
    with pytest.raises(ScenarioError, match='cannot read'):
        load_runs(tmp_path)


@pytest.mark.parametrize('change, needle', [
    ({'desired_speed': -1.0}, 'desired_speed: -1 m/s refused: with L = 0 > -d the robot drives '
     'forwards (speed >= 0); backwards needs L < -d and a negative speed'),
    ({'desired_speed': [[0, 1.0], [4, -0.5]]}, 'desired_speed[1] v: -0.5 m/s refused: with '
     'L = 0 > -d'),
    ({'desired_speed': 1.0, 'controller': {'L': -0.8}}, 'desired_speed: 1 m/s refused: with '
     'L = -0.8 < -d the robot drives backwards (speed <= 0)'),
    ({'desired_speed': 1.0, 'variants': [{'name': 'back', 'desired_speed': -1.0}]},
     'variants[0] (back): desired_speed: -1 m/s refused'),
])
def test_a_speed_against_the_direction_of_travel_is_refused(change, needle) -> None:
    """The controller refuses such a speed and the robot never moves: the run ended at its
    duration with exit 0 and nothing done."""
    with pytest.raises(ScenarioError) as err:
        load_runs({**BASE, **change})
    assert needle in str(err.value)


def test_speeds_along_the_direction_of_travel_are_accepted() -> None:
    (back,) = load_runs({**BASE, 'desired_speed': [[0, -1.0], [2, 0.0]],
                         'controller': {'L': -0.8}})
    assert back.speed_at(1.0) == -1.0
    (stop,) = load_runs({**BASE, 'desired_speed': [[0, 1.0], [2, 0.0]]})
    assert stop.speed_at(3.0) == 0.0


def test_slip_floor_and_engine_reach_the_run_and_the_simulator() -> None:
    from dpf_control.ros.runner import simulator_parameters

    (run,) = load_runs({**BASE, 'engine': 'mujoco', 'plant': {'slip': True, 'mu': 0.3}})
    assert run.engine == 'mujoco' and run.plant.slip and run.plant.mu == 0.3
    params = simulator_parameters(run)
    assert params['engine'] == 'mujoco' and params['plant.slip'] is True
    assert params['plant.mu'] == 0.3
    (plain,) = load_runs(BASE)
    assert plain.engine == 'native' and not plain.plant.slip
