"""Parameters of the velocity-level peers (Regulated Pure Pursuit, Stanley, MPPI, wheel PI loop).

Plain data, no ROS. Each field declares its description and range
(:func:`~dpf_control.core.param_spec.spec_field`, checked at construction); :data:`SPECS`
lists the ``dpf_controller`` parameters they make (``rpp.*``, ``stanley.*``, ``mppi.*``,
``wheel_pi.*``; names as in ``config/controller.yaml``) and :func:`velocity_params_from_values`
builds the validated :class:`VelocityParams` from a flat ``{name: value}`` mapping.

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

from dpf_control.core.param_spec import ParamSpec, check_fields, defaults, field_specs, spec_field

RPP_SCALE = 2.0
"""Factor applied to Nav2's default lengths and speeds (see the module docstring)."""
MPPI_SCALE = RPP_SCALE
"""Factor applied to Nav2 MPPI's default lengths, linear speeds and accelerations."""
HIGH = 1e3
"""Upper bound of the numeric parameters unless a field says otherwise."""


def _positive(default: float, description: str, high: float = HIGH) -> Any:
    """A parameter > 0 (at most ``high``)."""
    return spec_field(default, description, 0.0, high, open_low=True)


def _at_least(low: float, default: float, description: str, high: float = HIGH) -> Any:
    """A parameter in ``[low, high]`` (0 allowed where ``low`` is 0)."""
    return spec_field(default, description, low, high)


@dataclass(frozen=True)
class PurePursuitParams:
    """Regulated Pure Pursuit (Nav2's names; defaults scaled, see the module docstring)."""

    lookahead_dist: float = _positive(
        0.6 * RPP_SCALE, 'fixed lookahead distance when not velocity scaled (m)')
    min_lookahead_dist: float = _positive(
        0.3 * RPP_SCALE, 'smallest velocity-scaled lookahead distance (m)')
    max_lookahead_dist: float = _positive(
        0.9 * RPP_SCALE, 'largest velocity-scaled lookahead distance (m)')
    lookahead_time: float = _positive(1.5, 'lookahead distance = |v| * lookahead_time (s)')
    use_velocity_scaled_lookahead_dist: bool = spec_field(
        True, 'scale the lookahead with the speed')
    use_regulated_linear_velocity_scaling: bool = spec_field(
        True, 'slow down on curvature below the min radius')
    regulated_linear_scaling_min_radius: float = _positive(
        0.9 * RPP_SCALE, 'curvature regulation starts below this (m)')
    regulated_linear_scaling_min_speed: float = _positive(
        0.25 * RPP_SCALE, 'regulated speed is not reduced below this (m/s)')
    approach_velocity_scaling_dist: float = _positive(
        0.6 * RPP_SCALE, 'slow down over this distance to the end (m)')
    min_approach_linear_velocity: float = _positive(
        0.05 * RPP_SCALE, 'smallest speed on the approach to the end (m/s)')
    use_rotate_to_heading: bool = spec_field(
        True, 'rotate in place when the carrot is far off the heading')
    rotate_to_heading_min_angle: float = _positive(
        0.785, 'rotate in place above this angle to the carrot (rad)', math.pi)
    rotate_to_heading_angular_vel: float = _positive(
        1.8, 'yaw rate of the rotation in place (rad/s)')
    max_angular_accel: float = _positive(3.2, 'yaw acceleration of the rotation in place '
                                              '(rad/s^2)')
    allow_reversing: bool = spec_field(
        False, 'drive backwards to a carrot behind (needs no rotate to heading)')
    goal_dist_tolerance: float = _positive(
        0.03, 'within this of the end: rotate to the end heading and stop (m)')
    goal_yaw_tolerance: float = _positive(
        0.25, 'end heading tolerance of the final rotation (rad)', math.pi)

    def __post_init__(self) -> None:
        check_fields(self)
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

    k: float = _positive(2.5, 'cross-track gain of the Stanley law (1/s)')
    k_soft: float = _positive(1.0, 'softening speed of the Stanley law (m/s)')
    max_steer: float = _positive(1.2, 'largest steering angle of the front point (rad)',
                                 math.pi / 2)
    stop_decel: float = _positive(1.0, 'deceleration of the stop at the end of the path '
                                       '(m/s^2)')
    stop_gain: float = _positive(2.0, 'speed / distance left in the last part of the stop '
                                      '(1/s)')

    def __post_init__(self) -> None:
        check_fields(self)
        if not self.max_steer < math.pi / 2:
            raise ValueError('max_steer must be below pi/2 rad')


