"""Physically absurd combinations that per-value ranges cannot see (pure, no ROS).

Each parameter has its own range (:mod:`.sim_params`), but a payload of 1e4 kg is in range and
so is a payload position of 100 m: together they put the centre of mass a hundred metres ahead
of a 2 m platform. The simulator refuses such a combination at start and at run time, and an
``initialpose`` that is not a pose the package can follow:

- *payload*: the first moment of platform and payload about base_link, ``s = m_c d + m_p x_p``
  (forward) and ``m_p y_p`` (left), must keep the centre of mass over the support: ``|s_x| <=
  m a/2`` (the casters) and ``|s_y| <= m b`` (the track), as :func:`dpf_sim.contact.
  contact_loads` rules for the slip model (with rolling wheels too: a robot that tips over is
  no robot to follow a path with);
- *pose* (``initialpose``, ``initial_pose``): finite, a quaternion that is not zero, and within
  the path limits (``|x|, |y| <= MAX_COORDINATE``, 1e6 m: no path reaches beyond).
"""

from __future__ import annotations

import math

from dpf_control.core.paths.geometry import MAX_COORDINATE
from dpf_sim.contact import contact_loads
from dpf_sim.params import PlantOptions, RobotParams


def payload_problem(robot: RobotParams, plant: PlantOptions) -> str:
    """Why the payload of ``plant`` on ``robot`` is absurd ('' if it is not)."""
    if not plant.has_payload:
        return ''
    try:
        contact_loads(robot, plant)
    except ValueError as err:
        return f'payload refused: {err}'
    return ''


def pose_problem(x: float, y: float, qx: float = 0.0, qy: float = 0.0, qz: float = 0.0,
                 qw: float = 1.0) -> str:
    """Why ``(x, y)`` with orientation ``(qx, qy, qz, qw)`` is no pose to start from ('' if
    it is one)."""
    values = (x, y, qx, qy, qz, qw)
    if not all(map(math.isfinite, values)):
        return f'not finite: {values}'
    if qx * qx + qy * qy + qz * qz + qw * qw < 1e-12:
        return 'a zero quaternion'
    if abs(x) > MAX_COORDINATE or abs(y) > MAX_COORDINATE:
        return (f'({x:g}, {y:g}) is beyond the path limits of +-{MAX_COORDINATE:g} m '
                '(no path reaches there)')
    return ''
