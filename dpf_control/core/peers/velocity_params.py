"""Parameters of the velocity-level peers (Regulated Pure Pursuit, Stanley, wheel PI loop).

Plain data, no ROS. :data:`PARAMETERS` lists the ``dpf_controller`` parameters they add
(``rpp.*``, ``stanley.*``, ``wheel_pi.*``; names as in ``config/controller.yaml``) and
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
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

from dpf_control.core import validate
from dpf_control.core.param_spec import ParamSpec

RPP_SCALE = 2.0
"""Factor applied to Nav2's default lengths and speeds (see the module docstring)."""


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
class VelocityParams:
    """Everything the velocity-level peers need beyond :class:`ControllerConfig`."""

    rpp: PurePursuitParams = field(default_factory=PurePursuitParams)
    stanley: StanleyParams = field(default_factory=StanleyParams)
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

_GROUPS: dict[str, Any] = {'rpp': PurePursuitParams, 'stanley': StanleyParams,
                           'wheel_pi': WheelPIParams}
_DEFAULTS = VelocityParams()
_HIGH = {'rpp.rotate_to_heading_min_angle': math.pi, 'rpp.goal_yaw_tolerance': math.pi,
         'stanley.max_steer': math.pi / 2}
"""Upper bounds of node parameters that differ from :data:`HIGH`."""
HIGH = 1e3
"""Upper bound of the numeric node parameters (all >= 0)."""


def _spec(name: str, doc: str) -> ParamSpec:
    group, key = name.split('.')
    default = getattr(getattr(_DEFAULTS, group), key)
    if isinstance(default, bool):
        return ParamSpec(name, default, doc)
    return ParamSpec(name, default, doc, 0.0, _HIGH.get(name, HIGH))


SPECS: tuple[ParamSpec, ...] = tuple(
    replace(_spec(name, doc), section='--- velocity-level peers (modes regulated_pure_pursuit, '
                                      'stanley); see README "Baselines"') if i == 0
    else _spec(name, doc) for i, (name, doc) in enumerate(_DOCS.items()))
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
