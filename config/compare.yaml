# Controllers compared by dpf_compare: name -> dpf_controller parameter overrides
# (config/controller.yaml), applied on top of each benchmark case's controller section.
# Adding a law is one line.
controllers:
  dynamic: {mode: path_following, law: paper, gains: paper, speed_plan: false}  # the paper's Type IV
  robust: {mode: path_following}   # the default: adaptive + observer law, speed plan, gains: auto
  tracking: {mode: trajectory_tracking, law: paper, gains: paper}   # the paper's Type I tracking
  rpp: {mode: regulated_pure_pursuit}       # Nav2 Regulated Pure Pursuit + wheel PI
  stanley: {mode: stanley}                  # Stanley steering law + wheel PI
  mppi: {mode: mppi}                        # Nav2 MPPI (2000 x 56 rollouts at 20 Hz) + wheel PI
  # another law is one more line, e.g.  dob: {mode: path_following, law: dob}
