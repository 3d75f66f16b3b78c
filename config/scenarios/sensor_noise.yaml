# Sensor noise (the paper's conclusion): Gaussian noise on the published odometry, the line of
# section 3.2 at 1.414 m/s. The true state is never perturbed; the controller sees the noise.
name: sensor_noise
description: line y = x with noisy odometry (low, high)
path: "start 0 0 45; line 40"
desired_speed: 1.414
duration: 15.0
initial: {point: reference, x: 0.8, y: 0.2, yaw_deg: 0.0, speed: 0.0}
controller: {mode: path_following, stop_at_end: false, law: paper, gains: paper}
variants:
  - {name: none}
  - name: low
    noise: {position: 0.005, yaw: 0.002, linear: 0.01, angular: 0.005, seed: 1}
  - name: high
    noise: {position: 0.02, yaw: 0.01, linear: 0.05, angular: 0.02, seed: 2}
