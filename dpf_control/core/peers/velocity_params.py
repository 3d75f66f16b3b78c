"""Parameters of the velocity-level peers (Regulated Pure Pursuit, Stanley, MPPI, wheel PI loop).

Plain data, no ROS. :data:`PARAMETERS` lists the ``dpf_controller`` parameters they add
(``rpp.*``, ``stanley.*``, ``mppi.*``, ``wheel_pi.*``; names as in ``config/controller.yaml``) and
:func:`velocity_params_from_values` builds the validated :class:`VelocityParams` from a flat
``{name: value}`` mapping.

Regulated Pure Pursuit defaults are Nav2's (``nav2_regulated_pure_pursuit_controller``,
``parameter_handler.cpp``) scaled to this robot: Nav2 tunes them for about 0.5 m/s
(``desired_linear_vel``); the paper's runs go at 1 to 1.4 m/s on a platform with a 1.5 m
track. Lengths and speeds are scaled by :data:`RPP_SCALE` = 2 so that times are kept
(``lookahead_time`` 1.5 s, rotation rates and accelerations unchanged):

=====================================  ======  ===========
Nav2 parameter                         Nav2    here
=====================================  ======  ===========
min_lookahead_dist (m)                 0.3     0.6
max_lookahead_dist (m)                 0.9     1.8
lookahead_time (s)                     1.5     1.5
use_velocity_scaled_lookahead_dist     false   true
regulated_linear_scaling_min_radius    0.9     1.8
regulated_linear_scaling_min_speed     0.25    0.5
approach_velocity_scaling_dist (m)     0.6     1.2
min_approach_linear_velocity (m/s)     0.05    0.1
rotate_to_heading_min_angle (rad)      0.785   0.785
rotate_to_heading_angular_vel (rad/s)  1.8     1.8
max_angular_accel (rad/s^2)            3.2     3.2
=====================================  ======  ===========

Two choices differ from the Nav2 defaults on purpose: the lookahead is velocity scaled (the
feature being compared), and the goal tolerance is 3 cm instead of the goal checker's 0.25 m,
because the benchmark asks every controller to stop within 5 cm of the path's end.
``desired_linear_vel`` is the desired speed the controller is given (``/desired_speed``).

MPPI defaults (:class:`MppiParams`) are the configuration a Nav2 Jazzy user runs
(``nav2_bringup/params/nav2_params.yaml``, ``FollowPath`` and ``controller_frequency``; values it
does not set from the getParam defaults of ``nav2_mppi_controller/src``), scaled as pure
pursuit's: lengths, linear speeds and linear accelerations by :data:`MPPI_SCALE` = 2, times,
angular rates and angular accelerations, weights, powers and point counts unchanged. ``vx_max``
is the desired speed (as ``desired_linear_vel`` above):

=========================================  ===========  ===========
Nav2 parameter                             Nav2         here
=========================================  ===========  ===========
batch_size, time_steps                     2000, 56     2000, 56
model_dt (s), controller_frequency (Hz)    0.05, 20     0.05, 20
temperature, gamma                         0.3, 0.015   0.3, 0.015
regenerate_noises                          true         true
vx_std (m/s), wz_std (rad/s)               0.2, 0.4     0.4, 0.4
vx_max, vx_min (m/s)                       0.5, -0.35   v_d, -0.7
wz_max (rad/s), az_max (rad/s^2)           1.9, 3.5     1.9, 3.5
ax_max, ax_min (m/s^2)                     3, -3        6, -6
prune_distance (m)                         1.7          3.4
path spacing (global costmap, m)           0.05         0.1
pose search distance (costmap half, m)     1.5          3.0
xy_goal_tolerance (m)                      0.25         0.03
threshold_to_consider (m)                  1.4 / 0.5    2.8 / 1.0
=========================================  ===========  ===========

Critic weights and powers are the bringup file's: Constraint 4, Goal 5, GoalAngle 3,
PreferForward 5, PathAlign 14 (offset 20, point step 4), PathFollow 5 (offset 5), PathAngle 2
(offset 4, max angle 1 rad), all powers 1; Twirling (10) is listed but commented out there, so
it is here off by default (``mppi.twirling_enabled``). The goal tolerance is the benchmark's (as
for pure pursuit). The local path is lengthened to ``1.2 vx_max time_steps model_dt`` when that
is longer than ``prune_distance`` (Nav2's README: prune distance in proportion to the speed and
the horizon; 1.2 = 1.7 m over the 1.4 m the horizon covers at Nav2's 0.5 m/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

from dpf_control.core import validate
from dpf_control.core.param_spec import ParamSpec

RPP_SCALE = 2.0
"""Factor applied to Nav2's default lengths and speeds (see the module docstring)."""
MPPI_SCALE = RPP_SCALE
"""Factor applied to Nav2 MPPI's default lengths, linear speeds and accelerations."""