@dataclass(frozen=True)
class WheelPIParams:
    """Wheel-velocity PI loop: closed-loop wheel dynamics ``s^2 + 2 zeta w_n s + w_n^2``.

    The gains follow by pole placement on the model's wheel inertia ``J = H_11``
    (:func:`dpf_sim.model.reduced_inertia`): ``K_p = 2 zeta w_n J``, ``K_i = w_n^2 J``.
    """

    bandwidth: float = _positive(10.0, 'natural frequency of the wheel-velocity PI loop '
                                       '(rad/s)')
    damping: float = _positive(1.0, 'damping ratio of the wheel-velocity PI loop')
    torque_rate: float = spec_field(25.0, "with joint states: a wheel torque's magnitude "
                                    'rises at most this fast (N m/s; .inf: no limit)', 0.0,
                                    math.inf, open_low=True)

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class MppiParams:
    """Nav2's MPPI controller (``nav2_mppi_controller``; defaults scaled, module docstring).

    Integer fields (sizes, counts, powers, the seed) must be whole numbers; ``vx_min`` and
    ``ax_min`` are <= 0; a critic weight of 0 removes that critic.
    """

    batch_size: int = _at_least(1, 2000, 'sampled control sequences per update (Nav2 '
                                         'batch_size)', 100_000)
    time_steps: int = _at_least(2, 56, 'steps of each sampled sequence (Nav2 time_steps)', 1000)
    model_dt: float = _positive(0.05, 'time step of the sampled sequences (s)')
    controller_frequency: float = _positive(
        20.0, 'MPPI updates per second, the command held between them (Hz); 1 / frequency <= '
              'model_dt, equal: sequence shifted')
    iteration_count: int = _at_least(1, 1, 'optimisation iterations per update', 100)
    temperature: float = _positive(0.3, 'softmax temperature of the trajectory weights (lower: '
                                        'greedier)')
    gamma: float = _at_least(0.0, 0.015, 'weight of the control cost gamma / std^2 sum_t u_t '
                                         '(u_b,t - u_t) (Nav2 gamma)')
    vx_std: float = _positive(0.2 * MPPI_SCALE, 'standard deviation of the sampled forward '
                                                'speed (m/s)')
    wz_std: float = _positive(0.4, 'standard deviation of the sampled yaw rate (rad/s)')
    vx_min: float = _at_least(-100.0, -0.35 * MPPI_SCALE, 'lowest forward speed (m/s, <= 0: '
                              'reversing allowed); vx_max is the desired speed', 0.0)
    wz_max: float = _positive(1.9, 'largest yaw rate (rad/s)')
    ax_max: float = _positive(3.0 * MPPI_SCALE, 'largest acceleration of the forward speed '
                                                '(m/s^2)')
    ax_min: float = _at_least(-1e3, -3.0 * MPPI_SCALE, 'largest deceleration of the forward '
                              'speed (m/s^2, < 0)', 0.0)
    az_max: float = _positive(3.5, 'largest yaw acceleration (rad/s^2)')
    regenerate_noises: bool = spec_field(True, 'draw new noise every update (false: once per '
                                               'path, Nav2 option)')
    seed: int = _at_least(0, 0, 'seed of the noise generator (runs are reproducible)',
                          2**31 - 1)
    prune_distance: float = _positive(1.7 * MPPI_SCALE, 'length of the local path ahead of the '
                                      'robot (m), at least 1.2 vx_max time_steps model_dt')
    path_resolution: float = _positive(0.05 * MPPI_SCALE, 'spacing of the path points the '
                                                          'critics see (m)')
    pose_search_distance: float = _positive(
        1.5 * MPPI_SCALE, 'the robot is located on the path within this of the last place (m; '
                          'Nav2 max_robot_pose_search_dist)')
    goal_dist_tolerance: float = _at_least(0.0, 0.03, 'goal checker: within this of the end, '
                                                      'the end heading (m)')
    goal_yaw_tolerance: float = _at_least(0.0, 0.25, 'goal checker: then within this of the '
                                                     'end heading, stop (rad)', math.pi)
    constraint_weight: float = _at_least(0.0, 4.0, 'ConstraintCritic weight (speed outside '
                                                   '[vx_min, vx_max])')
    constraint_power: int = _positive(1, 'ConstraintCritic power')
    goal_weight: float = _at_least(0.0, 5.0, 'GoalCritic weight (mean distance to the end)')
    goal_power: int = _positive(1, 'GoalCritic power')
    goal_threshold: float = _at_least(0.0, 1.4 * MPPI_SCALE, 'GoalCritic acts within this of '
                                                             'the end (m)')
    goal_angle_weight: float = _at_least(0.0, 3.0, 'GoalAngleCritic weight (mean angle to the '
                                                   'end heading)')
    goal_angle_power: int = _positive(1, 'GoalAngleCritic power')
    goal_angle_threshold: float = _at_least(0.0, 0.5 * MPPI_SCALE, 'GoalAngleCritic acts '
                                                                   'within this of the end (m)')
    prefer_forward_weight: float = _at_least(0.0, 5.0, 'PreferForwardCritic weight (backward '
                                                       'distance)')
    prefer_forward_power: int = _positive(1, 'PreferForwardCritic power')
    prefer_forward_threshold: float = _at_least(
        0.0, 0.5 * MPPI_SCALE, 'PreferForwardCritic acts farther than this from the end (m)')
    path_align_weight: float = _at_least(0.0, 14.0, 'PathAlignCritic weight (mean distance to '
                                                    'the path)')
    path_align_power: int = _positive(1, 'PathAlignCritic power')
    path_align_threshold: float = _at_least(
        0.0, 0.5 * MPPI_SCALE, 'PathAlignCritic acts farther than this from the end (m)')
    path_align_offset: int = _at_least(0, 20, 'PathAlignCritic acts once the furthest reached '
                                              'path point is at least this index (Nav2 '
                                              'offset_from_furthest)')
    path_align_point_step: int = _positive(4, 'PathAlignCritic uses every this-many-th '
                                              'trajectory point')
    path_follow_weight: float = _at_least(0.0, 5.0, 'PathFollowCritic weight (end distance to '
                                                    'a path point ahead)')
    path_follow_power: int = _positive(1, 'PathFollowCritic power')
    path_follow_threshold: float = _at_least(
        0.0, 1.4 * MPPI_SCALE, 'PathFollowCritic acts farther than this from the end (m)')
    path_follow_offset: int = _at_least(0, 5, 'PathFollowCritic target: this many points past '
                                              'the furthest reached')
    path_angle_weight: float = _at_least(0.0, 2.0, 'PathAngleCritic weight (end heading to a '
                                                   'path point ahead)')
    path_angle_power: int = _positive(1, 'PathAngleCritic power')
    path_angle_threshold: float = _at_least(
        0.0, 0.5 * MPPI_SCALE, 'PathAngleCritic acts farther than this from the end (m)')
    path_angle_offset: int = _at_least(0, 4, 'PathAngleCritic target: this many points past '
                                             'the furthest reached')
    path_angle_max_angle: float = _at_least(0.0, 1.0, 'PathAngleCritic acts when the target is '
                                                      'more than this off the heading (rad)',
                                            math.pi)
    twirling_enabled: bool = spec_field(False, "TwirlingCritic on (commented out in Nav2's "
                                               'shipped parameters)')
    twirling_weight: float = _at_least(0.0, 10.0, 'TwirlingCritic weight (mean |yaw rate|)')
    twirling_power: int = _positive(1, 'TwirlingCritic power')

    def __post_init__(self) -> None:
        check_fields(self)
        if self.ax_min >= 0.0:
            raise ValueError(f'ax_min must be negative, got {self.ax_min}')
        if 1.0 / self.controller_frequency > self.model_dt + 1e-9:
            raise ValueError('1 / controller_frequency must not exceed model_dt (as in Nav2: '
                             f'{1.0 / self.controller_frequency:g} s > {self.model_dt:g} s)')

    @property
    def shift_control_sequence(self) -> bool:
        """Nav2 shifts the sequence between updates when the update period equals model_dt."""
        return abs(1.0 / self.controller_frequency - self.model_dt) < 1e-6


