# Arcs tighter than the robot's 1.5 m track and a little larger, both directions.
name: tight_arcs
description: arcs of radius 1 to 2 m, left and right, S-bends
path: "start 0 0 0; line 3; arc 1.5 180; line 3; arc -1.5 180; line 3"
desired_speed: 1.0
duration: 35.0
initial: {x: 0.0, y: -0.3, yaw_deg: 0.0}
controller: {stop_at_end: true}
variants:
  - {name: hairpins_r1.5}
  - {name: hairpins_r1.5_fast, desired_speed: 1.5, duration: 30.0}
  - {name: hairpins_r1, path: "start 0 0 0; line 3; arc 1 180; line 3; arc -1 180; line 3"}
  - {name: hairpins_r2, path: "start 0 0 0; line 3; arc 2 180; line 3; arc -2 180; line 3"}
  - {name: full_circle_r1.5, path: "start 0 0 0; arc 1.5 350", initial: {y: 0.2}}
  - {name: right_circle_r1, path: "start 0 0 0; arc -1 -300", initial: {y: -0.2}}
  - {name: s_bend_r1.2, path: "start 0 0 0; line 2; arc 1.2 90; arc -1.2 180; arc 1.2 90; line 2"}