def _check(obj: object, *, allow_zero: tuple[str, ...] = ()) -> None:
    for f in fields(obj):  # type: ignore[arg-type]
        value = getattr(obj, f.name)
        if isinstance(value, bool):
            continue
        zero_ok = f.name in allow_zero
        object.__setattr__(obj, f.name, validate.number(
            value, f.name, positive=not zero_ok, minimum=0.0 if zero_ok else None))


@dataclass(frozen=True)
class PurePursuitParams:
    """Regulated Pure Pursuit (Nav2's names; defaults scaled, see the module docstring)."""

    lookahead_dist: float = 0.6 * RPP_SCALE
    min_lookahead_dist: float = 0.3 * RPP_SCALE
    max_lookahead_dist: float = 0.9 * RPP_SCALE
    lookahead_time: float = 1.5
    use_velocity_scaled_lookahead_dist: bool = True
    use_regulated_linear_velocity_scaling: bool = True
    regulated_linear_scaling_min_radius: float = 0.9 * RPP_SCALE
    regulated_linear_scaling_min_speed: float = 0.25 * RPP_SCALE
    approach_velocity_scaling_dist: float = 0.6 * RPP_SCALE
    min_approach_linear_velocity: float = 0.05 * RPP_SCALE
    use_rotate_to_heading: bool = True
    rotate_to_heading_min_angle: float = 0.785
    rotate_to_heading_angular_vel: float = 1.8
    max_angular_accel: float = 3.2
    allow_reversing: bool = False
    goal_dist_tolerance: float = 0.03
    goal_yaw_tolerance: float = 0.25

    def __post_init__(self) -> None:
        _check(self)
        if self.min_lookahead_dist > self.max_lookahead_dist:
            raise ValueError('min_lookahead_dist must not exceed max_lookahead_dist')
        if self.allow_reversing and self.use_rotate_to_heading:
            raise ValueError('use_rotate_to_heading and allow_reversing cannot both be true '
                             '(as in Nav2)')


@dataclass(frozen=True)
class StanleyParams:
    """Stanley steering law ``delta = psi + atan(k e / (k_soft + v))`` (Hoffmann et al. 2007).

    ``k`` (1/s) sets the small-error decay ``e' = -k e`` of the front point's cross-track
    error; ``k_soft`` (m/s) keeps the gain finite at low speed; ``max_steer`` (rad) bounds the
    direction of the front point's velocity; the stop at the end of the path limits the speed
    to ``min(sqrt(2 a s_rem), lambda s_rem)`` with ``a`` = ``stop_decel`` (m/s^2) and
    ``lambda`` = ``stop_gain`` (1/s): constant deceleration, then an exponential approach that
    the wheel loop's lag cannot carry past the end.
    """

    k: float = 2.5
    k_soft: float = 1.0
    max_steer: float = 1.2
    stop_decel: float = 1.0
    stop_gain: float = 2.0

    def __post_init__(self) -> None:
        _check(self)
        if not self.max_steer < math.pi / 2:
            raise ValueError('max_steer must be below pi/2 rad')


