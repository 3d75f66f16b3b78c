"""Parameters of the ``dpf_controller`` node, as plain data (no ROS): the table of specs.

:data:`SPECS` holds every controller parameter once: name, default (taken from the core's
dataclasses, :class:`~dpf_control.core.law.controller.ControllerConfig`, :class:`Gains`,
:class:`~dpf_control.core.law.robust.LawConfig`, :class:`~dpf_sim.params.RobotParams` and the
velocity peers'), range, description. :data:`NODE_SPECS` adds the node's own (``managed``);
``config/controller.yaml`` is written from it (``make params``, checked by a test).
:func:`config_from_values` turns a flat ``{name: value}`` mapping (node parameters or a
scenario's ``controller`` section) into a validated
:class:`~dpf_control.core.law.controller.ControllerConfig`.
"""

from __future__ import annotations

import math
from dataclasses import fields

from dpf_control.core import validate
from dpf_control.core.law.controller import MODES, VELOCITY_MODES, ControllerConfig, Gains
from dpf_control.core.law.robust import LAWS, LawConfig
from dpf_control.core.nodes import diagnostics, speed_policy
from dpf_control.core.param_spec import ParamSpec, defaults, table
from dpf_control.core.peers.velocity_params import SPECS as VELOCITY_SPECS
from dpf_control.core.peers.velocity_params import velocity_params_from_values
from dpf_sim.params import ROBOT_FIELDS, RobotParams

NODE_NAME = 'dpf_controller'
_DEFAULT_ROBOT = RobotParams()
_DEFAULT_LAW = LawConfig()
_CONFIG = ControllerConfig()
_GAINS = Gains()
LAW_KEYS = tuple(f.name for f in fields(LawConfig) if f.name != 'law')
_LAW_DOC = {
    'dob_bandwidth': ('disturbance observer poles beta (1/s)', 1e4),
    'k_i': ("distance integral gain (1/s^3), law 'integral'", 1e4),
    'k_vi': ("speed integral gain (1/s^2), law 'integral'", 1e4),
    'integral_limit': ('clamp of each integral term (m/s^2)', 1e3),
    'integral_band': ('integrate h_1 only while |h_1| is below this (m)', 100.0),
    'adapt_gain': ('adaptation gain gamma (1/s) of the normalised gradient', 1e4),
    'adapt_filter': ('regressor filter lambda (1/s)', 1e4),
    'bound_low': ('inertial estimates >= this x the model value, <= 1', 1.0),
    'bound_high': ('inertial estimates <= this x the model value, >= 1', 1e3),
    'max_viscous': ('upper bound of the viscous friction estimate (N m s/rad)', 1e3),
    'max_coulomb': ('upper bound of the Coulomb friction estimate (N m)', 1e3),
    'coulomb_speed': ('wheel rate (rad/s) of the tanh smoothing of the Coulomb regressor',
                      100.0),
}
_GAIN_DOC = {
    'k_p': 'distance loop stiffness (1/s^2), > 0',
    'k_d': 'distance loop damping (1/s), > 0',
    'k_v': 'speed loop gain (1/s), > 0',
    'k_heading_p': 'heading loop stiffness of the align regime (1/s^2), > 0',
    'k_heading_d': 'heading loop damping of the align regime (1/s), > 0',
    'k_stop': 'end-of-path stop stiffness (1/s^2), > 0',
}
GAIN_MAX = 1e4
ROBOT_KEYS = ('b', 'd', 'a', 'm_c', 'm_w', 'I_c', 'I_w', 'I_m', 'r')


def _degrees(radians: float) -> float:
    return round(math.degrees(radians), 9)


SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('mode', _CONFIG.mode, 'path following (Type IV), trajectory tracking (Type I), '
              'or a velocity law (regulated pure pursuit, Stanley, MPPI) behind a wheel PI loop',
              choices=MODES + VELOCITY_MODES),
    *(ParamSpec(k, getattr(_GAINS, k), doc, 0.0, GAIN_MAX) for k, doc in _GAIN_DOC.items()),
    ParamSpec('L', _CONFIG.L, 'P_l ahead of P_c on the X axis (m); L = -d is singular; '
              'L > -d drives forwards, L < -d backwards', -10.0, 10.0),
    *(ParamSpec(f'model.{k}', getattr(_DEFAULT_ROBOT, k), f'model: {ROBOT_FIELDS[k][0]}',
                *ROBOT_FIELDS[k][1:]) for k in ROBOT_KEYS),
    ParamSpec('model.m_c_factor', 1.0,
              'factor applied to the model m_c (modelling-error study), > 0', 0.0, 100.0),
    ParamSpec('model.m_w_factor', 1.0, 'factor applied to the model m_w, > 0', 0.0, 100.0),
    ParamSpec('law', _DEFAULT_LAW.law, "the control law; 'paper' is the paper's exact law",
              choices=LAWS,
              section='--- control law (README "Robust and adaptive laws"); '
                      "'paper' reproduces the paper"),
    *(ParamSpec(f'law.{k}', getattr(_DEFAULT_LAW, k), f'{doc}, > 0',
                1.0 if k == 'bound_high' else 0.0, high) for k, (doc, high) in _LAW_DOC.items()),
    ParamSpec('desired_speed', 1.0, 'speed used until /desired_speed arrives (m/s); its sign '
              'must match the direction set by L', -100.0, 100.0,
              section='--- speed, limits, paths'),
    ParamSpec('max_speed', _CONFIG.max_speed, '|desired speed| is clamped to this (m/s), > 0',
              0.0, 100.0),
    ParamSpec('torque_limit', _CONFIG.torque_limit,
              'per-wheel torque limit (N m), > 0; both are scaled together', 0.0, 1e6),
    ParamSpec('fit_tolerance', 0.01,
              'max deviation when fitting a dense path into lines/arcs (m), > 0', 0.0, 10.0),
    ParamSpec('stop_at_end', _CONFIG.stop_at_end, 'decelerate to rest at the last point of '
              'the path'),
    ParamSpec('follow_enter_angle_deg', _degrees(_CONFIG.follow_enter_angle),
              'enter Type IV when the heading error is below this (deg)', 0.0, 90.0),
    ParamSpec('follow_exit_angle_deg', _degrees(_CONFIG.follow_exit_angle),
              'leave Type IV (align) when the heading error exceeds this (deg); '
              'approach < enter < exit < 90', 0.0, 90.0),
    ParamSpec('approach_angle_deg', _degrees(_CONFIG.approach_angle),
              'largest approach angle to the path (deg)', 0.0, 90.0),
    ParamSpec('approach_distance', _CONFIG.approach_distance,
              'distance scale of the approach angle (m), > 0', 0.0, 1e3),
    ParamSpec('speed_plan', _CONFIG.speed_plan,
              'limit the speed along the path to what torque_limit can deliver'),
    ParamSpec('speed_plan_margin', _CONFIG.speed_plan_margin,
              'fraction of torque_limit the planned motion may use, in (0, 1]', 0.0, 1.0),
    ParamSpec('speed_plan_resolution', _CONFIG.speed_plan_resolution,
              'grid spacing of the speed plan along the path (m), > 0', 0.0, 10.0),
    ParamSpec('relocate_distance', _CONFIG.relocate_distance,
              'a jump of base_link by more than this between two odometry messages '
              're-acquires the path where the robot is (m), > 0', 0.0, 1e6),
    ParamSpec('frame_id', 'odom', 'the frame paths must be given in'),
    ParamSpec('state_decimation', 10, 'publish ~/state every N control steps', 1, 1_000_000),
    *VELOCITY_SPECS,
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

PARAMETERS: dict[str, tuple[object, str]] = {
    s.name: (s.default, s.description) for s in SPECS}
"""``{name: (default, description)}`` of :data:`SPECS`."""
DEFAULTS = defaults(SPECS)
SPEC_TABLE = table(NODE_SPECS)


def config_from_values(values: dict[str, object]) -> ControllerConfig:
    """Build (and so validate) a ``ControllerConfig`` from flat parameter values."""
    robot = RobotParams(**{k: float(values[f'model.{k}']) for k in ROBOT_KEYS})  # type: ignore
    model = robot.with_mass_factors(float(values['model.m_c_factor']),  # type: ignore[arg-type]
                                    float(values['model.m_w_factor']))  # type: ignore[arg-type]
    gains = Gains(**{k: float(values[k]) for k in  # type: ignore[arg-type]
                     ('k_p', 'k_d', 'k_v', 'k_heading_p', 'k_heading_d', 'k_stop')})
    validate.number(values['fit_tolerance'], 'fit_tolerance', positive=True)
    if int(values['state_decimation']) < 1:  # type: ignore[call-overload]
        raise ValueError('state_decimation must be >= 1')
    validate.number(values['desired_speed'], 'desired_speed')
    law = LawConfig(law=str(values['law']),
                    **{k: float(values[f'law.{k}']) for k in LAW_KEYS})  # type: ignore[arg-type]
    return ControllerConfig(
        law=law,
        mode=str(values['mode']),
        gains=gains,
        L=float(values['L']),  # type: ignore[arg-type]
        model=model,
        torque_limit=float(values['torque_limit']),  # type: ignore[arg-type]
        max_speed=float(values['max_speed']),  # type: ignore[arg-type]
        stop_at_end=bool(values['stop_at_end']),
        follow_enter_angle=math.radians(float(values['follow_enter_angle_deg'])),  # type: ignore
        follow_exit_angle=math.radians(float(values['follow_exit_angle_deg'])),  # type: ignore
        approach_angle=math.radians(float(values['approach_angle_deg'])),  # type: ignore
        approach_distance=float(values['approach_distance']),  # type: ignore[arg-type]
        speed_plan=bool(values['speed_plan']),
        speed_plan_margin=float(values['speed_plan_margin']),  # type: ignore[arg-type]
        speed_plan_resolution=float(values['speed_plan_resolution']),  # type: ignore[arg-type]
        relocate_distance=float(values['relocate_distance']),  # type: ignore[arg-type]
        velocity=velocity_params_from_values(values),
    )


def changed_config(values: dict[str, object], changes: dict[str, object]
                   ) -> tuple[dict[str, object], ControllerConfig]:
    """The values with ``changes`` (names not in :data:`SPECS` left out) and their
    configuration; ``ValueError`` (or ``TypeError``) if it is invalid, or if a new
    ``desired_speed`` has the wrong sign for ``L`` (:func:`speed_policy.wrong_sign`)."""
    new = dict(values)
    new.update({k: v for k, v in changes.items() if k in values})
    config = config_from_values(new)
    if 'desired_speed' in changes:
        reason = speed_policy.wrong_sign(float(new['desired_speed']), config)  # type: ignore
        if reason:
            raise ValueError(reason)
    return new, config
