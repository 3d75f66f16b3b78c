"""Scenario files: one experiment (and its variants) as YAML, validated with clear errors.

A scenario names everything a closed-loop run needs::

    name: line_yx                      # required, used for bag and figure names
    description: section 3.2, line y = x
    path: "start 0 0 45; line 30"      # spec text, or the YAML spec mapping (dpf_control.pathspec)
    desired_speed: 1.414               # m/s, or a schedule [[t, v], ...] (steps at t, s)
    duration: 10.0                     # simulated seconds
    control_period: 0.01               # s
    substeps: 2                        # RK4 steps per control period
    initial:                           # where the robot starts
      point: reference                 # x, y place base_link (default) or the reference P_l
      x: 0.8
      y: 0.2
      yaw_deg: 0.0
      speed: 0.0                       # forward speed, m/s
    robot: {m_c: 30.0}                 # plant robot parameters (dpf_sim.params.RobotParams)
    plant: {m_c_factor: 2.0, m_w_factor: 2.0, torque_limit: .inf, wheel_friction: 0.0,
            coulomb_friction: 0.0, command_delay: 0, payload_mass: 0.0}  # dpf_sim PlantOptions
    noise: {position: 0.01, yaw: 0.005, linear: 0.01, angular: 0.01, seed: 1}
    controller:                        # dpf_controller parameters (config/controller.yaml)
      mode: path_following
      k_p: 1.0
      stop_at_end: false
    variants:                          # optional: runs that override the keys above
      - {name: tt, controller: {mode: trajectory_tracking}}
      - {name: pf}
    figure: "Fig. 4"                   # optional label for reports

A variant is a mapping with ``name`` and any top-level keys; nested mappings are merged key by
key. Unknown keys and bad values raise :class:`ScenarioError` naming the key.
"""

from __future__ import annotations

import copy
import itertools
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import yaml

from dpf_control.controller import ControllerConfig
from dpf_control.controller_params import PARAMETERS, config_from_values
from dpf_control.errors import PathError
from dpf_control.paths import Path
from dpf_control.pathspec import parse_spec_text, parse_spec_yaml
from dpf_sim.noise import NoiseOptions
from dpf_sim.params import PlantOptions, RobotParams

TOP_KEYS = {'name', 'description', 'figure', 'path', 'desired_speed', 'duration',
            'control_period', 'substeps', 'initial', 'robot', 'plant', 'noise', 'controller',
            'variants'}
INITIAL_KEYS = {'point', 'x', 'y', 'yaw_deg', 'speed'}
PLANT_KEYS = {'m_c_factor', 'm_w_factor', 'torque_limit', 'wheel_friction', 'coulomb_friction',
              'coulomb_speed', 'command_delay', 'payload_mass', 'payload_x', 'payload_y',
              'payload_inertia'}
NOISE_KEYS = {'position', 'yaw', 'linear', 'angular', 'wheel_position', 'wheel_velocity',
              'seed'}


class ScenarioError(ValueError):
    """A scenario file or value is malformed; the message names the key."""


@dataclass(frozen=True)
class Run:
    """One fully resolved run of a scenario."""

    scenario: str
    name: str
    description: str
    figure: str
    path: Path
    path_source: Any
    speed_schedule: tuple[tuple[float, float], ...]   # (t, v), first at t = 0
    duration: float
    control_period: float
    substeps: int
    initial_pose: tuple[float, float, float]          # base_link x, y, yaw (rad)
    initial_speed: float
    robot: RobotParams                                # the plant's parameters
    plant: PlantOptions
    noise: NoiseOptions
    controller: dict[str, Any] = field(default_factory=dict)   # dpf_controller overrides

    @property
    def title(self) -> str:
        return f'{self.scenario}/{self.name}' if self.name != self.scenario else self.name

    @property
    def L(self) -> float:
        return float(self.controller.get('L', 0.0))

    def speed_at(self, t: float) -> float:
        v = self.speed_schedule[0][1]
        for t_i, v_i in self.speed_schedule:
            if t >= t_i:
                v = v_i
        return v


