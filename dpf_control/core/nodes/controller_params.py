"""Parameters of the ``dpf_controller`` node, as plain data (no ROS): the table of specs.

:data:`SPECS` holds every controller parameter once: name, default, range, description. Those
that are fields of the core's dataclasses
(:class:`~dpf_control.core.law.controller.ControllerConfig`, :class:`Gains`,
:class:`~dpf_control.core.law.robust.LawConfig`, the velocity peers') are made from the fields
(:func:`~dpf_control.core.param_spec.field_specs`), which check the same ranges; the robot's
come from :data:`dpf_sim.params.ROBOT_FIELDS`. :data:`NODE_SPECS` adds the node's own
(``managed``); ``config/controller.yaml`` is written from it (``make params``, checked by a
test).
:func:`config_from_values` turns a flat ``{name: value}`` mapping (node parameters or a
scenario's ``controller`` section) into a validated
:class:`~dpf_control.core.law.controller.ControllerConfig`.
"""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any

from dpf_control.core.law.controller import MODES, VELOCITY_MODES, ControllerConfig, Gains
from dpf_control.core.law.gains import GAIN_MODES, GainSettings, auto_gains
from dpf_control.core.law.robust import LAWS, LawConfig
from dpf_control.core.law.traction import TractionConfig
from dpf_control.core.nodes import diagnostics, speed_policy
from dpf_control.core.param_spec import ParamSpec, check_number, defaults, field_specs, table
from dpf_control.core.peers.velocity_params import SPECS as VELOCITY_SPECS
from dpf_control.core.peers.velocity_params import velocity_params_from_values
from dpf_sim.params import ROBOT_FIELDS, RobotParams

NODE_NAME = 'dpf_controller'
_DEFAULT_ROBOT = RobotParams()
_CONFIG = ControllerConfig()
LAW_KEYS = tuple(f.name for f in fields(LawConfig) if f.name != 'law')
GAIN_KEYS = tuple(f.name for f in fields(Gains))
TRACTION_KEYS = tuple(f.name for f in fields(TractionConfig))
GAIN_SETTING_KEYS = tuple(f.name for f in fields(GainSettings))
ROBOT_KEYS = ('b', 'd', 'a', 'm_c', 'm_w', 'I_c', 'I_w', 'I_m', 'r')
_FIELDS = {spec.name: spec for spec in field_specs(_CONFIG)}
"""The parameters that are fields of :class:`ControllerConfig` (ranges and descriptions there)."""


def _degrees(radians: float) -> float:
    return round(math.degrees(radians), 9)


SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('mode', _CONFIG.mode, 'path following (Type IV), trajectory tracking (Type I), '
              'or a velocity law (regulated pure pursuit, Stanley, MPPI) behind a wheel PI loop',
              choices=MODES + VELOCITY_MODES),
    *field_specs(_CONFIG.gains),
    _FIELDS['L'],
    *(ParamSpec(f'model.{k}', getattr(_DEFAULT_ROBOT, k), f'model: {ROBOT_FIELDS[k][0]}',
                *ROBOT_FIELDS[k][1:]) for k in ROBOT_KEYS),
    ParamSpec('model.m_c_factor', 1.0,
              'factor applied to the model m_c (modelling-error study)', 0.0, 100.0,
              open_low=True),
    ParamSpec('model.m_w_factor', 1.0, 'factor applied to the model m_w', 0.0, 100.0,
              open_low=True),
    ParamSpec('law', _CONFIG.law.law, "the control law; 'paper' is the paper's exact law",
              choices=LAWS,
              section='--- control law (README "Robust and adaptive laws"); '
                      "'paper' reproduces the paper"),
    *field_specs(_CONFIG.law, 'law.'),
    ParamSpec('desired_speed', 1.0, 'speed used until /desired_speed arrives (m/s); its sign '
              'must match the direction set by L', -100.0, 100.0,
              section='--- speed, limits, paths'),
    _FIELDS['max_speed'],
    _FIELDS['torque_limit'],
    ParamSpec('fit_tolerance', 0.01,
              'max deviation when fitting a dense path into lines/arcs (m)', 0.0, 10.0,
              open_low=True),
    _FIELDS['stop_at_end'],
    ParamSpec('follow_enter_angle_deg', _degrees(_CONFIG.follow_enter_angle),
              'enter Type IV when the heading error is below this (deg)', 0.0, 90.0),
    ParamSpec('follow_exit_angle_deg', _degrees(_CONFIG.follow_exit_angle),
              'leave Type IV (align) when the heading error exceeds this (deg); '
              'approach < enter < exit < 90', 0.0, 90.0),
    ParamSpec('approach_angle_deg', _degrees(_CONFIG.approach_angle),
              'largest approach angle to the path (deg)', 0.0, 90.0),
    _FIELDS['approach_distance'],
    _FIELDS['speed_plan'],
    _FIELDS['speed_plan_margin'],
    _FIELDS['speed_plan_resolution'],
    _FIELDS['relocate_distance'],
    _FIELDS['protect'],
    *field_specs(_CONFIG.traction, 'traction.'),
    _FIELDS['runaway_distance'],
    ParamSpec('frame_id', 'odom', 'the frame paths must be given in'),
    ParamSpec('wheel_joints', ['right_wheel_joint', 'left_wheel_joint'],
              'JointState names [right, left] of the wheels (joint_states: slip detection and '
              'the applied torque, with protect)', read_only=True),
    ParamSpec('state_decimation', 10, 'publish ~/state every N control steps', 1, 1_000_000),
    *VELOCITY_SPECS,
    ParamSpec('gains', 'auto', "outer-loop gains: 'auto' derives k_p, k_d, k_v, "
              'speed_accel_max and distance_accel_max from the model, torque_limit, the '
              'traction limit, max_speed, '
              "gains.period and gains.noise_* (a value set unlike its default wins); 'paper' "
              'uses them as given (defaults: the paper\'s)', choices=GAIN_MODES,
              section='--- gains from the robot (README "Gains from the robot")'),
    *field_specs(GainSettings(), 'gains.'),
)
"""Every controller parameter (also a scenario's ``controller`` keys)."""