@dataclass(frozen=True)
class WheelPIParams:
    """Wheel-velocity PI loop: closed-loop wheel dynamics ``s^2 + 2 zeta w_n s + w_n^2``.

    The gains follow by pole placement on the model's wheel inertia ``J = H_11``
    (:func:`dpf_sim.model.reduced_inertia`): ``K_p = 2 zeta w_n J``, ``K_i = w_n^2 J``.
    """

    bandwidth: float = 10.0
    damping: float = 1.0

    def __post_init__(self) -> None:
        _check(self)


@dataclass(frozen=True)
class MppiParams:
    """Nav2's MPPI controller (``nav2_mppi_controller``; defaults scaled, module docstring).

    Integer fields (sizes, counts, powers, the seed) must be whole numbers; ``vx_min`` and
    ``ax_min`` are <= 0; a critic weight of 0 removes that critic.
    """

    batch_size: int = 2000
    time_steps: int = 56
    model_dt: float = 0.05
    controller_frequency: float = 20.0
    iteration_count: int = 1
    temperature: float = 0.3
    gamma: float = 0.015
    vx_std: float = 0.2 * MPPI_SCALE
    wz_std: float = 0.4
    vx_min: float = -0.35 * MPPI_SCALE
    wz_max: float = 1.9
    ax_max: float = 3.0 * MPPI_SCALE
    ax_min: float = -3.0 * MPPI_SCALE
    az_max: float = 3.5
    regenerate_noises: bool = True
    seed: int = 0
    prune_distance: float = 1.7 * MPPI_SCALE
    path_resolution: float = 0.05 * MPPI_SCALE
    pose_search_distance: float = 1.5 * MPPI_SCALE
    goal_dist_tolerance: float = 0.03
    goal_yaw_tolerance: float = 0.25
    constraint_weight: float = 4.0
    constraint_power: int = 1
    goal_weight: float = 5.0
    goal_power: int = 1
    goal_threshold: float = 1.4 * MPPI_SCALE
    goal_angle_weight: float = 3.0
    goal_angle_power: int = 1
    goal_angle_threshold: float = 0.5 * MPPI_SCALE
    prefer_forward_weight: float = 5.0
    prefer_forward_power: int = 1
    prefer_forward_threshold: float = 0.5 * MPPI_SCALE
    path_align_weight: float = 14.0
    path_align_power: int = 1
    path_align_threshold: float = 0.5 * MPPI_SCALE
    path_align_offset: int = 20
    path_align_point_step: int = 4
    path_follow_weight: float = 5.0
    path_follow_power: int = 1
    path_follow_threshold: float = 1.4 * MPPI_SCALE
    path_follow_offset: int = 5
    path_angle_weight: float = 2.0
    path_angle_power: int = 1
    path_angle_threshold: float = 0.5 * MPPI_SCALE
    path_angle_offset: int = 4
    path_angle_max_angle: float = 1.0
    twirling_enabled: bool = False
    twirling_weight: float = 10.0
    twirling_power: int = 1

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool):
                continue
            if f.name in _MPPI_NEGATIVE:
                number = validate.number(value, f.name, maximum=0.0)
            else:
                number = validate.number(value, f.name, positive=f.name not in _MPPI_ZERO_OK,
                                         minimum=0.0)
            if f.type == 'int':
                if not number.is_integer():
                    raise ValueError(f'{f.name} must be a whole number, got {value!r}')
                object.__setattr__(self, f.name, int(number))
            else:
                object.__setattr__(self, f.name, number)
        if self.ax_min >= 0.0:
            raise ValueError(f'ax_min must be negative, got {self.ax_min}')
        if self.time_steps < 2:
            raise ValueError(f'time_steps must be at least 2, got {self.time_steps}')
        if 1.0 / self.controller_frequency > self.model_dt + 1e-9:
            raise ValueError('1 / controller_frequency must not exceed model_dt (as in Nav2: '
                             f'{1.0 / self.controller_frequency:g} s > {self.model_dt:g} s)')

    @property
    def shift_control_sequence(self) -> bool:
        """Nav2 shifts the sequence between updates when the update period equals model_dt."""
        return abs(1.0 / self.controller_frequency - self.model_dt) < 1e-6


