# A real plant on the mixed path: wheel friction the model does not know (viscous 0.3 N m s/rad
# and dry 1 N m per wheel) and one control period of command delay (odometry noise is left out
# so that the bag's pose is the true one; README "Robust and adaptive laws" has the runs with
# noise). The paper's law (which slows to about half the speed) against the robust
# default law (adaptive computed torque + disturbance observer, README "Robust and adaptive
# laws").
name: real_plant_friction
description: "mixed path, friction 0.3 N m s/rad + 1 N m, 1 period delay: paper vs robust law"
path: "start 0 0 0; line 5; arc 3 90; line 4; arc -2 90; line 3; arc 2 -180"
desired_speed: 1.0
duration: 30.0
initial: {point: base_link, x: -1.0, y: 0.5, yaw_deg: 10.0, speed: 0.0}
plant: {wheel_friction: 0.3, coulomb_friction: 1.0, command_delay: 1}
controller: {mode: path_following, stop_at_end: true}
variants:
  - {name: paper, controller: {law: paper, gains: paper}}
  - {name: robust, controller: {law: adaptive_dob}}
