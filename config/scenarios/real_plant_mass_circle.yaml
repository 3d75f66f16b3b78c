# Fig. 7(b) on a real plant: the paper's circle with the plant's masses twice the model's.
# The paper's law keeps a constant offset (2.8 cm); the robust default law removes it.
name: real_plant_mass_circle
description: "circle of Fig. 7(b), plant masses x2: paper vs robust law"
path: "start 20 10 0; arc 10 360"
desired_speed: 1.414
duration: 30.0
initial: {point: reference, x: 30.0, y: 15.0, yaw_deg: 0.0, speed: 5.0}
plant: {m_c_factor: 2.0, m_w_factor: 2.0}
controller: {mode: path_following, stop_at_end: false}
variants:
  - {name: paper, controller: {law: paper, gains: paper}}
  - {name: robust, controller: {law: adaptive_dob}}