_MPPI_NEGATIVE = ('vx_min', 'ax_min')
"""MPPI fields that are <= 0."""
_MPPI_ZERO_OK = ('gamma', 'seed', 'goal_dist_tolerance', 'goal_yaw_tolerance',
                 'constraint_weight', 'goal_weight', 'goal_angle_weight', 'prefer_forward_weight',
                 'path_align_weight', 'path_follow_weight', 'path_angle_weight',
                 'twirling_weight', 'goal_threshold', 'goal_angle_threshold',
                 'prefer_forward_threshold', 'path_align_threshold', 'path_follow_threshold',
                 'path_angle_threshold', 'path_align_offset', 'path_follow_offset',
                 'path_angle_offset', 'path_angle_max_angle')
"""MPPI fields that may be 0."""


@dataclass(frozen=True)
class VelocityParams:
    """Everything the velocity-level peers need beyond :class:`ControllerConfig`."""

    rpp: PurePursuitParams = field(default_factory=PurePursuitParams)
    stanley: StanleyParams = field(default_factory=StanleyParams)
    mppi: MppiParams = field(default_factory=MppiParams)
    wheel_pi: WheelPIParams = field(default_factory=WheelPIParams)


_DOCS = {
    'rpp.lookahead_dist': 'fixed lookahead distance when not velocity scaled (m)',
    'rpp.min_lookahead_dist': 'smallest velocity-scaled lookahead distance (m)',
    'rpp.max_lookahead_dist': 'largest velocity-scaled lookahead distance (m)',
    'rpp.lookahead_time': 'lookahead distance = |v| * lookahead_time (s)',
    'rpp.use_velocity_scaled_lookahead_dist': 'scale the lookahead with the speed',
    'rpp.use_regulated_linear_velocity_scaling': 'slow down on curvature below the min radius',
    'rpp.regulated_linear_scaling_min_radius': 'curvature regulation starts below this (m)',
    'rpp.regulated_linear_scaling_min_speed': 'regulated speed is not reduced below this (m/s)',
    'rpp.approach_velocity_scaling_dist': 'slow down over this distance to the end (m)',
    'rpp.min_approach_linear_velocity': 'smallest speed on the approach to the end (m/s)',
    'rpp.use_rotate_to_heading': 'rotate in place when the carrot is far off the heading',
    'rpp.rotate_to_heading_min_angle': 'rotate in place above this angle to the carrot (rad)',
    'rpp.rotate_to_heading_angular_vel': 'yaw rate of the rotation in place (rad/s)',
    'rpp.max_angular_accel': 'yaw acceleration of the rotation in place (rad/s^2)',
    'rpp.allow_reversing': 'drive backwards to a carrot behind (needs no rotate to heading)',
    'rpp.goal_dist_tolerance': 'within this of the end: rotate to the end heading and stop (m)',
    'rpp.goal_yaw_tolerance': 'end heading tolerance of the final rotation (rad)',
    'stanley.k': 'cross-track gain of the Stanley law (1/s)',
    'stanley.k_soft': 'softening speed of the Stanley law (m/s)',
    'stanley.max_steer': 'largest steering angle of the front point (rad)',
    'stanley.stop_decel': 'deceleration of the stop at the end of the path (m/s^2)',
    'stanley.stop_gain': 'speed / distance left in the last part of the stop (1/s)',
    'wheel_pi.bandwidth': 'natural frequency of the wheel-velocity PI loop (rad/s)',
    'wheel_pi.damping': 'damping ratio of the wheel-velocity PI loop',
}

