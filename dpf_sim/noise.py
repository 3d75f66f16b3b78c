"""Seeded Gaussian noise on what the simulator publishes (never on the true state)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class NoiseOptions:
    """Standard deviations of the published quantities; all zero (off) by default.

    ``position`` (m, each of x and y), ``yaw`` (rad), ``linear`` (m/s, forward speed),
    ``angular`` (rad/s, yaw rate), ``wheel_position`` (rad), ``wheel_velocity`` (rad/s).
    """

    position: float = 0.0
    yaw: float = 0.0
    linear: float = 0.0
    angular: float = 0.0
    wheel_position: float = 0.0
    wheel_velocity: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ('position', 'yaw', 'linear', 'angular', 'wheel_position', 'wheel_velocity'):
            value = float(getattr(self, name))
            if not np.isfinite(value) or value < 0.0:
                raise ValueError(f'noise {name} must be a finite std >= 0, got {value}')
            object.__setattr__(self, name, value)

    @property
    def enabled(self) -> bool:
        return any((self.position, self.yaw, self.linear, self.angular, self.wheel_position,
                    self.wheel_velocity))


@dataclass(frozen=True)
class Measurement:
    """What is published: base_link pose and twist, and the wheel joint states."""

    x: float
    y: float
    yaw: float
    linear: float
    angular: float
    wheel_position: tuple[float, float]
    wheel_velocity: tuple[float, float]


class MeasurementNoise:
    """Adds the configured noise to a ``Measurement``; reproducible for a given seed."""

    def __init__(self, options: NoiseOptions) -> None:
        self.options = options
        self._rng = np.random.default_rng(options.seed)

    def apply(self, m: Measurement) -> Measurement:
        o = self.options
        if not o.enabled:
            return m
        n = self._rng.standard_normal(9)
        return Measurement(
            x=m.x + o.position * n[0],
            y=m.y + o.position * n[1],
            yaw=m.yaw + o.yaw * n[2],
            linear=m.linear + o.linear * n[3],
            angular=m.angular + o.angular * n[4],
            wheel_position=(m.wheel_position[0] + o.wheel_position * n[5],
                            m.wheel_position[1] + o.wheel_position * n[6]),
            wheel_velocity=(m.wheel_velocity[0] + o.wheel_velocity * n[7],
                            m.wheel_velocity[1] + o.wheel_velocity * n[8]),
        )
