"""Parameters of the ``dpf_simulator`` node, as plain data (no ROS): the table of specs.

:data:`SIM_SPECS` holds every simulator parameter once: name, default (the robot's and the
plant effects' from :class:`~dpf_sim.params.RobotParams`, :class:`~dpf_sim.params.PlantOptions`
and :class:`~dpf_sim.noise.NoiseOptions`), range, description and read-only flag.
``config/sim.yaml`` is written from it (``make params``, checked by a test);
:func:`dpf_control.core.nodes.sim_config.build_config` validates a set of values.
"""

from __future__ import annotations

from dataclasses import fields

from dpf_control.core.nodes.sim_diagnostics import DEFAULT_PERIOD
from dpf_control.core.param_spec import ParamSpec, defaults, table
from dpf_sim.engines import ENGINES
from dpf_sim.noise import NoiseOptions
from dpf_sim.params import ROBOT_FIELDS, PlantOptions, RobotParams

NODE_NAME = 'dpf_simulator'
MODES = ('lockstep', 'realtime')
SEED_MAX = 2**31 - 1

_ROBOT = RobotParams()
_PLANT = PlantOptions()
_NOISE = NoiseOptions()
_ROBOT_SECTION = ('LABMATE parameters, paper section 3.1 (r = 0.15 m is our choice, see '
                  'PAPER_NOTES). SI units.')
_NOISE_SECTION = ('Gaussian noise on what is published (never on the true state); std devs, '
                  '0 = off.')
_NOISE_DOC = {
    'position': 'std of published x and y (m)',
    'yaw': 'std of published yaw (rad)',
    'linear': 'std of published forward speed (m/s)',
    'angular': 'std of published yaw rate (rad/s)',
    'wheel_position': 'std of published wheel angles (rad)',
    'wheel_velocity': 'std of published wheel rates (rad/s)',
}

