# Parameters of the dpf_controller node (defaults; see README "Controller").
# Load with: dpf_controller --ros-args --params-file config/controller.yaml
/dpf_controller:
  ros__parameters:
    # 'path_following' (Type IV) or 'trajectory_tracking' (Type I)
    mode: 'path_following'
    # distance loop stiffness (1/s^2)
    k_p: 1.0
    # distance loop damping (1/s)
    k_d: 2.5
    # speed loop gain (1/s)
    k_v: 1.0
    # heading loop stiffness of the align regime (1/s^2)
    k_heading_p: 4.0
    # heading loop damping of the align regime (1/s)
    k_heading_d: 4.0
    # end-of-path stop stiffness (1/s^2)
    k_stop: 1.0
    # P_l ahead of P_c on the X axis (m); L = -d is singular
    L: 0.0
    # model robot parameter b (SI)
    model.b: 0.75
    # model robot parameter d (SI)
    model.d: 0.3
    # model robot parameter a (SI)
    model.a: 2.0
    # model robot parameter m_c (SI)
    model.m_c: 30.0
    # model robot parameter m_w (SI)
    model.m_w: 1.0
    # model robot parameter I_c (SI)
    model.I_c: 15.625
    # model robot parameter I_w (SI)
    model.I_w: 0.005
    # model robot parameter I_m (SI)
    model.I_m: 0.0025
    # model robot parameter r (SI)
    model.r: 0.15
    # factor applied to the model m_c (modelling-error study)
    model.m_c_factor: 1.0
    # factor applied to the model m_w
    model.m_w_factor: 1.0
    # forward speed used until /desired_speed arrives (m/s)
    desired_speed: 1.0
    # |desired speed| is clamped to this (m/s)
    max_speed: 6.0
    # per-wheel torque limit (N m); both are scaled together
    torque_limit: 200.0
    # max deviation when fitting a dense path into lines/arcs (m)
    fit_tolerance: 0.01
    # decelerate to rest at the last point of the path
    stop_at_end: true
    # enter Type IV when the heading error is below this
    follow_enter_angle_deg: 70.0
    # leave Type IV (align) when the heading error exceeds this
    follow_exit_angle_deg: 80.0
    # largest approach angle to the path
    approach_angle_deg: 45.0
    # distance scale of the approach angle (m)
    approach_distance: 1.0
    # limit the speed along the path to what torque_limit can deliver
    speed_plan: true
    # fraction of torque_limit the planned motion may use
    speed_plan_margin: 0.7
    # grid spacing of the speed plan along the path (m)
    speed_plan_resolution: 0.05
    # a jump of base_link by more than this between two odometry messages re-acquires the
    # path where the robot is (m)
    relocate_distance: 1.0
    # the frame paths must be given in
    frame_id: 'odom'
    # publish ~/state every N control steps
    state_decimation: 10
