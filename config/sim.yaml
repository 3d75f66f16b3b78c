# Parameters of the dpf_simulator node (dpf_control/ros/simulator_node.py). These are the node's defaults.
# Written from dpf_control/core/nodes/sim_params.py by `make params`: edit the table there.
# Nested keys are dotted parameter names: robot.b, plant.torque_limit, noise.seed, ...
# Write floats with a decimal point (0.0, not 0): the parameter types are fixed.
# "read-only" parameters are fixed at start; the others can be changed at run time
# (set_parameters); values out of range or invalid are refused with a reason.
/**/dpf_simulator:
  ros__parameters:
    # wait in the lifecycle state unconfigured for a lifecycle manager (configure, activate);
    # false: configure and activate at start; read-only
    managed: false
    # LABMATE parameters, paper section 3.1 (r = 0.15 m is our choice, see PAPER_NOTES). SI
    # units.
    robot:
      # half the track: driving wheel to the axis of symmetry (m); [0, 10]; read-only
      b: 0.75
      # distance from P_o (base_link) forward to the centre of mass P_c (m); [-10, 10];
      # read-only
      d: 0.3
      # length of the platform (m), not used by the dynamics; [0, 100]; read-only
      a: 2.0
      # platform mass without wheels and rotors (kg); [0, 10000]; read-only
      m_c: 30.0
      # mass of one wheel with its motor rotor (kg); [0, 1000]; read-only
      m_w: 1.0
      # platform inertia about the vertical through P_c (kg m^2); [0, 100000]; read-only
      I_c: 15.625
      # wheel + rotor inertia about the wheel axis (kg m^2); [0, 1000]; read-only
      I_w: 0.005
      # wheel + rotor inertia about a wheel diameter (kg m^2); [0, 1000]; read-only
      I_m: 0.0025
      # wheel radius (m); [0, 10]; read-only
      r: 0.15
    plant:
      # motor saturation |tau| <= limit (N m); 0 or .inf: none; [0, .inf]; read-only
      torque_limit: 0.0
      # viscous wheel friction (N m s/rad); [0, 1000]; read-only
      wheel_friction: 0.0
      # dry (Coulomb) wheel friction (N m per wheel): the torque -coulomb_friction *
      # tanh(theta' / coulomb_speed) on each wheel; [0, 1000]; read-only
      coulomb_friction: 0.0
      # wheel rate (rad/s) over which the dry friction is smoothed (tanh), > 0; [0, 100];
      # read-only
      coulomb_speed: 0.05
      # each step integrates the torque commanded this many control periods earlier (zero
      # torque before; cleared by ~/reset and initialpose); [0, 100000]; read-only
      command_delay: 0
      # payload on the platform (kg); settable while moving, from the next step on (a load
      # put on the robot); [0, 10000]
      payload_mass: 0.0
      # payload position forward of base_link (m); [-100, 100]
      payload_x: 0.0
      # payload position left of base_link (m); [-100, 100]
      payload_y: 0.0
      # payload inertia about its own vertical axis (kg m^2); [0, 100000]
      payload_inertia: 0.0
      # wheel slip: the wheels roll while their contacts carry the force needed (mu times
      # the normal load) and slide beyond; false: exact rolling; read-only
      slip: false
      # floor friction coefficient with plant.slip (static = kinetic), > 0; settable while
      # moving (a floor that changes); [0, 100]
      mu: 1.0
    # base_link pose [x, y, yaw] (m, m, rad) at start and ~/reset
    initial_pose: [0.0, 0.0, 0.0]
    # forward speed of P_o (m/s) at start and ~/reset; [-100, 100]
    initial_speed: 0.0
    # period of one step, the torque held over it (s), > 0; [0, 10]; read-only
    control_period: 0.01
    # RK4 steps per control period; [1, 10000]; read-only
    substeps: 2
    # lockstep: a step per torque command; realtime: a timer; one of lockstep, realtime;
    # read-only
    mode: 'lockstep'
    # what is stepped: 'native', the package's plant (eq. 12, RK4), or 'mujoco', a MuJoCo
    # contact simulation (README "The MuJoCo engine"); one of native, mujoco; read-only
    engine: 'native'
    # realtime mode: simulated seconds per wall second, > 0; [0, 10000]
    real_time_factor: 1.0
    # realtime mode: zero torque once the last command is older (simulated s), > 0; [0, .inf]
    command_timeout: 0.5
    # lockstep mode: re-send the waiting state every this many wall seconds, > 0; [0, 3600]
    resend_period: 0.1
    # simulated time (s) at which stepping stops and the state is held; 0: never; [0, 1e+09]
    stop_time: 0.0
    # JointState names [right, left]; read-only
    wheel_joints: ['right_wheel_joint', 'left_wheel_joint']
    # frame of the odometry pose; read-only
    odom_frame: 'odom'
    # child frame of the odometry (P_o); read-only
    base_frame: 'base_link'
    # wall seconds between two /diagnostics reports; 0 disables; [0, 3600]; read-only
    diagnostics_period: 1.0
    # Gaussian noise on what is published (never on the true state); std devs, 0 = off.
    noise:
      # std of published x and y (m); [0, 100]
      position: 0.0
      # std of published yaw (rad); [0, 100]
      yaw: 0.0
      # std of published forward speed (m/s); [0, 100]
      linear: 0.0
      # std of published yaw rate (rad/s); [0, 100]
      angular: 0.0
      # std of published wheel angles (rad); [0, 100]
      wheel_position: 0.0
      # std of published wheel rates (rad/s); [0, 100]
      wheel_velocity: 0.0
      # seed of the measurement noise (a new one restarts the noise sequence); [0,
      # 2.14748e+09]
      seed: 0
