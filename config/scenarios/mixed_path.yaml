# A path of lines and arcs (left and right turns), followed to its end and stopped there.
name: mixed_path
description: lines and arcs, left and right turns, stop at the end
path: "start 0 0 0; line 5; arc 3 90; line 4; arc -2 90; line 3; arc 2 -180"
desired_speed: [[0.0, 1.0], [12.0, 1.5]]
duration: 30.0
initial: {point: base_link, x: -1.0, y: 0.5, yaw_deg: 10.0, speed: 0.0}
controller: {mode: path_following, stop_at_end: true}
