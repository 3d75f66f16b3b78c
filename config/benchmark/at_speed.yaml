# At speed: 2 to 4 m/s on mixed paths, and starting already moving.
name: at_speed
description: 2-4 m/s on lines and wide arcs, moving starts
path: "start 0 0 0; line 10; arc 8 90; line 10; arc -8 90; line 10"
desired_speed: 2.0
duration: 40.0
initial: {x: 0.0, y: 0.5, yaw_deg: 0.0}
controller: {stop_at_end: true}
variants:
  - {name: wide_2.0}
  - {name: wide_3.0, desired_speed: 3.0, duration: 32.0}
  - {name: wide_4.0, desired_speed: 4.0, duration: 28.0}
  - {name: wide_3.0_moving, desired_speed: 3.0, duration: 32.0, initial: {speed: 3.0}}
  - {name: mixed_2.5, path: "start 0 0 0; line 5; arc 3 90; line 4; arc -2 90; line 3; arc 2 -180",
     desired_speed: 2.5, duration: 25.0, initial: {x: -1.0, y: 0.5, yaw_deg: 10.0}}
  - {name: moving_offset, desired_speed: 2.0, initial: {y: 1.0, speed: 2.0, yaw_deg: 20.0}}
