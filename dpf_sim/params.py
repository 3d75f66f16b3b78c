"""Robot and plant parameters of the LABMATE-like platform (paper section 3.1).

Symbols follow the paper (see ``PAPER_NOTES``): ``b`` half the track, ``d`` the distance from
``P_o`` (midpoint of the driving-wheel axis, base_link) forward to ``P_c`` (centre of mass of the
platform), ``r`` the wheel radius, ``m_c``/``m_w`` the platform and wheel masses, ``I_c`` the
platform inertia about ``P_c``, ``I_w`` a wheel's spin inertia, ``I_m`` a wheel's inertia about a
diameter. All SI.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace
from typing import Any


def as_number(name: str, value: Any) -> float:
    """``float(value)``; a ``ValueError`` naming ``name`` if it is not a number.

    The plant package has no dependency on :mod:`dpf_control`, whose
    :func:`dpf_control.core.validate.number` checks every other user-given number; these two checks
    are the plant parameters' own, with the same messages.
    """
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


ROBOT_FIELDS: dict[str, tuple[str, float, float]] = {
    'b': ('half the track: driving wheel to the axis of symmetry (m)', 0.0, 10.0),
    'd': ('distance from P_o (base_link) forward to the centre of mass P_c (m)', -10.0, 10.0),
    'a': ('length of the platform (m), not used by the dynamics', 0.0, 100.0),
    'm_c': ('platform mass without wheels and rotors (kg)', 0.0, 1e4),
    'm_w': ('mass of one wheel with its motor rotor (kg)', 0.0, 1e3),
    'I_c': ('platform inertia about the vertical through P_c (kg m^2)', 0.0, 1e5),
    'I_w': ('wheel + rotor inertia about the wheel axis (kg m^2)', 0.0, 1e3),
    'I_m': ('wheel + rotor inertia about a wheel diameter (kg m^2)', 0.0, 1e3),
    'r': ('wheel radius (m)', 0.0, 10.0),
}
"""Each :class:`RobotParams` field: description and the range its node parameters accept
(``robot.*`` of the simulator, ``model.*`` of the controller); all but ``d`` must be > 0."""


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
    ``coulomb_friction``: dry friction on each wheel (N m), the torque
    ``-coulomb_friction * tanh(theta_i' / coulomb_speed)`` adds to the motor torque (the sign
    function smoothed over ``|theta_i'| < coulomb_speed`` rad/s so that RK4 stays accurate).
    ``command_delay``: the torque applied over a period is the one commanded that many control
    periods earlier (zero torque before the first ones); applied by the loop that steps the
    plant (:class:`CommandDelay`), not by the integrator.
    ``payload_mass`` at ``(payload_x, payload_y)`` in the platform frame of ``P_o`` (base_link;
    ``x`` forward, ``y`` left), with inertia ``payload_inertia`` about its own centre: a rigid
    load on the platform (see :func:`dpf_sim.model.mass_properties`).
    ``slip``: wheel-ground contact with the finite floor friction coefficient ``mu`` (static =
    kinetic): a wheel rolls exactly while the force it needs stays within what its contact
    carries (``mu`` times its normal load, :func:`dpf_sim.contact.contact_loads`) and slides
    beyond (:mod:`dpf_sim.contact`); the state then has ten entries
    (:data:`dpf_sim.model.SLIP_STATE_NAMES`). ``False``: exact rolling, ``mu`` unused.
    """

    torque_limit: float = math.inf
    wheel_friction: float = 0.0
    coulomb_friction: float = 0.0
    coulomb_speed: float = 0.05
    command_delay: int = 0
    payload_mass: float = 0.0
    payload_x: float = 0.0
    payload_y: float = 0.0
    payload_inertia: float = 0.0
    slip: bool = False
    mu: float = 1.0

    def __post_init__(self) -> None:
        limit = as_number('torque_limit', self.torque_limit)
        if math.isnan(limit) or limit <= 0.0:
            raise ValueError(f'torque_limit must be positive (inf for none), got {limit}')
        object.__setattr__(self, 'torque_limit', limit)
        for name in ('wheel_friction', 'coulomb_friction', 'payload_mass', 'payload_inertia'):
            value = check_finite(name, getattr(self, name))
            if value < 0.0:
                raise ValueError(f'{name} must be >= 0, got {value}')
            object.__setattr__(self, name, value)
        for name in ('payload_x', 'payload_y'):
            object.__setattr__(self, name, check_finite(name, getattr(self, name)))
        speed = check_finite('coulomb_speed', self.coulomb_speed)
        if speed <= 0.0:
            raise ValueError(f'coulomb_speed must be positive, got {speed}')
        object.__setattr__(self, 'coulomb_speed', speed)
        delay = self.command_delay
        if isinstance(delay, float) and float(delay).is_integer():
            delay = int(delay)
        if isinstance(delay, bool) or not isinstance(delay, int) or delay < 0:
            raise ValueError(f'command_delay must be an integer >= 0, got {self.command_delay!r}')
        object.__setattr__(self, 'command_delay', delay)
        if not isinstance(self.slip, bool):
            raise ValueError(f'slip must be true or false, got {self.slip!r}')
        mu = check_finite('mu', self.mu)
        if mu <= 0.0:
            raise ValueError(f'mu must be positive, got {mu}')
        object.__setattr__(self, 'mu', mu)

    @property
    def has_payload(self) -> bool:
        return self.payload_mass != 0.0 or self.payload_inertia != 0.0


class CommandDelay:
    """First-in first-out line of ``steps`` torque commands: :meth:`push` returns the command
    pushed ``steps`` calls earlier (``(0, 0)`` until then); ``steps = 0`` returns its input."""

    def __init__(self, steps: int) -> None:
        self.steps = int(steps)
        self._queue: deque[tuple[float, float]] = deque(
            [(0.0, 0.0)] * self.steps, maxlen=self.steps + 1)

    def push(self, tau: tuple[float, float]) -> tuple[float, float]:
        if self.steps == 0:
            return tau
        self._queue.append(tau)
        return self._queue.popleft()

    def clear(self) -> None:
        """Forget the commands in flight (zero torque for the next ``steps`` periods)."""
        self._queue = deque([(0.0, 0.0)] * self.steps, maxlen=self.steps + 1)

    def resize(self, steps: int) -> None:
        """Change the delay; the commands in flight are kept (newest last) where they fit."""
        old = list(self._queue)
        self.steps = int(steps)
        pad = [(0.0, 0.0)] * max(0, self.steps - len(old))
        self._queue = deque(pad + old[len(old) - self.steps:] if self.steps else [],
                            maxlen=self.steps + 1)
