"""The controller node's joint states: the wheels of the state an odometry message describes.

A simulator (and a robot's driver) publishes, for each state, ``joint_states`` (the wheels' own
angles, rates and applied torques) before the ``odom`` of the same stamp. :class:`JointStates`
keeps the newest joint state of the two wheel joints (``wheel_joints``, by name: the message may
list more joints, in any order) and gives, for an odometry message, the
:class:`~dpf_control.core.law.traction.Wheels` of its stamp, or ``None`` where there is none
(joint states missing, late, or of another stamp): the controller then steps on odometry alone.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

from dpf_control.core.law.traction import Wheels


class WheelReading(NamedTuple):
    """The two wheels of one joint state: ``(right, left)`` rates (rad/s) and efforts (N m)."""

    sec: int
    nanosec: int
    rates: tuple[float, float]
    efforts: tuple[float, float]


class JointStates:
    """The newest joint state of the wheel joints ``names`` (``(right, left)``)."""

    def __init__(self, names: Sequence[str]) -> None:
        self.names = (str(names[0]), str(names[1]))
        self.last: WheelReading | None = None
        self.refused = 0
        """Joint states without both wheel joints, with their arrays short, or non-finite."""

    def take(self, sec: int, nanosec: int, name: Sequence[str], velocity: Sequence[float],
             effort: Sequence[float]) -> str:
        """Keep a joint state; returns why it was refused ('' if kept)."""
        try:
            i, j = (list(name).index(n) for n in self.names)
        except ValueError:
            self.refused += 1
            return (f'joint_states without the wheel joints {list(self.names)} '
                    f'(has {list(name)}): ignored')
        if max(i, j) >= min(len(velocity), len(effort)):
            self.refused += 1
            return 'joint_states without a velocity and an effort for each wheel: ignored'
        rates, efforts = (velocity[i], velocity[j]), (effort[i], effort[j])
        if not all(map(math.isfinite, rates + efforts)):
            self.refused += 1
            self.last = None
            return 'joint_states with NaN/inf: ignored (odometry alone)'
        self.last = WheelReading(int(sec), int(nanosec), rates, efforts)
        return ''

    def wheels(self, sec: int, nanosec: int, v_lat: float, var_v: float = 0.0,
               var_w: float = 0.0, b: float = 0.0) -> Wheels | None:
        """The :class:`Wheels` of the state stamped ``(sec, nanosec)`` (``v_lat``: the
        odometry's ``twist.linear.y``; ``var_v``, ``var_w``: its twist variances, so that a
        slip must stand out of ``sqrt(var_v + b^2 var_w)``), or ``None`` without a joint
        state of that stamp."""
        last = self.last
        if last is None or (last.sec, last.nanosec) != (sec, nanosec):
            return None
        noise = math.sqrt(max(0.0, var_v) + b * b * max(0.0, var_w))
        lateral = v_lat if math.isfinite(v_lat) else 0.0
        return Wheels(last.rates[0], last.rates[1], last.efforts[0], last.efforts[1], lateral,
                      noise if math.isfinite(noise) else 0.0)

    def forget(self) -> None:
        self.last = None
