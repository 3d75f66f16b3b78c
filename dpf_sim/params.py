"""Robot and plant parameters of the LABMATE-like platform (paper section 3.1).

Symbols follow the paper (see ``PAPER_NOTES``): ``b`` half the track, ``d`` the distance from
``P_o`` (midpoint of the driving-wheel axis, base_link) forward to ``P_c`` (centre of mass of the
platform), ``r`` the wheel radius, ``m_c``/``m_w`` the platform and wheel masses, ``I_c`` the
platform inertia about ``P_c``, ``I_w`` a wheel's spin inertia, ``I_m`` a wheel's inertia about a
diameter. All SI.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace
from typing import Any


def as_number(name: str, value: Any) -> float:
    """``float(value)``; a ``ValueError`` naming ``name`` if it is not a number."""
    try:
        return float(value)
    except (TypeError, ValueError) as err:
        raise ValueError(f'{name} must be a number, got {value!r}') from err


def check_finite(name: str, value: Any) -> float:
    """:func:`as_number`, which must also be finite."""
    out = as_number(name, value)
    if not math.isfinite(out):
        raise ValueError(f'{name} must be finite, got {out}')
    return out


@dataclass(frozen=True)
class RobotParams:
    """Geometric and inertial parameters; defaults are the paper's LABMATE values, r = 0.15 m."""

    b: float = 0.75
    d: float = 0.30
    a: float = 2.00
    m_c: float = 30.0
    m_w: float = 1.0
    I_c: float = 15.625
    I_w: float = 0.005
    I_m: float = 0.0025
    r: float = 0.15

    def __post_init__(self) -> None:
        for f in fields(self):
            value = check_finite(f.name, getattr(self, f.name))
            if f.name != 'd' and value <= 0.0:
                raise ValueError(f'{f.name} must be positive, got {value}')
            object.__setattr__(self, f.name, value)

    @property
    def m(self) -> float:
        """Total mass ``m = m_c + 2 m_w`` (below eq. 10)."""
        return self.m_c + 2.0 * self.m_w

    @property
    def I(self) -> float:  # noqa: E743 - the paper's symbol
        """Inertia about ``P_c``: ``I = I_c + 2 m_w (d^2 + b^2) + 2 I_m`` (below eq. 10)."""
        return self.I_c + 2.0 * self.m_w * (self.d**2 + self.b**2) + 2.0 * self.I_m

    @property
    def I_o(self) -> float:
        """Inertia of the whole platform about ``P_o``: ``I_c + m_c d^2 + 2 m_w b^2 + 2 I_m``."""
        return self.I_c + self.m_c * self.d**2 + 2.0 * self.m_w * self.b**2 + 2.0 * self.I_m

    @property
    def c(self) -> float:
        """The constant ``c = r / (2 b)`` of ``S(q)``."""
        return self.r / (2.0 * self.b)

    def with_mass_factors(self, m_c: float = 1.0, m_w: float = 1.0) -> RobotParams:
        """A copy with ``m_c`` and ``m_w`` scaled (the modelling-error study, section 3.3.2)."""
        return replace(self, m_c=self.m_c * m_c, m_w=self.m_w * m_w)

    def to_dict(self) -> dict[str, float]:
        return asdict(self)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> RobotParams:
        """Build from a mapping; unknown keys are a ``ValueError`` naming them."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f'unknown robot parameter(s) {unknown}; known: {sorted(known)}')
        return cls(**dict(values))


@dataclass(frozen=True)
class PlantOptions:
    """Plant effects, all off by default.

    ``torque_limit``: motor saturation ``|tau_i| <= torque_limit`` (N m, ``inf`` = none).
    ``wheel_friction``: viscous friction coefficient on each wheel (N m s / rad), the torque
    ``-wheel_friction * theta_i'`` adds to the motor torque.
    """

    torque_limit: float = math.inf
    wheel_friction: float = 0.0

    def __post_init__(self) -> None:
        limit = float(self.torque_limit)
        if math.isnan(limit) or limit <= 0.0:
            raise ValueError(f'torque_limit must be positive (inf for none), got {limit}')
        friction = check_finite('wheel_friction', self.wheel_friction)
        if friction < 0.0:
            raise ValueError(f'wheel_friction must be >= 0, got {friction}')
        object.__setattr__(self, 'torque_limit', limit)
        object.__setattr__(self, 'wheel_friction', friction)
