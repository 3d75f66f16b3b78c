# Parameters of the dpf_simulator node (dpf_sim/node.py). These are the node's defaults.
# Nested keys are dotted parameter names: robot.b, plant.torque_limit, noise.seed, ...
# Write floats with a decimal point (0.0, not 0): the parameter types are fixed.
# "read-only" parameters are fixed at start; the others can be changed at run time
# (set_parameters), and invalid values are refused with a reason.
/dpf_simulator:
  ros__parameters:
    # LABMATE parameters, paper section 3.1 (r = 0.15 m is our choice, see PAPER_NOTES).
    # SI units. Read-only.
    robot:
      b: 0.75        # half the track: driving wheel to the axis of symmetry (m)
      d: 0.30        # P_o (base_link, mid wheel axis) forward to the centre of mass P_c (m)
      a: 2.00        # platform length (m), not used by the dynamics
      m_c: 30.0      # platform mass without wheels and rotors (kg)
      m_w: 1.0       # one wheel with its motor rotor (kg)
      I_c: 15.625    # platform inertia about the vertical through P_c (kg m^2)
      I_w: 0.005     # wheel + rotor inertia about the wheel axis (kg m^2)
      I_m: 0.0025    # wheel + rotor inertia about a wheel diameter (kg m^2)
      r: 0.15        # wheel radius (m)
    plant:
      torque_limit: 0.0    # motor saturation |tau| <= limit (N m); 0.0 (or .inf) = no limit
      wheel_friction: 0.0  # viscous wheel friction (N m s/rad), >= 0
      # dry (Coulomb) wheel friction (N m per wheel), >= 0: the torque
      # -coulomb_friction * tanh(theta' / coulomb_speed) on each wheel. Read-only.
      coulomb_friction: 0.0
      coulomb_speed: 0.05  # rad/s over which the sign of the wheel rate is smoothed, > 0
      # each step integrates the torque commanded this many control periods earlier (zero
      # torque before; cleared by ~/reset and initialpose). Integer >= 0. Read-only.
      command_delay: 0
      # a payload on the platform: mass (kg) at (payload_x, payload_y) in the frame of
      # base_link (x forward, y left, m) with its own inertia (kg m^2). Settable while moving
      # (set_parameters), from the next step on: a load put on the robot.
      payload_mass: 0.0
      payload_x: 0.0
      payload_y: 0.0
      payload_inertia: 0.0
    initial_pose: [0.0, 0.0, 0.0]  # base_link [x, y, yaw] (m, m, rad) at start and ~/reset
    initial_speed: 0.0             # forward speed of P_o (m/s) at start and ~/reset
    control_period: 0.01   # s; the torque is held over one period (read-only)
    substeps: 2            # RK4 steps per control period (read-only)
    mode: lockstep         # lockstep: a step per torque command; realtime: timer (read-only)
    real_time_factor: 1.0  # realtime: simulated s per wall s
    command_timeout: 0.5   # realtime: zero torque once the last command is older (simulated s)
    resend_period: 0.1     # lockstep: re-send the waiting state every this many wall s
    stop_time: 0.0         # simulated s at which stepping stops (state held); 0: never
    diagnostics_period: 1.0  # wall s between two /diagnostics reports; 0: none
    wheel_joints: [right_wheel_joint, left_wheel_joint]  # JointState names (read-only)
    odom_frame: odom       # read-only
    base_frame: base_link  # read-only
    # Gaussian noise on what is published (never on the true state); std devs, 0 = off.
    noise:
      position: 0.0        # x and y (m)
      yaw: 0.0             # rad
      linear: 0.0          # forward speed (m/s)
      angular: 0.0         # yaw rate (rad/s)
      wheel_position: 0.0  # wheel angles (rad)
      wheel_velocity: 0.0  # wheel rates (rad/s)
      seed: 0
