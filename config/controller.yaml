# Parameters of the dpf_controller node (defaults; see README "Controller").
# Written from dpf_control/core/nodes/controller_params.py by `make params`: edit the table there.
# Load with: dpf_controller --ros-args --params-file config/controller.yaml
/**/dpf_controller:
  ros__parameters:
    # --- node
    # wait in the lifecycle state unconfigured for a lifecycle manager (configure, activate);
    # false: configure and activate at start; read-only
    managed: false
    # path following (Type IV), trajectory tracking (Type I), or a velocity law (regulated
    # pure pursuit, Stanley, MPPI) behind a wheel PI loop; one of path_following,
    # trajectory_tracking, regulated_pure_pursuit, stanley, mppi
    mode: 'path_following'
    # distance loop stiffness (1/s^2); (0, 10000]
    k_p: 1.0
    # distance loop damping (1/s); (0, 10000]
    k_d: 2.5
    # speed loop gain (1/s); (0, 10000]
    k_v: 1.0
    # heading loop stiffness of the align regime (1/s^2); (0, 10000]
    k_heading_p: 4.0
    # heading loop damping of the align regime (1/s); (0, 10000]
    k_heading_d: 4.0
    # end-of-path stop stiffness (1/s^2); (0, 10000]
    k_stop: 1.0
    # largest acceleration the speed loop asks for, k_v (v_ref - v) bounded (m/s^2; .inf:
    # none, the paper's); (0, .inf]
    speed_accel_max: .inf
    # largest k_p |h_1| of the distance loop: beyond it k_p and k_d are scheduled down (the
    # damping ratio kept) (m/s^2; .inf: none, the paper's); (0, .inf]
    distance_accel_max: .inf
    # P_l ahead of P_c on the X axis (m); L = -d is singular; L > -d drives forwards, L < -d
    # backwards; [-10, 10]
    L: 0.0
    # model: half the track: driving wheel to the axis of symmetry (m); [0, 10]
    model.b: 0.75
    # model: distance from P_o (base_link) forward to the centre of mass P_c (m); [-10, 10]
    model.d: 0.3
    # model: length of the platform (m), not used by the dynamics; [0, 100]
    model.a: 2.0
    # model: platform mass without wheels and rotors (kg); [0, 10000]
    model.m_c: 30.0
    # model: mass of one wheel with its motor rotor (kg); [0, 1000]
    model.m_w: 1.0
    # model: platform inertia about the vertical through P_c (kg m^2); [0, 100000]
    model.I_c: 15.625
    # model: wheel + rotor inertia about the wheel axis (kg m^2); [0, 1000]
    model.I_w: 0.005
    # model: wheel + rotor inertia about a wheel diameter (kg m^2); [0, 1000]
    model.I_m: 0.0025
    # model: wheel radius (m); [0, 10]
    model.r: 0.15
    # factor applied to the model m_c (modelling-error study); (0, 100]
    model.m_c_factor: 1.0
    # factor applied to the model m_w; (0, 100]
    model.m_w_factor: 1.0
    # --- control law (README "Robust and adaptive laws"); 'paper' reproduces the paper
    # the control law; 'paper' is the paper's exact law; one of paper, integral, dob,
    # adaptive, adaptive_dob
    law: 'adaptive_dob'
    # disturbance observer poles beta (1/s); (0, 10000]
    law.dob_bandwidth: 12.0
    # distance integral gain (1/s^3), law 'integral'; (0, 10000]
    law.k_i: 0.2
    # speed integral gain (1/s^2), law 'integral'; (0, 10000]
    law.k_vi: 1.0
    # clamp of each integral term (m/s^2); (0, 1000]
    law.integral_limit: 3.0
    # integrate h_1 only while |h_1| is below this (m); (0, 100]
    law.integral_band: 0.05
    # adaptation gain gamma (1/s) of the normalised gradient; (0, 10000]
    law.adapt_gain: 40.0
    # regressor filter lambda (1/s); (0, 10000]
    law.adapt_filter: 5.0
    # inertial estimates >= this x the model value; (0, 1]
    law.bound_low: 0.25
    # inertial estimates <= this x the model value; [1, 1000]
    law.bound_high: 4.0
    # upper bound of the viscous friction estimate (N m s/rad); (0, 1000]
    law.max_viscous: 2.0
    # upper bound of the Coulomb friction estimate (N m); (0, 1000]
    law.max_coulomb: 4.0
    # wheel rate (rad/s) of the tanh smoothing of the Coulomb regressor; (0, 100]
    law.coulomb_speed: 0.05
    # with joint states: time constant (s) of the leak of the estimates, observers and
    # integrals back to the model while they are held; (0, 1000000]
    law.leak_time: 2.0
    # with joint states: the observers and estimates hold while an applied torque differs
    # from the one commanded by more than this (N m) plus law.effort_fraction of it; [0,
    # 10000]
    law.effort_tolerance: 0.5
    # relative part of the applied-torque tolerance; [0, 10]
    law.effort_fraction: 0.1
    # with joint states: a step more than this after the last (s) restarts the law from the
    # model; (0, 1000000]
    law.max_gap: 0.25
    # --- speed, limits, paths
    # speed used until /desired_speed arrives (m/s); its sign must match the direction set by
    # L; [-100, 100]
    desired_speed: 1.0
    # |desired speed| is clamped to this (m/s); (0, 100]
    max_speed: 6.0
    # per-wheel torque limit (N m; .inf: none); both are scaled together; (0, .inf]
    torque_limit: 200.0
    # max deviation when fitting a dense path into lines/arcs (m); (0, 10]
    fit_tolerance: 0.01
    # decelerate to rest at the last point of the path
    stop_at_end: true
    # enter Type IV when the heading error is below this (deg); [0, 90]
    follow_enter_angle_deg: 70.0
    # leave Type IV (align) when the heading error exceeds this (deg); approach < enter <
    # exit < 90; [0, 90]
    follow_exit_angle_deg: 80.0
    # largest approach angle to the path (deg); [0, 90]
    approach_angle_deg: 45.0
    # distance scale of the approach angle (m); (0, 1000]
    approach_distance: 1.0
    # limit the speed along the path to what torque_limit can deliver
    speed_plan: true
    # fraction of torque_limit the planned motion may use; (0, 1]
    speed_plan_margin: 0.7
    # grid spacing of the speed plan along the path (m); (0, 10]
    speed_plan_resolution: 0.05
    # a jump of base_link by more than this between two odometry messages re-acquires the
    # path where the robot is (m); (0, 1000000]
    relocate_distance: 1.0
    # with joint states: traction control, slip detection, anti-windup on the applied torque,
    # the motion envelope and the odometry checks (false: the law as without joint states)
    protect: true
    # friction coefficient of the floor the robot is expected on: each wheel's torque at most
    # mu N_i r as well as torque_limit, the axle's lateral force at most mu N_axle (speed
    # plan and step); (0, 10]
    traction.mu: 1.0
    # a wheel slips while a contact slides faster than this (m/s): |v +- b w - r nu_i| or
    # |v_lat|; it grips again below half of it; [0.0001, 10]
    traction.slip_speed: 0.05
    # time constant of the learned mu back up to traction.mu while the wheels grip (s);
    # [0.001, 1000000]
    traction.recovery_time: 20.0
    # while a wheel slips the torques are at most this fraction of what the learned mu
    # carries; (0, 1]
    traction.backoff: 0.5
    # the learned mu never goes below this; [0.001, 10]
    traction.min_mu: 0.05
    # a wheel torque's magnitude rises at most this fast (N m/s; .inf: no limit, the law as
    # on a gripping floor), so that a wheel that loses its grip does so by little; (0, .inf]
    traction.torque_rate: .inf
    # with joint states: off a path it had converged to by more than this and moving away
    # (m), the robot brakes to rest and re-acquires the path; (0, 1000000]
    runaway_distance: 1.0
    # the frame paths must be given in
    frame_id: 'odom'
    # JointState names [right, left] of the wheels (joint_states: slip detection and the
    # applied torque, with protect); read-only
    wheel_joints: ['right_wheel_joint', 'left_wheel_joint']
    # publish ~/state every N control steps; [1, 1000000]
    state_decimation: 10
    # --- velocity-level peers (modes regulated_pure_pursuit, stanley); see README
    # "Baselines"
    # fixed lookahead distance when not velocity scaled (m); (0, 1000]
    rpp.lookahead_dist: 1.2
    # smallest velocity-scaled lookahead distance (m); (0, 1000]
    rpp.min_lookahead_dist: 0.6
    # largest velocity-scaled lookahead distance (m); (0, 1000]
    rpp.max_lookahead_dist: 1.8
    # lookahead distance = |v| * lookahead_time (s); (0, 1000]
    rpp.lookahead_time: 1.5
    # scale the lookahead with the speed
    rpp.use_velocity_scaled_lookahead_dist: true
    # slow down on curvature below the min radius
    rpp.use_regulated_linear_velocity_scaling: true
    # curvature regulation starts below this (m); (0, 1000]
    rpp.regulated_linear_scaling_min_radius: 1.8
    # regulated speed is not reduced below this (m/s); (0, 1000]
    rpp.regulated_linear_scaling_min_speed: 0.5
    # slow down over this distance to the end (m); (0, 1000]
    rpp.approach_velocity_scaling_dist: 1.2
    # smallest speed on the approach to the end (m/s); (0, 1000]
    rpp.min_approach_linear_velocity: 0.1
    # rotate in place when the carrot is far off the heading
    rpp.use_rotate_to_heading: true
    # rotate in place above this angle to the carrot (rad); (0, 3.14159]
    rpp.rotate_to_heading_min_angle: 0.785
    # yaw rate of the rotation in place (rad/s); (0, 1000]
    rpp.rotate_to_heading_angular_vel: 1.8
    # yaw acceleration of the rotation in place (rad/s^2); (0, 1000]
    rpp.max_angular_accel: 3.2
    # drive backwards to a carrot behind (needs no rotate to heading)
    rpp.allow_reversing: false
    # within this of the end: rotate to the end heading and stop (m); (0, 1000]
    rpp.goal_dist_tolerance: 0.03
    # end heading tolerance of the final rotation (rad); (0, 3.14159]
    rpp.goal_yaw_tolerance: 0.25
    # cross-track gain of the Stanley law (1/s); (0, 1000]
    stanley.k: 2.5
    # softening speed of the Stanley law (m/s); (0, 1000]
    stanley.k_soft: 1.0
    # largest steering angle of the front point (rad); (0, 1.5708]
    stanley.max_steer: 1.2
    # deceleration of the stop at the end of the path (m/s^2); (0, 1000]
    stanley.stop_decel: 1.0
    # speed / distance left in the last part of the stop (1/s); (0, 1000]
    stanley.stop_gain: 2.0
    # natural frequency of the wheel-velocity PI loop (rad/s); (0, 1000]
    wheel_pi.bandwidth: 10.0
    # damping ratio of the wheel-velocity PI loop; (0, 1000]
    wheel_pi.damping: 1.0
    # with joint states: a wheel torque's magnitude rises at most this fast (N m/s; .inf: no
    # limit); (0, .inf]
    wheel_pi.torque_rate: 25.0
    # --- MPPI (mode mppi): Nav2's nav2_mppi_controller, defaults scaled; see README
    # "Baselines"
    # sampled control sequences per update (Nav2 batch_size); [1, 100000]
    mppi.batch_size: 2000
    # steps of each sampled sequence (Nav2 time_steps); [2, 1000]
    mppi.time_steps: 56
    # time step of the sampled sequences (s); (0, 1000]
    mppi.model_dt: 0.05
    # MPPI updates per second, the command held between them (Hz); 1 / frequency <= model_dt,
    # equal: sequence shifted; (0, 1000]
    mppi.controller_frequency: 20.0
    # optimisation iterations per update; [1, 100]
    mppi.iteration_count: 1
    # softmax temperature of the trajectory weights (lower: greedier); (0, 1000]
    mppi.temperature: 0.3
    # weight of the control cost gamma / std^2 sum_t u_t (u_b,t - u_t) (Nav2 gamma); [0,
    # 1000]
    mppi.gamma: 0.015
    # standard deviation of the sampled forward speed (m/s); (0, 1000]
    mppi.vx_std: 0.4
    # standard deviation of the sampled yaw rate (rad/s); (0, 1000]
    mppi.wz_std: 0.4
    # lowest forward speed (m/s, <= 0: reversing allowed); vx_max is the desired speed;
    # [-100, 0]
    mppi.vx_min: -0.7
    # largest yaw rate (rad/s); (0, 1000]
    mppi.wz_max: 1.9
    # largest acceleration of the forward speed (m/s^2); (0, 1000]
    mppi.ax_max: 6.0
    # largest deceleration of the forward speed (m/s^2, < 0); [-1000, 0]
    mppi.ax_min: -6.0
    # largest yaw acceleration (rad/s^2); (0, 1000]
    mppi.az_max: 3.5
    # draw new noise every update (false: once per path, Nav2 option)
    mppi.regenerate_noises: true
    # seed of the noise generator (runs are reproducible); [0, 2.14748e+09]
    mppi.seed: 0
    # length of the local path ahead of the robot (m), at least 1.2 vx_max time_steps
    # model_dt; (0, 1000]
    mppi.prune_distance: 3.4
    # spacing of the path points the critics see (m); (0, 1000]
    mppi.path_resolution: 0.1
    # the robot is located on the path within this of the last place (m; Nav2
    # max_robot_pose_search_dist); (0, 1000]
    mppi.pose_search_distance: 3.0
    # goal checker: within this of the end, the end heading (m); [0, 1000]
    mppi.goal_dist_tolerance: 0.03
    # goal checker: then within this of the end heading, stop (rad); [0, 3.14159]
    mppi.goal_yaw_tolerance: 0.25
    # ConstraintCritic weight (speed outside [vx_min, vx_max]); [0, 1000]
    mppi.constraint_weight: 4.0
    # ConstraintCritic power; (0, 1000]
    mppi.constraint_power: 1
    # GoalCritic weight (mean distance to the end); [0, 1000]
    mppi.goal_weight: 5.0
    # GoalCritic power; (0, 1000]
    mppi.goal_power: 1
    # GoalCritic acts within this of the end (m); [0, 1000]
    mppi.goal_threshold: 2.8
    # GoalAngleCritic weight (mean angle to the end heading); [0, 1000]
    mppi.goal_angle_weight: 3.0
    # GoalAngleCritic power; (0, 1000]
    mppi.goal_angle_power: 1
    # GoalAngleCritic acts within this of the end (m); [0, 1000]
    mppi.goal_angle_threshold: 1.0
    # PreferForwardCritic weight (backward distance); [0, 1000]
    mppi.prefer_forward_weight: 5.0
    # PreferForwardCritic power; (0, 1000]
    mppi.prefer_forward_power: 1
    # PreferForwardCritic acts farther than this from the end (m); [0, 1000]
    mppi.prefer_forward_threshold: 1.0
    # PathAlignCritic weight (mean distance to the path); [0, 1000]
    mppi.path_align_weight: 14.0
    # PathAlignCritic power; (0, 1000]
    mppi.path_align_power: 1
    # PathAlignCritic acts farther than this from the end (m); [0, 1000]
    mppi.path_align_threshold: 1.0
    # PathAlignCritic acts once the furthest reached path point is at least this index (Nav2
    # offset_from_furthest); [0, 1000]
    mppi.path_align_offset: 20
    # PathAlignCritic uses every this-many-th trajectory point; (0, 1000]
    mppi.path_align_point_step: 4
    # PathFollowCritic weight (end distance to a path point ahead); [0, 1000]
    mppi.path_follow_weight: 5.0
    # PathFollowCritic power; (0, 1000]
    mppi.path_follow_power: 1
    # PathFollowCritic acts farther than this from the end (m); [0, 1000]
    mppi.path_follow_threshold: 2.8
    # PathFollowCritic target: this many points past the furthest reached; [0, 1000]
    mppi.path_follow_offset: 5
    # PathAngleCritic weight (end heading to a path point ahead); [0, 1000]
    mppi.path_angle_weight: 2.0
    # PathAngleCritic power; (0, 1000]
    mppi.path_angle_power: 1
    # PathAngleCritic acts farther than this from the end (m); [0, 1000]
    mppi.path_angle_threshold: 1.0
    # PathAngleCritic target: this many points past the furthest reached; [0, 1000]
    mppi.path_angle_offset: 4
    # PathAngleCritic acts when the target is more than this off the heading (rad); [0,
    # 3.14159]
    mppi.path_angle_max_angle: 1.0
    # TwirlingCritic on (commented out in Nav2's shipped parameters)
    mppi.twirling_enabled: false
    # TwirlingCritic weight (mean |yaw rate|); [0, 1000]
    mppi.twirling_weight: 10.0
    # TwirlingCritic power; (0, 1000]
    mppi.twirling_power: 1
    # --- gains from the robot (README "Gains from the robot")
    # outer-loop gains: 'auto' derives k_p, k_d, k_v, speed_accel_max and distance_accel_max
    # from the model, torque_limit, the traction limit, max_speed, gains.period and
    # gains.noise_* (a value set unlike its default wins); 'paper' uses them as given
    # (defaults: the paper's); one of auto, paper
    gains: 'auto'
    # control period the derived gains assume (s): the rate odometry arrives at; (0, 10]
    gains.period: 0.01
    # fraction of the wheel torque budget min(torque_limit, mu N r) the nominal responses may
    # use (the aggressiveness knob); (0, 1]
    gains.torque_fraction: 0.6
    # distance offset (m) the distance loop takes within its share of the budget; (0, 100]
    gains.offset: 0.05
    # std dev of the measured x, y (m); [0, 100]
    gains.noise_position: 0.0
    # std dev of the measured yaw (rad); [0, 100]
    gains.noise_yaw: 0.0
    # std dev of the measured forward speed (m/s); [0, 100]
    gains.noise_linear: 0.0
    # std dev of the measured yaw rate (rad/s); [0, 100]
    gains.noise_angular: 0.0
    # --- diagnostics
    # wall seconds between two /diagnostics reports; 0 disables; [0, 3600]; read-only
    diagnostics_period: 1.0
    # |det Phi| below this warns: near singular (LABMATE: 4.5e-3 aligned, 1.6e-3 at 70 deg,
    # 7.8e-4 at 80 deg off the path); [1e-12, 1]; read-only
    diagnostics.det_warn: 0.001
    # fraction of saturated steps in a report window above which it warns; [1e-06, 1];
    # read-only
    diagnostics.saturation_warn: 0.25
    # wall seconds without odometry after which it warns; [0.001, 3600]; read-only
    diagnostics.odom_timeout: 2.0
    # seconds (odometry time) without progress while a speed is commanded: error, stuck;
    # [0.001, 3600]; read-only
    diagnostics.stuck_time: 5.0
    # least motion (m) within stuck_time that counts as progress (travel is counted in steps
    # of at least this); [1e-06, 100]; read-only
    diagnostics.stuck_distance: 0.02
    # least |desired_speed| (m/s) that counts as a commanded motion; [1e-06, 100]; read-only
    diagnostics.stuck_speed: 0.05
    # fraction of the commanded distance (the speed reference over stuck_time) below which
    # the robot is stuck (cleared at twice that); [1e-06, 0.5]; read-only
    diagnostics.stuck_fraction: 0.1
