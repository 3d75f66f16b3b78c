# dpf_compare --controller-file config/compare_tuning.yaml --limit 4 --families paper tight_arcs
#   off_path mixed_turns plant_friction plant_noise plant_torque_limit random_near
# The tuning study of README "Baselines and benchmark": the dynamic law with the paper's gains,
# with faster ones (double pole at -2.5 1/s, speed loop 5 1/s: about Stanley's convergence
# time) and with the gains from the robot (gains: auto, the default), and the wheel-velocity
# PI loop of the velocity-level peers at 5, 10 (default), 20 rad/s.
controllers:
  dynamic: {mode: path_following, gains: paper}
  dynamic_fast: {mode: path_following, gains: paper, k_p: 6.25, k_d: 5.0, k_v: 5.0}
  dynamic_auto: {mode: path_following}
  rpp_pi5: {mode: regulated_pure_pursuit, wheel_pi.bandwidth: 5.0}
  rpp: {mode: regulated_pure_pursuit}
  rpp_pi20: {mode: regulated_pure_pursuit, wheel_pi.bandwidth: 20.0}
  stanley_pi5: {mode: stanley, wheel_pi.bandwidth: 5.0}
  stanley: {mode: stanley}
  stanley_pi20: {mode: stanley, wheel_pi.bandwidth: 20.0}