@dataclass(frozen=True)
class VelocityParams:
    """Everything the velocity-level peers need beyond :class:`ControllerConfig`."""

    rpp: PurePursuitParams = field(default_factory=PurePursuitParams)
    stanley: StanleyParams = field(default_factory=StanleyParams)
    mppi: MppiParams = field(default_factory=MppiParams)
    wheel_pi: WheelPIParams = field(default_factory=WheelPIParams)


_GROUPS: dict[str, Any] = {'rpp': PurePursuitParams, 'stanley': StanleyParams,
                           'wheel_pi': WheelPIParams, 'mppi': MppiParams}
"""The groups in the order of the parameter table (``mppi`` last, under its own heading)."""
_SECTIONS = {
    'rpp.lookahead_dist': '--- velocity-level peers (modes regulated_pure_pursuit, stanley); '
                          'see README "Baselines"',
    'mppi.batch_size': "--- MPPI (mode mppi): Nav2's nav2_mppi_controller, defaults scaled; "
                       'see README "Baselines"',
}

SPECS: tuple[ParamSpec, ...] = tuple(
    replace(spec, section=_SECTIONS.get(spec.name, ''))
    for group, cls in _GROUPS.items() for spec in field_specs(cls(), f'{group}.'))
"""``dpf_controller`` parameters of the velocity-level peers (defaults from the dataclasses)."""

VELOCITY_DEFAULTS = defaults(SPECS)
"""``{name: default}`` of :data:`SPECS`."""


def velocity_params_from_values(values: dict[str, object]) -> VelocityParams:
    """:class:`VelocityParams` from flat values (missing names take their defaults)."""
    groups: dict[str, Any] = {}
    for group, cls in _GROUPS.items():
        kwargs = {}
        for f in fields(cls):
            name = f'{group}.{f.name}'
            default = VELOCITY_DEFAULTS[name]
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
