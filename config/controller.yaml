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
    # --- control law (README "Robust and adaptive laws"); 'paper' reproduces the paper
    # 'paper' (the paper's exact law), 'integral', 'dob', 'adaptive' or 'adaptive_dob'
    law: 'adaptive_dob'
    # disturbance observer poles beta (1/s)
    law.dob_bandwidth: 12.0
    # distance integral gain (1/s^3), law 'integral'
    law.k_i: 0.2
    # speed integral gain (1/s^2), law 'integral'
    law.k_vi: 1.0
    # clamp of each integral term (m/s^2)
    law.integral_limit: 3.0
    # integrate h_1 only while |h_1| is below this (m)
    law.integral_band: 0.05
    # adaptation gain gamma (1/s) of the normalised gradient
    law.adapt_gain: 40.0
    # regressor filter lambda (1/s)
    law.adapt_filter: 5.0
    # inertial estimates >= this x the model value
    law.bound_low: 0.25
    # inertial estimates <= this x the model value
    law.bound_high: 4.0
    # upper bound of the viscous friction estimate (N m s/rad)
    law.max_viscous: 2.0
    # upper bound of the Coulomb friction estimate (N m)
    law.max_coulomb: 4.0
    # wheel rate (rad/s) of the tanh smoothing of the Coulomb regressor
    law.coulomb_speed: 0.05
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
    # the frame paths must be given in
    frame_id: 'odom'
    # publish ~/state every N control steps
    state_decimation: 10
