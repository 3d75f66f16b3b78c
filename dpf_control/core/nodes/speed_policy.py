"""Which desired speed the controller node uses (pure, no ROS: the node logs what it returns).

A desired speed (the ``desired_speed`` topic or parameter) must be finite, and its sign must be
the direction of travel that ``L`` sets: ``>= 0`` forwards (``L > -d``), ``<= 0`` backwards
(``L < -d``). Beyond ``max_speed`` it is clamped. A refused speed leaves the one in use; a
speed of the wrong sign already in use (``L`` changed under it) is kept and the robot stops on
the path until one of the right sign arrives (the law treats it as zero).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from dpf_control.core.law.controller import ControllerConfig


class SpeedUpdate(NamedTuple):
    """The speed to use, and what to log about it (``''``: nothing)."""

    speed: float
    error: str = ''
    """Why the speed given was refused (the speed in use is kept)."""
    warning: str = ''
    """A speed used as it is not given: clamped, or of the wrong sign for ``L``."""


def wrong_sign(speed: float, config: ControllerConfig) -> str:
    """Why ``speed`` does not fit the direction of travel of ``config`` ('' if it does)."""
    if speed * config.direction >= 0.0:
        return ''
    if config.direction > 0:
        return (f'desired speed {speed} m/s refused: with L = {config.L} > -d the robot '
                'drives forwards (speed >= 0); backwards needs L < -d and a negative speed')
    return (f'desired speed {speed} m/s refused: with L = {config.L} < -d the robot drives '
            'backwards (speed <= 0); forwards needs L > -d and a positive speed')


def clamp(speed: float, config: ControllerConfig) -> SpeedUpdate:
    """``speed`` within ``+-max_speed`` (a warning when it was beyond)."""
    limit = config.max_speed
    if abs(speed) > limit:
        return SpeedUpdate(math.copysign(limit, speed),
                           warning=f'desired speed {speed} m/s clamped to +-{limit} m/s')
    return SpeedUpdate(speed)


def from_topic(speed: float, current: float, config: ControllerConfig) -> SpeedUpdate:
    """A speed from the ``desired_speed`` topic: refused if not finite or of the wrong sign
    (``current`` kept), else clamped."""
    if not math.isfinite(speed):
        return SpeedUpdate(current, error=f'desired speed {speed} refused: not finite; '
                                          f'keeping {current} m/s')
    mismatch = wrong_sign(speed, config)
    if mismatch:
        return SpeedUpdate(current, error=f'{mismatch}; keeping {current} m/s')
    return clamp(speed, config)


def stops_robot(speed: float, config: ControllerConfig) -> str:
    """The warning for a speed in use whose sign no longer fits the direction of travel (at
    ``configure``, or after ``L`` changed); '' if it fits."""
    mismatch = wrong_sign(speed, config)
    if not mismatch:
        return ''
    return f'{mismatch}: the robot stops on the path until a speed of the right sign arrives'
