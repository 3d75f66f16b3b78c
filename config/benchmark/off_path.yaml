# Starts off the path: far to the side, facing away, along the path normal, behind the start.
name: off_path
description: starts 0.5-3 m off, facing away, along the normal, behind the start
path: "start 0 0 0; line 15; arc 4 90; line 5"
desired_speed: 1.0
duration: 45.0
initial: {x: 0.0, y: 0.5, yaw_deg: 0.0}
controller: {stop_at_end: true}
variants:
  - {name: offset_0.5}
  - {name: offset_1, initial: {y: -1.0}}
  - {name: offset_3, initial: {y: 3.0}}
  - {name: facing_away, initial: {y: 0.0, yaw_deg: 180.0}}
  - {name: facing_away_offset, initial: {y: 1.0, yaw_deg: 170.0}}
  - {name: normal_left, initial: {y: 0.5, yaw_deg: 90.0}}
  - {name: normal_right, initial: {y: 0.5, yaw_deg: -90.0}}
  - {name: normal_towards, initial: {y: 2.0, yaw_deg: -90.0}}
  - {name: behind_start, initial: {x: -3.0, y: 1.0, yaw_deg: 0.0}}
