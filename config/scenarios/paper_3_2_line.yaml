# Section 3.2 (Figs. 1, 4, 5): trajectory tracking versus dynamic path following on y = x.
# P_l (= P_c, L = 0) starts at (0.8, 0.2) at rest, heading 0 (not given in the paper).
# Trajectory tracking follows the point at arc length v_d t from the origin (x_d = y_d = t for
# v_d = 1.414 m/s); path following regulates the distance to the line and the forward speed.
name: paper_3_2_line
description: line y = x, trajectory tracking (tt) vs path following (pf), several speeds
figure: Figs. 1, 4, 5
path: "start 0 0 45; line 40"
desired_speed: 1.414
duration: 12.0
initial: {point: reference, x: 0.8, y: 0.2, yaw_deg: 0.0, speed: 0.0}
controller: {mode: path_following, stop_at_end: false, law: paper, gains: paper}
variants:
  - {name: pf_a, desired_speed: 0.5}
  - {name: pf_b, desired_speed: 1.0}
  - {name: pf_c, desired_speed: 1.414}
  - {name: tt_a, desired_speed: 0.5, controller: {mode: trajectory_tracking}}
  - {name: tt_b, desired_speed: 1.0, controller: {mode: trajectory_tracking}}
  - {name: tt_c, desired_speed: 1.414, controller: {mode: trajectory_tracking}}
  # facing away from the line's direction: the tracker reverses, stops and goes (Fig. 5a)
  - {name: pf_c_back, initial: {yaw_deg: 180.0}}
  - {name: tt_c_back, initial: {yaw_deg: 180.0}, controller: {mode: trajectory_tracking}}
