# Tuned sets of `dpf_compare --tune 6 --seed 1` (README "Baselines and benchmark"), run with
#   dpf_compare --controller-file <robust, rpp, stanley at their defaults> --tune 6 --seed 1
#     --families tight_arcs off_path mixed_turns at_speed --limit 4
# 16 cases, 8 to train and 8 to test; 6 candidates per controller (its defaults and 5 drawn);
# scores (dpf_control/analysis/tune.py, lower is better) on the training and the test half,
# defaults -> tuned. A small budget on four families: a start, not the tuned defaults yet.
controllers:
  # train 3.82 -> 3.47, test 4.06 -> 3.65
  robust: {mode: path_following, gains.torque_fraction: 0.9604}
  # train 7.78 -> 4.35, test 8.80 -> 4.07
  rpp: {mode: regulated_pure_pursuit, rpp.lookahead_time: 1.2661,
        rpp.min_lookahead_dist: 0.6266, rpp.max_lookahead_dist: 0.9588,
        rpp.regulated_linear_scaling_min_radius: 0.6386, wheel_pi.bandwidth: 15.5476}
  # train 2.80 -> 2.80, test 2.72 -> 2.72: its defaults won
  stanley: {mode: stanley}
