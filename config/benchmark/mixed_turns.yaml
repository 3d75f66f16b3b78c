# Mixed line/arc paths with left and right turns, starting near the path.
name: mixed_turns
description: lines and arcs, left and right turns, start near the path
path: "start 0 0 0; line 5; arc 3 90; line 4; arc -2 90; line 3; arc 2 -180"
desired_speed: 1.0
duration: 40.0
initial: {x: -1.0, y: 0.5, yaw_deg: 10.0}
controller: {stop_at_end: true}
variants:
  - {name: mixed_1.0}
  - {name: mixed_1.5, desired_speed: 1.5, duration: 30.0}
  - {name: mixed_schedule, desired_speed: [[0.0, 1.0], [12.0, 1.5]], duration: 35.0}
  - name: s_curve
    path: "start 0 0 0; line 3; arc 4 90; arc -4 180; arc 4 90; line 3"
    duration: 45.0
    initial: {x: 0.0, y: -0.4, yaw_deg: 0.0}
  - name: zigzag
    path: "start 0 0 0; arc 5 60; arc -5 120; arc 5 120; arc -5 60; line 4"
    duration: 50.0
    initial: {x: 0.0, y: 0.3, yaw_deg: 0.0}
  - name: square_loop
    path: "start 0 0 0; line 6; arc 2 90; line 6; arc 2 90; line 6; arc 2 90; line 6"
    duration: 50.0
    initial: {x: -0.5, y: -0.5, yaw_deg: 0.0}
  - name: right_hook
    path: "start 0 0 90; line 4; arc -3 -135; line 5; arc 2 90"
    initial: {x: 0.4, y: -0.5, yaw_deg: 80.0}
