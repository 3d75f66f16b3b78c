# Section 3.3.2 (Fig. 7): 100 % modelling error in m_c and m_w (the plant's masses are twice
# what the controller's model believes), on the line of section 3.2 and the circle of 3.3.1;
# and the reverse case (plant masses half the model's).
name: paper_3_3_2_mass_error
description: plant masses x2 (and x0.5) of the controller's model
figure: Fig. 7
path: "start 0 0 45; line 40"
desired_speed: 1.414
duration: 20.0
initial: {point: reference, x: 0.8, y: 0.2, yaw_deg: 0.0, speed: 0.0}
plant: {m_c_factor: 2.0, m_w_factor: 2.0}
controller: {mode: path_following, stop_at_end: false, law: paper, gains: paper}
variants:
  - {name: line_x2}
  - {name: line_x0.5, plant: {m_c_factor: 0.5, m_w_factor: 0.5}}
  - name: circle_x2
    path: "start 20 10 0; arc 10 360"
    duration: 30.0
    initial: {x: 30.0, y: 15.0, yaw_deg: 0.0, speed: 5.0}
  - name: circle_x0.5
    path: "start 20 10 0; arc 10 360"
    duration: 30.0
    initial: {x: 30.0, y: 15.0, yaw_deg: 0.0, speed: 5.0}
    plant: {m_c_factor: 0.5, m_w_factor: 0.5}
