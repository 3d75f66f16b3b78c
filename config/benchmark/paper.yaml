# The paper's experiments (sections 3.2-3.3), each stopped at the end of its path so that every
# controller is judged on reaching it. Line y = x from P_l at (0.8, 0.2); the circle of radius
# 10 m from (30, 15) at 5 m/s with several initial headings (350 deg of it: on a closed circle
# a stop that overshoots its end would wrap to the start and lap again); masses x2 and x0.5.
# A variant's `initial` replaces its base's whole (YAML merge keys are shallow): each is given
# in full.
name: paper
description: the paper's experiments (line y = x, circle, mass error), stopped at the end
figure: Figs. 1, 4-7
path: "start 0 0 45; line 30"
desired_speed: 1.414
duration: 35.0
initial: {point: reference, x: 0.8, y: 0.2, yaw_deg: 0.0, speed: 0.0}
controller: {stop_at_end: true}
variants:
  - {name: line_0.5, desired_speed: 0.5, duration: 70.0}
  - {name: line_1.0, desired_speed: 1.0, duration: 40.0}
  - {name: line_1.414}
  - {name: line_back, initial: {yaw_deg: 180.0}}
  - {name: line_mass_x2, plant: {m_c_factor: 2.0, m_w_factor: 2.0}}
  - {name: line_mass_x0.5, plant: {m_c_factor: 0.5, m_w_factor: 0.5}}
  - &circle
    name: circle_h0
    path: "start 20 10 0; arc 10 350"
    duration: 60.0
    initial: {x: 30.0, y: 15.0, yaw_deg: 0.0, speed: 5.0}
  - {<<: *circle, name: circle_h-90, initial: {x: 30.0, y: 15.0, yaw_deg: -90.0, speed: 5.0}}
  - {<<: *circle, name: circle_h45, initial: {x: 30.0, y: 15.0, yaw_deg: 45.0, speed: 5.0}}
  - {<<: *circle, name: circle_h90, initial: {x: 30.0, y: 15.0, yaw_deg: 90.0, speed: 5.0}}
  - {<<: *circle, name: circle_h153.4, initial: {x: 30.0, y: 15.0, yaw_deg: 153.4, speed: 5.0}}
  - {<<: *circle, name: circle_v0, initial: {x: 30.0, y: 15.0, yaw_deg: 0.0, speed: 0.0}}
  - {<<: *circle, name: circle_mass_x2, plant: {m_c_factor: 2.0, m_w_factor: 2.0}}
  - {<<: *circle, name: circle_mass_x0.5, plant: {m_c_factor: 0.5, m_w_factor: 0.5}}
