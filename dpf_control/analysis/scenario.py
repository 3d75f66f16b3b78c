"""Scenario files: one experiment (and its variants) as YAML, validated with clear errors.

A scenario names everything a closed-loop run needs::

    name: line_yx                      # required, used for bag and figure names
    description: section 3.2, line y = x
    path: "start 0 0 45; line 30"      # spec text, or the YAML spec mapping (core.pathspec)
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

Names (of the scenario and of its variants) name the bag folders, so they must be plain names:
letters, digits, ``_``, ``-`` and ``.``, starting with a letter or a digit, at most 64
characters (no ``/``, no ``..``). Every value has a range, refused beyond with the reason:

==========================  ====================================================================
``control_period``          1e-4 .. 0.1 s, and ``period * pole <= 0.2`` for the fastest pole of
                            the controller's loops (``s^2 + k_d s + k_p``, the heading loop,
                            ``k_v``, ``k_stop``): the sampled loop is unstable beyond (the
                            default gains, fastest pole 2 /s, allow 0.1 s; 0.2 s already
                            diverges on the paper's circle)
``duration``                > 0, at most 1,000,000 control periods (``duration / period``)
``substeps``                1 .. 100
``desired_speed``           ``|v| <=`` the controller's ``max_speed`` (6 m/s by default), of the
                            sign of the direction of travel (``>= 0`` with ``L > -d``, ``<= 0``
                            with ``L < -d``: the controller refuses the other sign); the
                            schedule's times ``>= 0``, increasing
``initial``                 ``|x|, |y| <= 1e6`` m, ``|yaw_deg| <= 360``, ``|speed| <= max_speed``
``plant``                   mass factors in ``(0, 100]``, ``torque_limit >= 1e-3`` N m (or
                            ``.inf``), ``wheel_friction`` in ``[0, 100]`` N m s/rad
``robot``                   each value within a factor 1000 of the LABMATE's
``noise``                   std ``position <= 10`` m, ``yaw <= pi`` rad, the others ``<= 100``;
                            ``seed`` an integer in ``[0, 2^32 - 1]``
==========================  ====================================================================

A scenario file is UTF-8 YAML of at most 1 MiB.
"""

from __future__ import annotations

import copy
import itertools
import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from dpf_control.core import validate
from dpf_control.core.errors import PathError
from dpf_control.core.inputs import InputFileError, load_yaml, read_text
from dpf_control.core.law.controller import ControllerConfig
from dpf_control.core.nodes.controller_params import DEFAULTS, config_from_values
from dpf_control.core.nodes.sim_params import SIM_SPECS
from dpf_control.core.param_spec import defaults
from dpf_control.core.paths.path import GeometricPath
from dpf_control.core.paths.pathspec import parse_spec_text, parse_spec_yaml
from dpf_sim.engines import ENGINES
from dpf_sim.noise import NoiseOptions
from dpf_sim.params import PlantOptions, RobotParams

SIM_DEFAULTS = defaults(SIM_SPECS)
"""The simulator's defaults: a scenario's ``control_period`` and ``substeps`` default to them."""

TOP_KEYS = {'name', 'description', 'figure', 'path', 'desired_speed', 'duration',
            'control_period', 'substeps', 'initial', 'robot', 'plant', 'noise', 'controller',
            'engine', 'variants'}
INITIAL_KEYS = {'point', 'x', 'y', 'yaw_deg', 'speed'}
PLANT_KEYS = {'m_c_factor', 'm_w_factor', 'torque_limit', 'wheel_friction', 'coulomb_friction',
              'coulomb_speed', 'command_delay', 'payload_mass', 'payload_x', 'payload_y',
              'payload_inertia', 'slip', 'mu'}
NOISE_KEYS = {'position', 'yaw', 'linear', 'angular', 'wheel_position', 'wheel_velocity',
              'seed'}