def _number(value: Any, key: str, *, positive: bool = False, minimum: float | None = None,
            allow_inf: bool = False) -> float:
    if isinstance(value, bool):
        raise ScenarioError(f'{key}: expected a number, got {value!r}')
    try:
        number = float(value)
    except (TypeError, ValueError) as err:
        raise ScenarioError(f'{key}: expected a number, got {value!r}') from err
    if math.isnan(number) or (math.isinf(number) and not allow_inf):
        raise ScenarioError(f'{key}: must be finite, got {value!r}')
    if positive and not number > 0.0:
        raise ScenarioError(f'{key}: must be positive, got {value!r}')
    if minimum is not None and number < minimum:
        raise ScenarioError(f'{key}: must be >= {minimum}, got {value!r}')
    return number


def _mapping(value: Any, key: str, allowed: set[str] | None) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ScenarioError(f'{key}: expected a mapping, got {type(value).__name__}')
    if allowed is not None:
        unknown = sorted(set(value) - allowed)
        if unknown:
            raise ScenarioError(f'{key}: unknown key(s) {unknown}; known: {sorted(allowed)}')
    return dict(value)


def _merge(base: dict[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for k, v in override.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = _merge(dict(out[k]), v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _schedule(value: Any) -> tuple[tuple[float, float], ...]:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return ((0.0, _number(value, 'desired_speed')),)
    if not isinstance(value, Sequence) or isinstance(value, str) or not value:
        raise ScenarioError('desired_speed: expected a number or a list of [t, v] pairs')
    rows = []
    for i, item in enumerate(value):
        if not isinstance(item, Sequence) or isinstance(item, str) or len(item) != 2:
            raise ScenarioError(f'desired_speed[{i}]: expected [t, v], got {item!r}')
        rows.append((_number(item[0], f'desired_speed[{i}] t', minimum=0.0),
                     _number(item[1], f'desired_speed[{i}] v')))
    if any(b[0] <= a[0] for a, b in itertools.pairwise(rows)):
        raise ScenarioError('desired_speed: schedule times must increase')
    if rows[0][0] != 0.0:
        rows.insert(0, (0.0, 0.0))
    return tuple(rows)


def _path(value: Any) -> Path:
    try:
        if isinstance(value, str):
            return parse_spec_text(value)
        if isinstance(value, Mapping):
            return parse_spec_yaml(value)
    except PathError as err:
        raise ScenarioError(f'path: {err}') from err
    raise ScenarioError('path: expected spec text or a YAML spec mapping')


def resolve(data: Mapping[str, Any], name: str, scenario: str) -> Run:
    """Validate one (merged) run description."""
    unknown = sorted(set(data) - TOP_KEYS)
    if unknown:
        raise ScenarioError(f'unknown key(s) {unknown}; known: {sorted(TOP_KEYS)}')
    for required in ('path', 'desired_speed', 'duration'):
        if required not in data:
            raise ScenarioError(f"missing required key '{required}'")
    try:
        robot = RobotParams.from_mapping(_mapping(data.get('robot'), 'robot', None))
    except ValueError as err:
        raise ScenarioError(f'robot: {err}') from err
    plant = _mapping(data.get('plant'), 'plant', PLANT_KEYS)
    robot = robot.with_mass_factors(
        _number(plant.get('m_c_factor', 1.0), 'plant.m_c_factor', positive=True),
        _number(plant.get('m_w_factor', 1.0), 'plant.m_w_factor', positive=True))
    try:
        plant_opts = PlantOptions(
            torque_limit=_number(plant.get('torque_limit', math.inf), 'plant.torque_limit',
                                 positive=True, allow_inf=True),
            wheel_friction=_number(plant.get('wheel_friction', 0.0), 'plant.wheel_friction',
                                   minimum=0.0),
            **{k: _number(plant[k], f'plant.{k}') for k in
               ('coulomb_friction', 'coulomb_speed', 'payload_mass', 'payload_x', 'payload_y',
                'payload_inertia') if k in plant},
            command_delay=plant.get('command_delay', 0))
        noise_map = _mapping(data.get('noise'), 'noise', NOISE_KEYS)
        noise = NoiseOptions(**{k: (int(v) if k == 'seed' else _number(v, f'noise.{k}'))
                                for k, v in noise_map.items()})
    except (TypeError, ValueError) as err:
        raise ScenarioError(str(err)) from err
    controller = _mapping(data.get('controller'), 'controller', set(PARAMETERS))
    values = {k: default for k, (default, _) in PARAMETERS.items()}
    values.update(controller)
    try:
        config: ControllerConfig = config_from_values(values)
    except (TypeError, ValueError) as err:
        raise ScenarioError(f'controller: {err}') from err
    initial = _mapping(data.get('initial'), 'initial', INITIAL_KEYS)
    point = initial.get('point', 'base_link')
    if point not in ('base_link', 'reference'):
        raise ScenarioError(f"initial.point: expected 'base_link' or 'reference', got {point!r}")
    x = _number(initial.get('x', 0.0), 'initial.x')
    y = _number(initial.get('y', 0.0), 'initial.y')
    yaw = math.radians(_number(initial.get('yaw_deg', 0.0), 'initial.yaw_deg'))
    if point == 'reference':
        e = robot.d + config.L
        x, y = x - e * math.cos(yaw), y - e * math.sin(yaw)
    period = _number(data.get('control_period', 0.01), 'control_period', positive=True)
    substeps = data.get('substeps', 2)
    if not isinstance(substeps, int) or isinstance(substeps, bool) or substeps < 1:
        raise ScenarioError(f'substeps: expected an integer >= 1, got {substeps!r}')
    return Run(
        scenario=scenario, name=name, description=str(data.get('description', '')),
        figure=str(data.get('figure', '')), path=_path(data['path']),
        path_source=data['path'], speed_schedule=_schedule(data['desired_speed']),
        duration=_number(data['duration'], 'duration', positive=True),
        control_period=period, substeps=substeps, initial_pose=(x, y, yaw),
        initial_speed=_number(initial.get('speed', 0.0), 'initial.speed'),
        robot=robot, plant=plant_opts, noise=noise, controller=controller)


def load_runs(source: str | os.PathLike[str] | Mapping[str, Any]) -> list[Run]:
    """All runs of a scenario file (or mapping): its variants, or the scenario itself."""
    if isinstance(source, Mapping):
        data, origin = dict(source), '<mapping>'
    else:
        origin = os.fspath(source)
        try:
            with open(origin, encoding='utf-8') as f:
                data = yaml.safe_load(f)
        except OSError as err:
            raise ScenarioError(f'{origin}: cannot read: {err}') from err
        except yaml.YAMLError as err:
            raise ScenarioError(f'{origin}: not valid YAML: {err}') from err
    if not isinstance(data, Mapping):
        raise ScenarioError(f'{origin}: expected a mapping at the top level')
    try:
        if 'name' not in data or not isinstance(data['name'], str) or not data['name']:
            raise ScenarioError("missing required key 'name' (a string)")
        scenario = data['name']
        base = {k: v for k, v in data.items() if k != 'variants'}
        variants = data.get('variants')
        if variants is None:
            return [resolve(base, scenario, scenario)]
        if not isinstance(variants, Sequence) or isinstance(variants, str) or not variants:
            raise ScenarioError('variants: expected a non-empty list of mappings')
        runs, seen = [], set()
        for i, variant in enumerate(variants):
            if not isinstance(variant, Mapping) or not isinstance(variant.get('name'), str):
                raise ScenarioError(f'variants[{i}]: expected a mapping with a name')
            vname = variant['name']
            if vname in seen:
                raise ScenarioError(f'variants[{i}]: duplicate name {vname!r}')
            seen.add(vname)
            if 'variants' in variant:
                raise ScenarioError(f'variants[{i}]: variants cannot nest')
            merged = _merge(base, {k: v for k, v in variant.items() if k != 'name'})
            try:
                runs.append(resolve(merged, vname, scenario))
            except ScenarioError as err:
                raise ScenarioError(f'variants[{i}] ({vname}): {err}') from err
        return runs
    except ScenarioError as err:
        raise ScenarioError(f'{origin}: {err}') from err
