# Long straight lines: convergence from an offset, then cruising; several speeds.
name: long_straights
description: 50 m lines, offset starts, 1 to 3 m/s
path: "start 0 0 0; line 50"
desired_speed: 1.0
duration: 70.0
initial: {x: 0.0, y: 0.5, yaw_deg: 0.0}
controller: {stop_at_end: true}
variants:
  - {name: line_1.0}
  - {name: line_2.0, desired_speed: 2.0, duration: 40.0}
  - {name: line_3.0, desired_speed: 3.0, duration: 30.0, initial: {y: 1.0}}
  - {name: diagonal_1.5, path: "start 0 0 30; line 50", desired_speed: 1.5, duration: 50.0,
     initial: {x: 1.0, y: -0.5, yaw_deg: -10.0}}
  - {name: two_lines, path: "start 0 0 0; line 25; turn 0; line 25", desired_speed: 1.5,
     duration: 50.0, initial: {y: -1.0}}
