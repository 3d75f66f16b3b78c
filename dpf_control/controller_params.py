"""Parameters of the ``dpf_controller`` node, as plain data (no ROS): names, defaults, docs.

``config/controller.yaml`` holds the same defaults; :func:`config_from_values` turns a flat
``{name: value}`` mapping (node parameters or a scenario's ``controller`` section) into a
validated :class:`~dpf_control.controller.ControllerConfig`.
"""

from __future__ import annotations

import math
from dataclasses import fields

from dpf_control import validate
from dpf_control.controller import ControllerConfig, Gains
from dpf_control.robust import LAWS, LawConfig
from dpf_control.velocity_params import PARAMETERS as VELOCITY_PARAMETERS
from dpf_control.velocity_params import velocity_params_from_values
from dpf_sim.params import RobotParams

_DEFAULT_ROBOT = RobotParams()
_DEFAULT_LAW = LawConfig()
LAW_KEYS = tuple(f.name for f in fields(LawConfig) if f.name != 'law')
_LAW_DOC = {
    'dob_bandwidth': 'disturbance observer poles beta (1/s)',
    'k_i': "distance integral gain (1/s^3), law 'integral'",
    'k_vi': "speed integral gain (1/s^2), law 'integral'",
    'integral_limit': 'clamp of each integral term (m/s^2)',
    'integral_band': 'integrate h_1 only while |h_1| is below this (m)',
    'adapt_gain': 'adaptation gain gamma (1/s) of the normalised gradient',
    'adapt_filter': 'regressor filter lambda (1/s)',
    'bound_low': 'inertial estimates >= this x the model value',
    'bound_high': 'inertial estimates <= this x the model value',
    'max_viscous': 'upper bound of the viscous friction estimate (N m s/rad)',
    'max_coulomb': 'upper bound of the Coulomb friction estimate (N m)',
    'coulomb_speed': 'wheel rate (rad/s) of the tanh smoothing of the Coulomb regressor',
}
ROBOT_KEYS = ('b', 'd', 'a', 'm_c', 'm_w', 'I_c', 'I_w', 'I_m', 'r')

PARAMETERS: dict[str, tuple[object, str]] = {
    'mode': ('path_following', "'path_following' (Type IV), 'trajectory_tracking' (Type I), "
             "'regulated_pure_pursuit' or 'stanley' (velocity laws behind a wheel PI loop)"),
    'k_p': (1.0, 'distance loop stiffness (1/s^2)'),
    'k_d': (2.5, 'distance loop damping (1/s)'),
    'k_v': (1.0, 'speed loop gain (1/s)'),
    'k_heading_p': (4.0, 'heading loop stiffness of the align regime (1/s^2)'),
    'k_heading_d': (4.0, 'heading loop damping of the align regime (1/s)'),
    'k_stop': (1.0, 'end-of-path stop stiffness (1/s^2)'),
    'L': (0.0, 'P_l ahead of P_c on the X axis (m); L = -d is singular'),
    **{f'model.{k}': (getattr(_DEFAULT_ROBOT, k), f'model robot parameter {k} (SI)')
       for k in ROBOT_KEYS},
    'model.m_c_factor': (1.0, 'factor applied to the model m_c (modelling-error study)'),
    'model.m_w_factor': (1.0, 'factor applied to the model m_w'),
    'law': (_DEFAULT_LAW.law, f'control law, one of {", ".join(LAWS)}; paper = the exact law '
                              'of the paper (README "Robust and adaptive laws")'),
    **{f'law.{k}': (getattr(_DEFAULT_LAW, k), _LAW_DOC[k]) for k in LAW_KEYS},
    'desired_speed': (1.0, 'forward speed used until /desired_speed arrives (m/s)'),
    'max_speed': (6.0, '|desired speed| is clamped to this (m/s)'),
    'torque_limit': (200.0, 'per-wheel torque limit (N m); both are scaled together'),
    'fit_tolerance': (0.01, 'max deviation when fitting a dense path into lines/arcs (m)'),
    'stop_at_end': (True, 'decelerate to rest at the last point of the path'),
    'follow_enter_angle_deg': (70.0, 'enter Type IV when the heading error is below this'),
    'follow_exit_angle_deg': (80.0, 'leave Type IV (align) when the heading error exceeds this'),
    'approach_angle_deg': (45.0, 'largest approach angle to the path'),
    'approach_distance': (1.0, 'distance scale of the approach angle (m)'),
    'speed_plan': (True, 'limit the speed along the path to what torque_limit can deliver'),
    'speed_plan_margin': (0.7, 'fraction of torque_limit the planned motion may use'),
    'speed_plan_resolution': (0.05, 'grid spacing of the speed plan along the path (m)'),
    'relocate_distance': (1.0, 'a jump of base_link by more than this between two odometry '
                               'messages re-acquires the path where the robot is (m)'),
    'frame_id': ('odom', 'the frame paths must be given in'),
    'state_decimation': (10, 'publish ~/state every N control steps'),
    **VELOCITY_PARAMETERS,
}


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