_MPPI_DOCS = {
    'mppi.batch_size': 'sampled control sequences per update (Nav2 batch_size)',
    'mppi.time_steps': 'steps of each sampled sequence (Nav2 time_steps), >= 2',
    'mppi.model_dt': 'time step of the sampled sequences (s)',
    'mppi.controller_frequency': 'MPPI updates per second, the command held between them '
                                 '(Hz); 1 / frequency <= model_dt, equal: sequence shifted',
    'mppi.iteration_count': 'optimisation iterations per update',
    'mppi.temperature': 'softmax temperature of the trajectory weights (lower: greedier)',
    'mppi.gamma': 'weight of the control cost gamma / std^2 sum_t u_t (u_b,t - u_t) (Nav2 gamma)',
    'mppi.vx_std': 'standard deviation of the sampled forward speed (m/s)',
    'mppi.wz_std': 'standard deviation of the sampled yaw rate (rad/s)',
    'mppi.vx_min': 'lowest forward speed (m/s, <= 0: reversing allowed); vx_max is the '
                   'desired speed',
    'mppi.wz_max': 'largest yaw rate (rad/s)',
    'mppi.ax_max': 'largest acceleration of the forward speed (m/s^2)',
    'mppi.ax_min': 'largest deceleration of the forward speed (m/s^2, < 0)',
    'mppi.az_max': 'largest yaw acceleration (rad/s^2)',
    'mppi.regenerate_noises': 'draw new noise every update (false: once per path, Nav2 option)',
    'mppi.seed': 'seed of the noise generator (runs are reproducible)',
    'mppi.prune_distance': 'length of the local path ahead of the robot (m), at least '
                           '1.2 vx_max time_steps model_dt',
    'mppi.path_resolution': 'spacing of the path points the critics see (m)',
    'mppi.pose_search_distance': 'the robot is located on the path within this of the last '
                                 'place (m; Nav2 max_robot_pose_search_dist)',
    'mppi.goal_dist_tolerance': 'goal checker: within this of the end, the end heading (m)',
    'mppi.goal_yaw_tolerance': 'goal checker: then within this of the end heading, stop (rad)',
    'mppi.constraint_weight': 'ConstraintCritic weight (speed outside [vx_min, vx_max])',
    'mppi.constraint_power': 'ConstraintCritic power',
    'mppi.goal_weight': 'GoalCritic weight (mean distance to the end)',
    'mppi.goal_power': 'GoalCritic power',
    'mppi.goal_threshold': 'GoalCritic acts within this of the end (m)',
    'mppi.goal_angle_weight': 'GoalAngleCritic weight (mean angle to the end heading)',
    'mppi.goal_angle_power': 'GoalAngleCritic power',
    'mppi.goal_angle_threshold': 'GoalAngleCritic acts within this of the end (m)',
    'mppi.prefer_forward_weight': 'PreferForwardCritic weight (backward distance)',
    'mppi.prefer_forward_power': 'PreferForwardCritic power',
    'mppi.prefer_forward_threshold': 'PreferForwardCritic acts farther than this from the end '
                                     '(m)',
    'mppi.path_align_weight': 'PathAlignCritic weight (mean distance to the path)',
    'mppi.path_align_power': 'PathAlignCritic power',
    'mppi.path_align_threshold': 'PathAlignCritic acts farther than this from the end (m)',
    'mppi.path_align_offset': 'PathAlignCritic acts once the furthest reached path point is '
                              'at least this index (Nav2 offset_from_furthest)',
    'mppi.path_align_point_step': 'PathAlignCritic uses every this-many-th trajectory point',
    'mppi.path_follow_weight': 'PathFollowCritic weight (end distance to a path point ahead)',
    'mppi.path_follow_power': 'PathFollowCritic power',
    'mppi.path_follow_threshold': 'PathFollowCritic acts farther than this from the end (m)',
    'mppi.path_follow_offset': 'PathFollowCritic target: this many points past the furthest '
                               'reached',
    'mppi.path_angle_weight': 'PathAngleCritic weight (end heading to a path point ahead)',
    'mppi.path_angle_power': 'PathAngleCritic power',
    'mppi.path_angle_threshold': 'PathAngleCritic acts farther than this from the end (m)',
    'mppi.path_angle_offset': 'PathAngleCritic target: this many points past the furthest '
                              'reached',
    'mppi.path_angle_max_angle': 'PathAngleCritic acts when the target is more than this off '
                                 'the heading (rad)',
    'mppi.twirling_enabled': 'TwirlingCritic on (commented out in Nav2\'s shipped parameters)',
    'mppi.twirling_weight': 'TwirlingCritic weight (mean |yaw rate|)',
    'mppi.twirling_power': 'TwirlingCritic power',
}