NAME_PATTERN = re.compile(r'[A-Za-z0-9][A-Za-z0-9_.-]{0,63}')
"""A plain name: it becomes a folder name, so no separators and no ``.``/``..``."""
MAX_FILE_BYTES = 1 << 20
CONTROL_PERIOD_RANGE = (1e-4, 0.1)
"""Shortest and longest control period (s)."""
PERIOD_TIMES_POLE = 0.2
"""Largest ``control_period * pole`` for the fastest closed-loop pole of the gains."""
MAX_STEPS = 1_000_000
"""Most control periods in one run (``duration / control_period``)."""
MAX_SUBSTEPS = 100
MAX_COORDINATE = 1e6
MAX_MASS_FACTOR = 100.0
MIN_TORQUE_LIMIT = 1e-3
MAX_WHEEL_FRICTION = 100.0
PLANT_EFFECT_RANGES = {
    'coulomb_friction': (0.0, 100.0),       # N m per wheel
    'coulomb_speed': (1e-6, 10.0),          # rad/s, the smoothing of the dry friction
    'payload_mass': (0.0, 1e4),             # kg
    'payload_x': (-100.0, 100.0),           # m, from base_link
    'payload_y': (-100.0, 100.0),           # m
    'payload_inertia': (0.0, 1e5),          # kg m^2 about the payload's centre
    'mu': (1e-3, 100.0),                    # floor friction coefficient (with slip)
}
"""Ranges of the plant effects (``plant.*``)."""
MAX_COMMAND_DELAY = 100
"""Most control periods a command may be delayed."""
MAX_NOISE = {'position': 10.0, 'yaw': math.pi, 'linear': 100.0, 'angular': 100.0,
             'wheel_position': 100.0, 'wheel_velocity': 100.0}
MAX_SEED = 2**32 - 1
LABMATE = RobotParams()
ROBOT_FACTOR = 1000.0
"""Each ``robot`` value within this factor of the LABMATE's (the paper's robot)."""


class ScenarioError(ValueError):
    """A scenario file or value is malformed; the message names the key."""


class ScenarioFileError(ScenarioError):
    """A scenario file cannot be read at all (missing, a folder, no permission)."""


@dataclass(frozen=True)
class Run:
    """One fully resolved run of a scenario."""

    scenario: str
    name: str
    description: str
    figure: str
    path: GeometricPath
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
    engine: str = 'native'                            # the simulator's engine (dpf_sim.engines)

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


def _number(value: Any, key: str, **limits: Any) -> float:
    """:func:`dpf_control.core.validate.number` in this module's terms (``key: must be ...``)."""
    return validate.number(value, f'{key}:', error=ScenarioError, **limits)


def _effects(plant: dict[str, Any]) -> dict[str, Any]:
    """The plant's optional effects given in the scenario (:data:`PLANT_EFFECT_RANGES`)."""
    return {k: _number(plant[k], f'plant.{k}', minimum=low, maximum=high)
            for k, (low, high) in PLANT_EFFECT_RANGES.items() if k in plant}


def _bounded(value: Any, key: str, bound: float, unit: str = '', why: str = '') -> float:
    """A finite number in ``[-bound, bound]``."""
    number = _number(value, key)
    if abs(number) > bound:
        raise ScenarioError(f'{key}: must be in [-{bound:g}, {bound:g}]{unit}{why}, '
                            f'got {value!r}')
    return number


