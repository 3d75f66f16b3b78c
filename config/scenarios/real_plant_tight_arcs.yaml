# Motors limited to 20 N m, arcs of R = 0.6 m at 2 m/s, plant masses x1.5: the law alone cannot
# make the torques the arcs need at that speed (the speed planner is what slows before them);
# this shows what each law does with the saturation (the robust law freezes its observers and
# estimates while the torques are at the limit).
name: real_plant_tight_arcs
description: "arcs R = 0.6 m at 2 m/s, torque limit 20 N m, masses x1.5: paper vs robust law"
path: "start 0 0 0; line 6; arc 0.6 90; line 3; arc -0.6 90; line 6"
desired_speed: 2.0
duration: 14.0
initial: {point: base_link, x: 0.0, y: 0.3, yaw_deg: 0.0, speed: 0.0}
plant: {m_c_factor: 1.5, m_w_factor: 1.5, torque_limit: 20.0}
controller: {mode: path_following, stop_at_end: true, torque_limit: 20.0}
variants:
  - {name: paper, controller: {law: paper, gains: paper}}
  - {name: robust, controller: {law: adaptive_dob}}