_GROUPS: dict[str, Any] = {'rpp': PurePursuitParams, 'stanley': StanleyParams,
                           'mppi': MppiParams, 'wheel_pi': WheelPIParams}
_DEFAULTS = VelocityParams()
_HIGH = {'rpp.rotate_to_heading_min_angle': math.pi, 'rpp.goal_yaw_tolerance': math.pi,
         'stanley.max_steer': math.pi / 2, 'mppi.batch_size': 100_000, 'mppi.time_steps': 1000,
         'mppi.iteration_count': 100, 'mppi.seed': 2**31 - 1, 'mppi.goal_yaw_tolerance': math.pi,
         'mppi.path_angle_max_angle': math.pi, 'mppi.vx_min': 0.0, 'mppi.ax_min': 0.0}
"""Upper bounds of node parameters that differ from :data:`HIGH`."""
_LOW = {'mppi.vx_min': -100.0, 'mppi.ax_min': -1e3, 'mppi.batch_size': 1,
        'mppi.time_steps': 2, 'mppi.iteration_count': 1}
"""Lower bounds of node parameters that differ from 0."""
HIGH = 1e3
"""Upper bound of the numeric node parameters (all >= 0 but those of :data:`_LOW`)."""


def _spec(name: str, doc: str) -> ParamSpec:
    group, key = name.split('.')
    default = getattr(getattr(_DEFAULTS, group), key)
    if isinstance(default, bool):
        return ParamSpec(name, default, doc)
    return ParamSpec(name, default, doc, _LOW.get(name, 0.0), _HIGH.get(name, HIGH))


SPECS: tuple[ParamSpec, ...] = tuple(
    replace(_spec(name, doc), section='--- velocity-level peers (modes regulated_pure_pursuit, '
                                      'stanley); see README "Baselines"') if i == 0
    else _spec(name, doc) for i, (name, doc) in enumerate(_DOCS.items())) + tuple(
    replace(_spec(name, doc), section="--- MPPI (mode mppi): Nav2's nav2_mppi_controller, "
                                      'defaults scaled; see README "Baselines"') if i == 0
    else _spec(name, doc) for i, (name, doc) in enumerate(_MPPI_DOCS.items()))
"""``dpf_controller`` parameters of the velocity-level peers (defaults from the dataclasses)."""

PARAMETERS: dict[str, tuple[object, str]] = {s.name: (s.default, s.description) for s in SPECS}
"""``{name: (default, description)}`` of :data:`SPECS`."""


def velocity_params_from_values(values: dict[str, object]) -> VelocityParams:
    """:class:`VelocityParams` from flat values (missing names take their defaults)."""
    groups: dict[str, Any] = {}
    for group, cls in _GROUPS.items():
        kwargs = {}
        for f in fields(cls):
            name = f'{group}.{f.name}'
            default, _ = PARAMETERS[name]
            value = values.get(name, default)
            if isinstance(default, bool):
                if not isinstance(value, bool):
                    raise ValueError(f'{name} must be true or false, got {value!r}')
            elif isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f'{name} must be a number, got {value!r}')
            kwargs[f.name] = value
        try:
            groups[group] = cls(**kwargs)
        except ValueError as err:
            raise ValueError(f'{group}: {err}') from err
    return VelocityParams(**groups)
