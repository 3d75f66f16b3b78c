# Section 3.3.1 (Fig. 6): the circle centred (20, 20), R = 10, travelled counter-clockwise.
# P_l starts at (30, 15); v_d = 1.414 m/s. (a) initial speed 5 m/s and several headings,
# including the paper's singular ones (-26.6 and 153.4 deg); (b) heading 0 and several speeds.
name: paper_3_3_1_circle
description: circle, several initial headings (h*) and initial speeds (v*)
figure: Fig. 6
path: "start 20 10 0; arc 10 360"
desired_speed: 1.414
duration: 30.0
initial: {point: reference, x: 30.0, y: 15.0, yaw_deg: 0.0, speed: 5.0}
controller: {mode: path_following, stop_at_end: false, law: paper, gains: paper}
variants:
  - {name: h-90, initial: {yaw_deg: -90.0}}
  - {name: h-26.6, initial: {yaw_deg: -26.6}}
  - {name: h0, initial: {yaw_deg: 0.0}}
  - {name: h45, initial: {yaw_deg: 45.0}}
  - {name: h90, initial: {yaw_deg: 90.0}}
  - {name: h153.4, initial: {yaw_deg: 153.4}}
  - {name: v0, initial: {speed: 0.0}}
  - {name: v1, initial: {speed: 1.0}}
  - {name: v2.5, initial: {speed: 2.5}}
