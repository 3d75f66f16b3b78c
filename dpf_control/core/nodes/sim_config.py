"""The simulator node's configuration (pure, no ROS): parameters in, a validated
:class:`SimConfig` out, the engine it steps, the odometry covariance of its noise.

:func:`build_config` turns the ``dpf_simulator`` parameter values
(:data:`dpf_control.core.nodes.sim_params.SIM_SPECS`) into a :class:`SimConfig` or a
``ValueError`` that names the culprit; :func:`make_engine` builds the
:class:`dpf_sim.engine.Engine` of ``engine`` (:func:`dpf_sim.engines.make_engine`: ``native``,
the package's plant, or ``mujoco``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any, NamedTuple

from dpf_control.core import validate
from dpf_control.core.nodes import plausibility
from dpf_control.core.nodes.sim_params import MODES, SIM_DEFAULTS
from dpf_sim import engines
from dpf_sim.engine import Engine
from dpf_sim.noise import NoiseOptions
from dpf_sim.params import PlantOptions, RobotParams

PLANT_EFFECTS = ('wheel_friction', 'coulomb_friction', 'coulomb_speed', 'command_delay',
                 'payload_mass', 'payload_x', 'payload_y', 'payload_inertia', 'slip', 'mu')
"""The ``plant.*`` parameters that are :class:`PlantOptions` fields of the same name."""


@dataclass(frozen=True)
class SimConfig:
    """Validated node configuration (see ``build_config``)."""

    robot: RobotParams
    plant: PlantOptions
    noise: NoiseOptions
    initial_pose: tuple[float, float, float]
    initial_speed: float
    control_period: float
    substeps: int
    mode: str
    real_time_factor: float
    command_timeout: float
    resend_period: float
    stop_time: float
    wheel_joints: tuple[str, str]
    odom_frame: str
    base_frame: str
    engine: str = 'native'

    @property
    def period_ns(self) -> int:
        """``control_period`` in whole nanoseconds (the stamps are multiples of it)."""
        return round(self.control_period * 1e9)

    def stopped(self, sim_time: float) -> bool:
        """``stop_time`` (if any) reached at simulated time ``sim_time``: no more steps."""
        return self.stop_time > 0.0 and sim_time >= self.stop_time - 0.5 * self.control_period


def _finite(name: str, value: Any) -> float:
    return validate.number(value, f'parameter {name}')


def _positive(name: str, value: Any, allow_inf: bool = False) -> float:
    return validate.number(value, f'parameter {name}', positive=True, allow_inf=allow_inf)


def _non_negative(name: str, value: Any) -> float:
    return validate.number(value, f'parameter {name}', minimum=0.0)


def build_config(values: Mapping[str, Any]) -> SimConfig:
    """Validate parameter values (keys as in ``SIM_DEFAULTS``); ``ValueError`` names the
    culprit."""
    missing = sorted(set(SIM_DEFAULTS) - set(values))
    if missing:
        raise ValueError(f'missing parameter(s) {missing}')
    try:
        robot = RobotParams.from_mapping(
            {f.name: values[f'robot.{f.name}'] for f in fields(RobotParams)})
    except ValueError as err:
        raise ValueError(f'parameter robot.*: {err}') from err
    limit = values['plant.torque_limit']
    try:
        limit = float(limit)
        plant = PlantOptions(torque_limit=math.inf if limit == 0.0 else limit,
                             **{key: values[f'plant.{key}'] for key in PLANT_EFFECTS})
    except (TypeError, ValueError) as err:
        raise ValueError(f'parameter plant.*: {err} (plant.torque_limit: 0 or .inf for none)'
                         ) from err
    problem = plausibility.payload_problem(robot, plant)
    if problem:   # each value in range, together absurd
        raise ValueError(f'parameters plant.payload_*: {problem}')
    noise_values = {key: values[f'noise.{key}'] for key in (
        'position', 'yaw', 'linear', 'angular', 'wheel_position', 'wheel_velocity')}
    seed = values['noise.seed']
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f'parameter noise.seed must be an integer >= 0, got {seed!r}')
    try:
        noise = NoiseOptions(**noise_values, seed=seed)
    except (TypeError, ValueError) as err:
        raise ValueError(f'parameter noise.*: {err}') from err
    pose = list(values['initial_pose'])
    if len(pose) != 3:
        raise ValueError(f'parameter initial_pose must be [x, y, yaw], got {pose!r}')
    x, y, yaw = (_finite('initial_pose', v) for v in pose)
    problem = plausibility.pose_problem(x, y)
    if problem:
        raise ValueError(f'parameter initial_pose: {problem}')
    substeps = values['substeps']
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise ValueError(f'parameter substeps must be an integer >= 1, got {substeps!r}')
    mode = values['mode']
    if mode not in MODES:
        raise ValueError(f'parameter mode must be one of {list(MODES)}, got {mode!r}')
    joints = list(values['wheel_joints'])
    if len(joints) != 2 or not all(isinstance(j, str) and j for j in joints) or \
            joints[0] == joints[1]:
        raise ValueError('parameter wheel_joints must be two distinct non-empty names '
                         f'[right, left], got {joints!r}')
    frames = {}
    for key in ('odom_frame', 'base_frame'):
        if not isinstance(values[key], str) or not values[key]:
            raise ValueError(f'parameter {key} must be a non-empty string, got {values[key]!r}')
        frames[key] = values[key]
    if values['engine'] not in engines.ENGINES:
        raise ValueError(f"parameter engine must be one of {list(engines.ENGINES)}, got "
                         f"{values['engine']!r}")
    period = _positive('control_period', values['control_period'])
    if round(period * 1e9) < 1:
        raise ValueError(f'parameter control_period must be at least 1 ns, got {period}')
    return SimConfig(
        robot=robot,
        plant=plant,
        noise=noise,
        initial_pose=(x, y, yaw),
        initial_speed=_finite('initial_speed', values['initial_speed']),
        control_period=period,
        substeps=substeps,
        mode=mode,
        real_time_factor=_positive('real_time_factor', values['real_time_factor']),
        command_timeout=_positive('command_timeout', values['command_timeout'],
                                  allow_inf=True),
        resend_period=_positive('resend_period', values['resend_period']),
        stop_time=_non_negative('stop_time', values['stop_time']),
        wheel_joints=(joints[0], joints[1]),
        odom_frame=frames['odom_frame'],
        base_frame=frames['base_frame'],
        engine=values['engine'],
    )


def make_engine(config: SimConfig) -> Engine:
    """The engine of ``config.engine``, the robot at ``initial_pose`` (moving at
    ``initial_speed``)."""
    engine = engines.make_engine(config.engine, config.robot, config.plant, config.substeps)
    engine.reset(*config.initial_pose, speed=config.initial_speed)
    return engine


def odometry_covariance(noise: NoiseOptions) -> tuple[list[float], list[float]]:
    """The pose and twist covariances (row-major 6 x 6, ``x y z roll pitch yaw``) of odometry
    published with ``noise``: the variances of x, y, yaw and of the forward speed and yaw
    rate on the diagonal, zeros elsewhere (all zero when noise is off)."""
    pose = [0.0] * 36
    pose[0] = pose[7] = noise.position**2
    pose[35] = noise.yaw**2
    twist = [0.0] * 36
    twist[0] = noise.linear**2
    twist[35] = noise.angular**2
    return pose, twist


class ConfigChange(NamedTuple):
    """What a run-time parameter change asks of a running simulator."""

    plant: bool
    """New plant effects (a payload): the engine's options, from the next step on."""
    noise: bool
    """New noise settings: a new noise sequence and covariance."""
    timer_period: float | None
    """The timer's new period (wall s: realtime ``control_period / real_time_factor``,
    lockstep ``resend_period``), or ``None`` if unchanged."""


def config_change(old: SimConfig, new: SimConfig) -> ConfigChange:
    """What changes from ``old`` to ``new`` (same mode: ``mode`` is read-only)."""
    period = None
    if new.mode == 'realtime' and new.real_time_factor != old.real_time_factor:
        period = new.control_period / new.real_time_factor
    elif new.mode == 'lockstep' and new.resend_period != old.resend_period:
        period = new.resend_period
    return ConfigChange(new.plant != old.plant, new.noise != old.noise, period)