SIM_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('managed', False, 'wait in the lifecycle state unconfigured for a lifecycle '
              'manager (configure, activate); false: configure and activate at start',
              read_only=True),
    *(ParamSpec(f'robot.{f.name}', getattr(_ROBOT, f.name), ROBOT_FIELDS[f.name][0],
                *ROBOT_FIELDS[f.name][1:], read_only=True,
                section=_ROBOT_SECTION if i == 0 else '')
      for i, f in enumerate(fields(RobotParams))),
    ParamSpec('plant.torque_limit', 0.0, 'motor saturation |tau| <= limit (N m); 0 or .inf: '
              'none', 0.0, float('inf'), read_only=True),
    ParamSpec('plant.wheel_friction', _PLANT.wheel_friction, 'viscous wheel friction '
              '(N m s/rad)', 0.0, 1e3, read_only=True),
    ParamSpec('plant.coulomb_friction', _PLANT.coulomb_friction,
              "dry (Coulomb) wheel friction (N m per wheel): the torque -coulomb_friction * "
              "tanh(theta' / coulomb_speed) on each wheel", 0.0, 1e3, read_only=True),
    ParamSpec('plant.coulomb_speed', _PLANT.coulomb_speed, 'wheel rate (rad/s) over which the '
              'dry friction is smoothed (tanh), > 0', 0.0, 100.0, read_only=True),
    ParamSpec('plant.command_delay', _PLANT.command_delay,
              'each step integrates the torque commanded this many control periods earlier '
              '(zero torque before; cleared by ~/reset and initialpose)', 0, 100_000,
              read_only=True),
    ParamSpec('plant.payload_mass', _PLANT.payload_mass, 'payload on the platform (kg); '
              'settable while moving, from the next step on (a load put on the robot)',
              0.0, 1e4),
    ParamSpec('plant.payload_x', _PLANT.payload_x, 'payload position forward of base_link (m)',
              -100.0, 100.0),
    ParamSpec('plant.payload_y', _PLANT.payload_y, 'payload position left of base_link (m)',
              -100.0, 100.0),
    ParamSpec('plant.payload_inertia', _PLANT.payload_inertia,
              'payload inertia about its own vertical axis (kg m^2)', 0.0, 1e5),
    ParamSpec('plant.slip', _PLANT.slip, 'wheel slip: the wheels roll while their contacts '
              'carry the force needed (mu times the normal load) and slide beyond; false: '
              'exact rolling', read_only=True),
    ParamSpec('plant.mu', _PLANT.mu, 'floor friction coefficient with plant.slip (static = '
              'kinetic), > 0; settable while moving (a floor that changes)', 0.0, 100.0),
    ParamSpec('initial_pose', [0.0, 0.0, 0.0],
              'base_link pose [x, y, yaw] (m, m, rad) at start and ~/reset'),
    ParamSpec('initial_speed', 0.0, 'forward speed of P_o (m/s) at start and ~/reset',
              -100.0, 100.0),
    ParamSpec('control_period', 0.01, 'period of one step, the torque held over it (s), > 0',
              0.0, 10.0, read_only=True),
    ParamSpec('substeps', 2, 'RK4 steps per control period', 1, 10_000, read_only=True),
    ParamSpec('mode', 'lockstep', 'lockstep: a step per torque command; realtime: a timer',
              choices=MODES, read_only=True),
    ParamSpec('engine', 'native', "what is stepped: 'native', the package's plant (eq. 12, "
              "RK4), or 'mujoco', a MuJoCo contact simulation (README \"The MuJoCo engine\")",
              choices=ENGINES, read_only=True),
    ParamSpec('real_time_factor', 1.0, 'realtime mode: simulated seconds per wall second, > 0',
              0.0, 1e4),
    ParamSpec('command_timeout', 0.5, 'realtime mode: zero torque once the last command is '
              'older (simulated s), > 0', 0.0, float('inf')),
    ParamSpec('resend_period', 0.1, 'lockstep mode: re-send the waiting state every this '
              'many wall seconds, > 0', 0.0, 3600.0),
    ParamSpec('stop_time', 0.0, 'simulated time (s) at which stepping stops and the state '
              'is held; 0: never', 0.0, 1e9),
    ParamSpec('wheel_joints', ['right_wheel_joint', 'left_wheel_joint'],
              'JointState names [right, left]', read_only=True),
    ParamSpec('odom_frame', 'odom', 'frame of the odometry pose', read_only=True),
    ParamSpec('base_frame', 'base_link', 'child frame of the odometry (P_o)', read_only=True),
    ParamSpec('diagnostics_period', DEFAULT_PERIOD, 'wall seconds between two /diagnostics '
              'reports; 0 disables', 0.0, 3600.0, read_only=True),
    *(ParamSpec(f'noise.{k}', getattr(_NOISE, k), doc, 0.0, 100.0,
                section=_NOISE_SECTION if i == 0 else '')
      for i, (k, doc) in enumerate(_NOISE_DOC.items())),
    ParamSpec('noise.seed', _NOISE.seed, 'seed of the measurement noise (a new one restarts '
              'the noise sequence)', 0, SEED_MAX),
)
"""Every ``dpf_simulator`` parameter."""

YAML_HEADER = (
    'Parameters of the dpf_simulator node (dpf_control/ros/simulator_node.py). These are the '
    'node\'s defaults.',
    'Written from dpf_control/core/nodes/sim_params.py by `make params`: edit the table there.',
    'Nested keys are dotted parameter names: robot.b, plant.torque_limit, noise.seed, ...',
    'Write floats with a decimal point (0.0, not 0): the parameter types are fixed.',
    '"read-only" parameters are fixed at start; the others can be changed at run time',
    '(set_parameters); values out of range or invalid are refused with a reason.',
)

SPEC_TABLE = table(SIM_SPECS)
SIM_DEFAULTS = defaults(SIM_SPECS)
"""``{name: default}`` of :data:`SIM_SPECS`."""
