"""Absurd combinations of values each in range: refused (:mod:`.plausibility`)."""

from __future__ import annotations

import math

import pytest

from dpf_control.core.nodes.plausibility import payload_problem, pose_problem
from dpf_control.core.nodes.sim_config import build_config
from dpf_control.core.nodes.sim_params import SIM_DEFAULTS, SIM_SPECS
from dpf_sim.params import PlantOptions, RobotParams

P = RobotParams()


def _in_range(name: str, value: float) -> bool:
    spec = next(s for s in SIM_SPECS if s.name == name)
    return spec.low <= value <= spec.high


@pytest.mark.parametrize(('mass', 'x', 'y'), [(1e4, 100.0, 0.0), (1e4, 0.0, -100.0),
                                              (100.0, 1.5, 0.0), (50.0, 0.0, 1.5)])
def test_a_payload_that_tips_the_robot_is_refused(mass, x, y) -> None:
    assert _in_range('plant.payload_mass', mass) and _in_range('plant.payload_x', x)
    problem = payload_problem(P, PlantOptions(payload_mass=mass, payload_x=x, payload_y=y))
    assert 'tips over' in problem
    # the centre of mass, computed here: (m_c d + m_p x_p) / m beyond a/2, or m_p y_p / m
    # beyond b
    m = P.m + mass
    assert abs((P.m_c * P.d + mass * x) / m) > P.a / 2 or abs(mass * y / m) > P.b
    values = {**SIM_DEFAULTS, 'plant.payload_mass': mass, 'plant.payload_x': x,
              'plant.payload_y': y}
    with pytest.raises(ValueError, match='tips over'):
        build_config(values)


@pytest.mark.parametrize(('mass', 'x', 'y'), [(0.0, 100.0, 100.0), (15.0, 0.3, 0.2),
                                              (1e4, 0.5, 0.0), (20.0, 1.8, 0.0)])
def test_a_payload_over_the_support_is_accepted(mass, x, y) -> None:
    plant = PlantOptions(payload_mass=mass, payload_x=x, payload_y=y)
    assert payload_problem(P, plant) == ''
    build_config({**SIM_DEFAULTS, 'plant.payload_mass': mass, 'plant.payload_x': x,
                  'plant.payload_y': y})


@pytest.mark.parametrize(('pose', 'word'), [
    ((math.nan, 0.0, 0.0, 0.0, 0.0, 1.0), 'finite'),
    ((0.0, math.inf, 0.0, 0.0, 0.0, 1.0), 'finite'),
    ((0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 'quaternion'),
    ((2e6, 0.0, 0.0, 0.0, 0.0, 1.0), 'path limits'),
    ((0.0, -1.5e6, 0.0, 0.0, 0.0, 1.0), 'path limits'),
])
def test_a_pose_that_is_no_pose_is_refused(pose, word) -> None:
    assert word in pose_problem(*pose)


def test_poses_within_the_limits_are_accepted() -> None:
    assert pose_problem(1e6, -1e6, 0.0, 0.0, 1.0, 0.0) == ''
    with pytest.raises(ValueError, match='path limits'):
        build_config({**SIM_DEFAULTS, 'initial_pose': [0.0, 3e6, 0.0]})
