# Controllers compared by dpf_compare: name -> dpf_controller parameter overrides
# (config/controller.yaml), applied on top of each benchmark case's controller section.
# Adding a law is one line.
controllers:
  dynamic: {mode: path_following}           # the paper's Type IV law
  tracking: {mode: trajectory_tracking}     # Type I trajectory tracking
  rpp: {mode: regulated_pure_pursuit}       # Nav2 Regulated Pure Pursuit + wheel PI
  stanley: {mode: stanley}                  # Stanley steering law + wheel PI
  # another law is one more line, e.g.  robust: {mode: path_following, law: robust}
