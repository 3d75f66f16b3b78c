"""``make demo``: run the built-in default scenario and print where the robot went."""

from __future__ import annotations

import argparse
import sys

from dpf_sim import Plant, RobotParams
from dpf_sim.model import base_pose, forward_speed, state_from_pose


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='dpf_demo', description=__doc__)
    parser.add_argument('--out', default='out/demo', help='output folder')
    parser.add_argument('--duration', type=float, default=10.0, help='simulated time (s)')
    args = parser.parse_args(argv)
    params = RobotParams()
    plant = Plant(params)
    x = state_from_pose(0.0, 0.0, 0.0, params)
    torque = (1.0, 0.8)
    period = 0.01
    print(f'default scenario: LABMATE from rest at the origin, torques {torque} N m held')
    for k in range(round(args.duration / period)):
        x = plant.step(x, torque, period, substeps=1)
        if (k + 1) % 200 == 0:
            px, py, yaw = base_pose(x, params)
            print(f't = {(k + 1) * period:5.2f} s  base_link at ({px:7.3f}, {py:7.3f}) m, '
                  f'yaw {yaw:6.3f} rad, speed {forward_speed(x[5], x[6], params):5.3f} m/s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