NODE_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('managed', False, 'wait in the lifecycle state unconfigured for a lifecycle '
              'manager (configure, activate); false: configure and activate at start',
              read_only=True, section='--- node'),
    *SPECS,
    *diagnostics.SPECS,
)
"""The ``dpf_controller`` node's parameters: :data:`SPECS` and the node's own."""

YAML_HEADER = (
    'Parameters of the dpf_controller node (defaults; see README "Controller").',
    'Written from dpf_control/core/nodes/controller_params.py by `make params`: edit the '
    'table there.',
    'Load with: dpf_controller --ros-args --params-file config/controller.yaml',
)

DEFAULTS = defaults(SPECS)
"""``{name: default}`` of :data:`SPECS`."""
SPEC_TABLE = table(NODE_SPECS)
"""``{name: spec}`` of :data:`NODE_SPECS`."""
PARAMETERS: dict[str, tuple[object, str]] = {s.name: (s.default, s.description) for s in SPECS}
"""``{name: (default, description)}`` of :data:`SPECS`: the name
:mod:`dpf_control.analysis.compare` still reads (every other reader uses :data:`DEFAULTS` and
:data:`SPEC_TABLE`); to be removed once it does too."""


def config_from_values(values: dict[str, Any]) -> ControllerConfig:
    """Build (and so validate) a ``ControllerConfig`` from flat parameter values."""
    robot = RobotParams(**{k: float(values[f'model.{k}']) for k in ROBOT_KEYS})
    model = robot.with_mass_factors(float(values['model.m_c_factor']),
                                    float(values['model.m_w_factor']))
    gains = Gains(**{k: values[k] for k in GAIN_KEYS})
    for name in ('fit_tolerance', 'state_decimation', 'desired_speed'):
        spec = SPEC_TABLE[name]
        check_number(values[name], name, spec.low, spec.high, spec.open_low)
    law = LawConfig(law=str(values['law']),
                    **{k: values[f'law.{k}'] for k in LAW_KEYS})
    traction = TractionConfig(**{k: values[f'traction.{k}'] for k in TRACTION_KEYS})
    config = ControllerConfig(
        mode=str(values['mode']), gains=gains, model=model, law=law, traction=traction,
        follow_enter_angle=math.radians(float(values['follow_enter_angle_deg'])),
        follow_exit_angle=math.radians(float(values['follow_exit_angle_deg'])),
        approach_angle=math.radians(float(values['approach_angle_deg'])),
        velocity=velocity_params_from_values(values),
        **{name: values[name] for name in _FIELDS})
    settings = GainSettings(**{k: values[f'gains.{k}'] for k in GAIN_SETTING_KEYS})
    if values['gains'] not in GAIN_MODES:
        raise ValueError(f"gains must be one of {GAIN_MODES}, got {values['gains']!r}")
    if values['gains'] == 'auto':
        # recomputed whenever the values change (a node's parameter change builds anew)
        auto = auto_gains(gains, _CONFIG.gains, model, config.lead, config.torque_limit,
                          config.max_speed, settings, traction_mu=config.traction.mu)
        config = config.with_values(gains=auto)
    return config


def wheel_joint_names(value: object) -> tuple[str, str]:
    """``wheel_joints`` checked: two distinct non-empty names ``[right, left]``."""
    joints = list(value) if isinstance(value, (list, tuple)) else []
    if len(joints) != 2 or not all(isinstance(j, str) and j for j in joints) or \
            joints[0] == joints[1]:
        raise ValueError('parameter wheel_joints must be two distinct non-empty names '
                         f'[right, left], got {value!r}')
    return joints[0], joints[1]


def changed_config(values: dict[str, Any], changes: dict[str, Any]
                   ) -> tuple[dict[str, Any], ControllerConfig]:
    """The values with ``changes`` (names not in :data:`SPECS` left out) and their
    configuration; ``ValueError`` (or ``TypeError``) if it is invalid, or if a new
    ``desired_speed`` has the wrong sign for ``L`` (:func:`speed_policy.wrong_sign`)."""
    new = dict(values)
    new.update({k: v for k, v in changes.items() if k in values})
    config = config_from_values(new)
    if 'desired_speed' in changes:
        reason = speed_policy.wrong_sign(float(new['desired_speed']), config)
        if reason:
            raise ValueError(reason)
    return new, config