def _integer(value: Any, key: str, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ScenarioError(f'{key}: expected an integer, got {value!r}')
    if not low <= value <= high:
        raise ScenarioError(f'{key}: must be in [{low}, {high}], got {value!r}')
    return value


def _flag(value: Any, key: str) -> bool:
    if not isinstance(value, bool):
        raise ScenarioError(f'{key}: expected true or false, got {value!r}')
    return value


def _engine(value: Any) -> str:
    if value not in ENGINES:
        raise ScenarioError(f'engine: expected one of {", ".join(ENGINES)}, got {value!r}')
    return str(value)


def _text(value: Any, key: str) -> str:
    if value is None:
        return ''
    if not isinstance(value, str):
        raise ScenarioError(f'{key}: expected a string, got {type(value).__name__}')
    return value


def _plain_name(value: Any, key: str) -> str:
    if not isinstance(value, str) or NAME_PATTERN.fullmatch(value) is None:
        raise ScenarioError(
            f'{key}: {value!r} is not a plain name (it names the bag folder: letters, digits, '
            "'_', '-', '.', starting with a letter or digit, at most 64 characters)")
    return value


def fastest_pole(config: ControllerConfig) -> float:
    """The largest magnitude of the closed-loop poles of the controller's loops (1/s).

    Cross-track ``s^2 + k_d s + k_p`` (eq. 32), heading ``s^2 + k_hd s + k_hp``, speed
    ``s + k_v`` (eq. 33) and end stop ``s^2 + 2 sqrt(k_stop) s + k_stop``.
    """
    g = config.gains

    def second_order(a: float, b: float) -> float:
        disc = a * a - 4.0 * b
        return 0.5 * (a + math.sqrt(disc)) if disc >= 0.0 else math.sqrt(b)

    return max(second_order(g.k_d, g.k_p), second_order(g.k_heading_d, g.k_heading_p),
               g.k_v, math.sqrt(g.k_stop))


def told_gains(period: float, noise: NoiseOptions, controller: dict[str, Any]
               ) -> dict[str, Any]:
    """What a scenario tells ``gains: auto`` (:mod:`dpf_control.core.law.gains`) of its setup:
    its control period and its measurement noise, where they differ from the parameters'
    defaults and its ``controller`` section does not set them."""
    told = {'gains.period': period, 'gains.noise_position': noise.position,
            'gains.noise_yaw': noise.yaw, 'gains.noise_linear': noise.linear,
            'gains.noise_angular': noise.angular}
    return {k: v for k, v in told.items() if k not in controller and v != DEFAULTS[k]}


def _control_period(value: Any, config: ControllerConfig) -> float:
    low, high = CONTROL_PERIOD_RANGE
    period = _number(value, 'control_period', positive=True, minimum=low, maximum=high,
                     unit=' s')
    pole = fastest_pole(config)
    if period * pole > PERIOD_TIMES_POLE:
        raise ScenarioError(
            f'control_period: {period:g} s is too long for the gains (fastest closed-loop '
            f'pole {pole:g} /s; the sampled loop needs period * pole <= {PERIOD_TIMES_POLE:g}, '
            f'here period <= {PERIOD_TIMES_POLE / pole:.3g} s)')
    return period


def _duration(value: Any, period: float) -> float:
    duration = _number(value, 'duration', positive=True)
    steps = duration / period
    if steps > MAX_STEPS:
        raise ScenarioError(
            f'duration: {duration:g} s at a control period of {period:g} s is {steps:.0f} '
            f'steps; at most {MAX_STEPS} (shorten the run or lengthen the period)')
    return duration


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


def _along_the_path(speed: float, key: str, config: ControllerConfig) -> float:
    """``speed`` if its sign is that of the direction of travel ``L`` sets (``>= 0`` with
    ``L > -d``, ``<= 0`` with ``L < -d``), else :class:`ScenarioError`: the controller would
    refuse it and the robot would not move (the controller node's rule)."""
    if speed * config.direction >= 0.0:
        return speed
    if config.direction > 0:
        raise ScenarioError(f'{key}: {speed:g} m/s refused: with L = {config.L:g} > -d the '
                            'robot drives forwards (speed >= 0); backwards needs L < -d and a '
                            'negative speed')
    raise ScenarioError(f'{key}: {speed:g} m/s refused: with L = {config.L:g} < -d the robot '
                        'drives backwards (speed <= 0); forwards needs L > -d and a positive '
                        'speed')


def _schedule(value: Any, config: ControllerConfig) -> tuple[tuple[float, float], ...]:
    why = ' m/s (the controller\'s max_speed)'
    max_speed = config.max_speed
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        speed = _bounded(value, 'desired_speed', max_speed, why=why)
        return ((0.0, _along_the_path(speed, 'desired_speed', config)),)
    if not isinstance(value, Sequence) or isinstance(value, str) or not value:
        raise ScenarioError('desired_speed: expected a number or a list of [t, v] pairs')
    rows = []
    for i, item in enumerate(value):
        if not isinstance(item, Sequence) or isinstance(item, str) or len(item) != 2:
            raise ScenarioError(f'desired_speed[{i}]: expected [t, v], got {item!r}')
        speed = _bounded(item[1], f'desired_speed[{i}] v', max_speed, why=why)
        rows.append((_number(item[0], f'desired_speed[{i}] t', minimum=0.0),
                     _along_the_path(speed, f'desired_speed[{i}] v', config)))
    if any(b[0] <= a[0] for a, b in itertools.pairwise(rows)):
        raise ScenarioError('desired_speed: schedule times must increase')
    if rows[0][0] != 0.0:
        rows.insert(0, (0.0, 0.0))
    return tuple(rows)


def _path(value: Any) -> GeometricPath:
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
    for key, value in robot.to_dict().items():
        nominal = float(getattr(LABMATE, key))
        low, high = nominal / ROBOT_FACTOR, nominal * ROBOT_FACTOR
        if not low <= value <= high:
            raise ScenarioError(f'robot.{key}: must be within a factor {ROBOT_FACTOR:g} of the '
                                f"LABMATE's {nominal:g} ([{low:g}, {high:g}]), got {value:g}")
    plant = _mapping(data.get('plant'), 'plant', PLANT_KEYS)
    robot = robot.with_mass_factors(
        *(_number(plant.get(key, 1.0), f'plant.{key}', positive=True, maximum=MAX_MASS_FACTOR)
          for key in ('m_c_factor', 'm_w_factor')))
    try:
        plant_opts = PlantOptions(
            torque_limit=_number(plant.get('torque_limit', math.inf), 'plant.torque_limit',
                                 positive=True, minimum=MIN_TORQUE_LIMIT, allow_inf=True,
                                 unit=' N m'),
            wheel_friction=_number(plant.get('wheel_friction', 0.0), 'plant.wheel_friction',
                                   minimum=0.0, maximum=MAX_WHEEL_FRICTION),
            **_effects(plant), slip=_flag(plant.get('slip', False), 'plant.slip'),
            command_delay=_integer(plant.get('command_delay', 0), 'plant.command_delay', 0,
                                   MAX_COMMAND_DELAY))
        noise_map = _mapping(data.get('noise'), 'noise', NOISE_KEYS)
        noise_values: dict[str, Any] = {
            k: (_integer(v, 'noise.seed', 0, MAX_SEED) if k == 'seed'
                else _number(v, f'noise.{k}', minimum=0.0, maximum=MAX_NOISE[k]))
            for k, v in noise_map.items()}
        noise = NoiseOptions(**noise_values)
    except (TypeError, ValueError) as err:
        if isinstance(err, ScenarioError):
            raise
        raise ScenarioError(str(err)) from err
    controller = _mapping(data.get('controller'), 'controller', set(DEFAULTS))
    low, high = CONTROL_PERIOD_RANGE
    period = _number(data.get('control_period', SIM_DEFAULTS['control_period']),
                     'control_period', positive=True, minimum=low, maximum=high, unit=' s')
    controller = {**told_gains(period, noise, controller), **controller}
    values = dict(DEFAULTS)
    values.update(controller)
    try:
        config: ControllerConfig = config_from_values(values)
    except (TypeError, ValueError) as err:
        raise ScenarioError(f'controller: {err}') from err
    max_speed = config.max_speed
    initial = _mapping(data.get('initial'), 'initial', INITIAL_KEYS)
    point = initial.get('point', 'base_link')
    if point not in ('base_link', 'reference'):
        raise ScenarioError(f"initial.point: expected 'base_link' or 'reference', got {point!r}")
    x = _bounded(initial.get('x', 0.0), 'initial.x', MAX_COORDINATE, ' m')
    y = _bounded(initial.get('y', 0.0), 'initial.y', MAX_COORDINATE, ' m')
    yaw = math.radians(_bounded(initial.get('yaw_deg', 0.0), 'initial.yaw_deg', 360.0))
    if point == 'reference':
        e = robot.d + config.L
        x, y = x - e * math.cos(yaw), y - e * math.sin(yaw)
    speed = _bounded(initial.get('speed', 0.0), 'initial.speed', max_speed,
                     why=' m/s (the controller\'s max_speed)')
    period = _control_period(period, config)
    duration = _duration(data['duration'], period)
    substeps = data.get('substeps', SIM_DEFAULTS['substeps'])
    if not isinstance(substeps, int) or isinstance(substeps, bool) or substeps < 1:
        raise ScenarioError(f'substeps: expected an integer >= 1, got {substeps!r}')
    if substeps > MAX_SUBSTEPS:
        raise ScenarioError(f'substeps: must be <= {MAX_SUBSTEPS}, got {substeps!r}')
    return Run(
        scenario=scenario, name=name,
        description=_text(data.get('description'), 'description'),
        figure=_text(data.get('figure'), 'figure'), path=_path(data['path']),
        path_source=data['path'],
        speed_schedule=_schedule(data['desired_speed'], config),
        duration=duration, control_period=period, substeps=substeps, initial_pose=(x, y, yaw),
        initial_speed=speed, robot=robot, plant=plant_opts, noise=noise, controller=controller,
        engine=_engine(data.get('engine', 'native')))


def read_scenario_file(path: str | os.PathLike[str]) -> Any:
    """The YAML data of a scenario file; one-line :class:`ScenarioError` when it is not one.

    :class:`ScenarioFileError` when the file cannot be read at all. A key given twice is
    refused (YAML would keep the last).
    """
    origin = os.fspath(path)
    try:
        text = read_text(origin, limit=MAX_FILE_BYTES, what='scenario file')
    except OSError as err:
        raise ScenarioFileError(f'{origin}: cannot read: {err.strerror or err}') from err
    except InputFileError as err:
        raise ScenarioError(str(err)) from err
    try:
        return load_yaml(text, origin)
    except InputFileError as err:
        raise ScenarioError(str(err)) from err


def load_runs(source: str | os.PathLike[str] | Mapping[str, Any]) -> list[Run]:
    """All runs of a scenario file (or mapping): its variants, or the scenario itself."""
    if isinstance(source, Mapping):
        data, origin = dict(source), '<mapping>'
    else:
        origin = os.fspath(source)
        data = read_scenario_file(origin)
    if not isinstance(data, Mapping):
        raise ScenarioError(f'{origin}: expected a mapping at the top level')
    try:
        if 'name' not in data:
            raise ScenarioError("missing required key 'name' (a string)")
        scenario = _plain_name(data['name'], 'name')
        base = {k: v for k, v in data.items() if k != 'variants'}
        variants = data.get('variants')
        if variants is None:
            return [resolve(base, scenario, scenario)]
        if not isinstance(variants, Sequence) or isinstance(variants, str) or not variants:
            raise ScenarioError('variants: expected a non-empty list of mappings')
        runs, seen = [], set()
        for i, variant in enumerate(variants):
            if not isinstance(variant, Mapping) or 'name' not in variant:
                raise ScenarioError(f'variants[{i}]: expected a mapping with a name')
            vname = _plain_name(variant['name'], f'variants[{i}].name')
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
