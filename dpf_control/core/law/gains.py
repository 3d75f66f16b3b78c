"""Outer-loop gains from the robot: what the model, the torque and traction limits, the control
period and the sensor noise allow (``gains: auto``).

The outer loops of the dynamic law (eqs. 32-33, PAPER_NOTES) are, after the decoupling,

    h_1'' = -k_d h_1' - k_p h_1          (distance: a double pole at -omega)
    h_2'  = sat(k_v (v_ref - v), a_max)  (speed: first order, its demand bounded by a_max)

The paper places the poles at -0.5 and -2 and ``k_v = 1`` to illustrate the law; here they are
the fastest that the robot can carry out. :func:`design_gains` picks

    k_p = omega^2,   k_d = 2 omega,   k_v,   a_max (``speed_accel_max``),
    omega_t^2 h_0 (``distance_accel_max``, the schedule for large offsets)

as follows.

**Torque budget.** A driving wheel can put ``tau_b = min(torque_limit, mu N_min r)`` into the
floor: the motor limit, and the traction limit with the smaller static normal load ``N_min`` of
the driving wheels (:func:`dpf_sim.contact.contact_loads`, about 113 N for the LABMATE, so
``mu N r = 16.9 N m`` at ``mu = 1``). The nominal responses may use the fraction
``torque_fraction`` of it, half for turning (the distance loop) and half for the forward
acceleration (the speed loop), so both at once stay within ``torque_fraction * tau_b``.

**Torques of the linearised loops** (reduced dynamics ``tau = H nu' + C(nu)``,
:mod:`dpf_sim.model`; ``H = [[H_11, H_12], [H_12, H_11]]``, ``c = r / (2 b)``,
``s_x = m_c d``). With ``v' = r/2 (u_r + u_l)`` and ``w' = c (u_r - u_l)`` a wheel's torque is

    tau_{r,l} = (H_11 + H_12) v' / r  +-  (H_11 - H_12) w' / (2 c)  -  r/2 s_x w^2  +-  c s_x v w

* **Distance loop.** Near the path (heading error ``psi`` small, ``v`` constant) the
  reference point ``P_l = P_o + e X`` (``e = d + L``) moves as ``h_1' = v psi + e w`` and
  ``h_1'' = v w + e w'``: the law turns a lateral demand into the yaw acceleration
  ``w' = (h_1'' - v w) / e``, and ``w`` follows ``e w' + v w = h_1''``. After an offset
  ``h_0`` (``offset``) from ``h_1' = psi = w = 0``

      h_1''(t) = h_0 omega^2 (omega t - 1) e^{-omega t}

  and the peak of ``|tau_{r,l}|`` over that response, at the speed ``max_speed`` (the Coriolis
  term ``c s_x v w`` grows with it), must stay within ``torque_fraction / 2 * tau_b``. Without
  the velocity terms the peak is at ``t = 0``:
  ``(H_11 - H_12) omega^2 h_0 / (2 c e) <= torque_fraction / 2 * tau_b``; with them it is
  found on a time grid (:func:`offset_response_peak`) and ``omega`` by bisection (the peak
  grows with ``omega``).
* **Large offsets** (the schedule, ``distance_accel_max``). An offset beyond ``h_0`` would ask
  for ``k_p |h_1|``, more than the share; the loop therefore bounds that demand at
  ``omega_t^2 h_0`` (``omega_t`` the torque bound on ``omega``): beyond
  ``|h_1| = omega_t^2 h_0 / k_p`` the stiffness is ``omega_t^2 h_0 / |h_1|`` and ``k_d`` keeps
  the damping ratio, ``k_d = 2 sqrt(k_p)``: the double pole of the offset at hand
  (:func:`~dpf_control.core.law.control_step.distance_command`). The approach limit and the
  ``align`` regime stay as they are.
* **Speed loop.** A forward acceleration costs ``(H_11 + H_12) v' / r`` per wheel, so
  ``a_max = torque_fraction / 2 * tau_b r / (H_11 + H_12)``: an acceleration from rest (or a
  braking) runs at ``a_max``, set by the torque, and ``k_v`` only sets how the last
  ``a_max / k_v`` of the speed error decays; it is therefore as fast as the period and the
  noise allow.

**Period and delay.** A loop sampled with period ``T`` (the torque held over it, one period of
delay) loses the phase ``omega T``; ``omega T <= 0.1`` and ``k_v T <= 0.1`` (``PERIOD_MARGIN``,
about 6 degrees of phase at the crossover) keep the continuous design valid.

**Noise.** With the standard deviations of the measurement (``position`` of ``x, y``, ``yaw``,
``linear`` and ``angular`` speed) the loop sees ``sigma_h = sqrt(sigma_p^2 + (e sigma_yaw)^2)``
on ``h_1`` and ``sigma_h' = sqrt((e sigma_w)^2 + (max_speed sigma_yaw)^2)`` on ``h_1'``; the
torque they cause, ``(H_11 - H_12) / (2 c e) sqrt((omega^2 sigma_h)^2 + (2 omega sigma_h')^2)``
and ``(H_11 + H_12) / r k_v sigma_v``, may use ``NOISE_SHARE`` of each loop's share:

    omega^2 <= (-4 sigma_h'^2 + sqrt(16 sigma_h'^4 + 4 sigma_h^2 A^2)) / (2 sigma_h^2),
    A = NOISE_SHARE a_lat,   k_v <= NOISE_SHARE a_max / sigma_v

with ``a_lat = torque_fraction / 2 * tau_b 2 c e / (H_11 - H_12)`` the lateral acceleration
budget.

Worked example (the shipped LABMATE, ``L = 0``, ``T = 0.01`` s, no noise, the defaults
``offset = 0.05`` m, ``torque_fraction = 0.6``, ``max_speed = 6`` m/s): at ``mu = 1`` the budget
is the traction limit 16.9 N m whatever the motor limit above it, and ``omega = 3.9`` rad/s,
``a_max = 2.1`` m/s^2, ``k_v = 10`` (the period bound); the README ("Gains from the robot")
lists the gains at 200, 50 and 20 N m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any, NamedTuple

import numpy as np

from dpf_control.core.param_spec import check_fields, spec_field
from dpf_sim.contact import contact_loads
from dpf_sim.model import reduced_inertia
from dpf_sim.params import RobotParams

PERIOD_MARGIN = 0.1
"""Largest ``omega T`` (and ``k_v T``): the phase lost to the sampling and one period of delay."""
NOISE_SHARE = 0.2
"""Fraction of a loop's torque share its noise-driven torque (one standard deviation) may use."""
AUTO_GAIN_KEYS = ('k_p', 'k_d', 'k_v', 'speed_accel_max', 'distance_accel_max')
"""The fields of :class:`~dpf_control.core.law.controller.Gains` that ``gains: auto`` sets."""
_GRID = 1200
_HORIZON = 12.0      # the response is followed for 12 / omega (h_1 is below 1e-4 h_0 by then)


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of what the controller measures (as the simulator's ``noise.*``)."""

    position: float = 0.0   # m, each of x and y
    yaw: float = 0.0        # rad
    linear: float = 0.0     # m/s
    angular: float = 0.0    # rad/s

    def __post_init__(self) -> None:
        for f in fields(self):
            value = float(getattr(self, f.name))
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f'noise {f.name} must be a finite std >= 0, got {value!r}')
            object.__setattr__(self, f.name, value)


@dataclass(frozen=True)
class GainSettings:
    """What ``gains: auto`` designs for, besides the model and the limits the controller has
    (the node's ``gains.*`` parameters)."""

    period: float = spec_field(0.01, 'control period the derived gains assume (s): the rate '
                               'odometry arrives at', 0.0, 10.0, open_low=True)
    torque_fraction: float = spec_field(0.6, 'fraction of the wheel torque budget '
                                        'min(torque_limit, mu N r) the nominal responses may '
                                        'use (the aggressiveness knob)', 0.0, 1.0,
                                        open_low=True)
    offset: float = spec_field(0.05, 'distance offset (m) the distance loop takes within its '
                               'share of the budget', 0.0, 100.0, open_low=True)
    noise_position: float = spec_field(0.0, 'std dev of the measured x, y (m)', 0.0, 100.0)
    noise_yaw: float = spec_field(0.0, 'std dev of the measured yaw (rad)', 0.0, 100.0)
    noise_linear: float = spec_field(0.0, 'std dev of the measured forward speed (m/s)', 0.0,
                                     100.0)
    noise_angular: float = spec_field(0.0, 'std dev of the measured yaw rate (rad/s)', 0.0,
                                      100.0)

    def __post_init__(self) -> None:
        check_fields(self, 'gains.')

    @property
    def noise(self) -> SensorNoise:
        return SensorNoise(self.noise_position, self.noise_yaw, self.noise_linear,
                           self.noise_angular)


GAIN_MODES = ('auto', 'paper')
"""``gains``: ``auto`` derives ``k_p, k_d, k_v, speed_accel_max`` (:func:`auto_gains`);
``paper`` uses the gain parameters as given (their defaults are the paper's)."""


class DesignedGains(NamedTuple):
    """The gains :func:`design_gains` chose and why."""

    k_p: float
    k_d: float
    k_v: float
    speed_accel_max: float
    """``a_max`` (m/s^2)."""
    distance_accel_max: float
    """``omega_t^2 h_0`` (m/s^2), ``omega_t`` the torque bound on ``omega``: the schedule."""
    omega: float
    """The distance loop's double pole is ``-omega`` (rad/s)."""
    budget: float
    """``tau_b = min(torque_limit, mu N_min r)`` (N m)."""
    omega_limit: str
    """What set ``omega``: ``'torque'``, ``'period'`` or ``'noise'``."""
    k_v_limit: str
    """What set ``k_v``: ``'period'`` or ``'noise'``."""


@dataclass(frozen=True)
class _Plant:
    """The model's constants the design needs."""

    inertia_sum: float    # H_11 + H_12
    inertia_diff: float   # H_11 - H_12
    c: float
    r: float
    s_x: float
    e: float


def _plant(model: RobotParams, lead: float) -> _Plant:
    h11, h12 = reduced_inertia(model)
    return _Plant(h11 + h12, h11 - h12, model.c, model.r, model.m_c * model.d, abs(lead))


def torque_budget(model: RobotParams, torque_limit: float, traction_mu: float = 1.0) -> float:
    """``tau_b = min(torque_limit, mu N_min r)``: what one driving wheel can put into the floor
    (N m), with the static normal loads of :func:`dpf_sim.contact.contact_loads`."""
    loads = contact_loads(model)
    return min(float(torque_limit), traction_mu * min(loads.right, loads.left) * model.r)


def offset_response_peak(model: RobotParams, lead: float, omega: float, offset: float,
                         speed: float, points: int = _GRID) -> float:
    """The largest wheel torque ``max_t |tau_{r,l}(t)|`` (N m) of the linearised distance loop
    after an ``offset`` at ``speed`` (module docstring), on a grid of ``points`` over
    ``12 / omega``. ``e w' + v w = h_1''`` in closed form: with ``a = v / e``, ``b = omega - a``,

        w(t) e / (h_0 omega^2) = (-(omega t - 1) e^{-omega t} - e^{-a t}) / b
                                 + omega (e^{-a t} - e^{-omega t}) / b^2

    (``|b|`` is kept above ``1e-3 omega``, where the two terms cancel: a change of ``a`` by
    that much moves the peak by as little)."""
    p = _plant(model, lead)
    t = np.linspace(0.0, _HORIZON / omega, points)
    v = abs(speed)
    a = v / p.e
    b = omega - a
    if abs(b) < 1e-3 * omega:
        b = math.copysign(1e-3 * omega, b)
        a = omega - b
    e_w, e_a = np.exp(-omega * t), np.exp(-a * t)
    scale = offset * omega**2
    h_dd = scale * (omega * t - 1.0) * e_w
    w = scale / p.e * ((-(omega * t - 1.0) * e_w - e_a) / b + omega * (e_a - e_w) / (b * b))
    w_dot = (h_dd - v * w) / p.e
    turn = p.inertia_diff * w_dot / (2.0 * p.c) + p.c * p.s_x * v * w
    drag = 0.5 * p.r * p.s_x * w * w
    return float(np.max(np.maximum(abs(turn - drag), abs(-turn - drag))))


def _noise_omega(sigma_h: float, sigma_hd: float, accel: float) -> float:
    """The largest ``omega`` with ``sqrt((omega^2 s_h)^2 + (2 omega s_hd)^2) <= accel``."""
    if sigma_h == 0.0 and sigma_hd == 0.0:
        return math.inf
    if sigma_h == 0.0:
        return accel / (2.0 * sigma_hd)
    q = 4.0 * sigma_hd**2
    return math.sqrt((-q + math.sqrt(q * q + 4.0 * sigma_h**2 * accel**2)) / (2.0 * sigma_h**2))


def design_gains(model: RobotParams, *, lead: float, torque_limit: float, max_speed: float,
                 period: float, traction_mu: float = 1.0, offset: float = 0.05,
                 torque_fraction: float = 0.6, noise: SensorNoise | None = None
                 ) -> DesignedGains:
    """The outer-loop gains of the module docstring for ``model`` with ``P_l`` at ``lead``
    (``d + L``) ahead of base_link.

    ``torque_limit`` (N m, may be ``inf``), ``traction_mu`` (the floor's friction
    coefficient), ``max_speed`` (m/s, the speed of the distance design), ``period`` (s, the
    control period), ``offset`` (m, the distance step the loop takes at the torque share),
    ``torque_fraction`` (of ``tau_b``; the one aggressiveness knob), ``noise`` (what the
    measurements carry). ``ValueError`` for a value out of range.
    """
    noise = noise or SensorNoise()
    for name, value in (('lead', abs(lead)), ('max_speed', max_speed), ('period', period),
                        ('traction_mu', traction_mu), ('offset', offset),
                        ('torque_fraction', torque_fraction), ('torque_limit', torque_limit)):
        if not value > 0.0 or (name != 'torque_limit' and not math.isfinite(value)):
            raise ValueError(f'{name} must be a finite number > 0, got {value!r}')
    if torque_fraction > 1.0:
        raise ValueError(f'torque_fraction must be <= 1, got {torque_fraction!r}')
    p = _plant(model, lead)
    budget = torque_budget(model, torque_limit, traction_mu)
    share = 0.5 * torque_fraction * budget
    a_max = share * p.r / p.inertia_sum
    a_lat = share * 2.0 * p.c * p.e / p.inertia_diff
    # the torque bound: the velocity-free bound (an upper bound: the peak at t = 0), else
    # bisection below it
    low = high = math.sqrt(a_lat / offset)
    if offset_response_peak(model, lead, high, offset, max_speed) > share * (1.0 + 1e-9):
        low = 0.0
    for _ in range(48 if low == 0.0 else 0):
        mid = 0.5 * (low + high)
        if offset_response_peak(model, lead, mid, offset, max_speed) <= share:
            low = mid
        else:
            high = mid
    candidates = {
        'torque': low,
        'period': PERIOD_MARGIN / period,
        'noise': _noise_omega(math.hypot(noise.position, p.e * noise.yaw),
                              math.hypot(p.e * noise.angular, max_speed * noise.yaw),
                              NOISE_SHARE * a_lat),
    }
    omega_limit = min(candidates, key=candidates.__getitem__)
    omega = candidates[omega_limit]
    k_v_noise = math.inf if noise.linear == 0.0 else NOISE_SHARE * a_max / noise.linear
    k_v_period = PERIOD_MARGIN / period
    k_v, k_v_limit = (k_v_period, 'period') if k_v_period <= k_v_noise else (k_v_noise, 'noise')
    return DesignedGains(omega * omega, 2.0 * omega, k_v, a_max, low * low * offset, omega,
                         budget, omega_limit, k_v_limit)


def resolve(given: Any, default: Any, designed: DesignedGains) -> Any:
    """``given`` (a :class:`~dpf_control.core.law.controller.Gains`) with the designed gains in
    place of each of :data:`AUTO_GAIN_KEYS` that still has its ``default`` value: an explicit
    value (one that differs from the table's default) wins over the design."""
    auto = {k: getattr(designed, k) for k in AUTO_GAIN_KEYS
            if getattr(given, k) == getattr(default, k)}
    return replace(given, **auto)


def auto_gains(given: Any, default: Any, model: RobotParams, lead: float,
               torque_limit: float, max_speed: float, settings: GainSettings,
               traction_mu: float = 1.0) -> Any:
    """``gains: auto``: the gains ``given`` (a
    :class:`~dpf_control.core.law.controller.Gains`) with :func:`design_gains`'s in place of
    those that keep their ``default`` (:func:`resolve`); ``traction_mu`` the floor the robot
    is expected on (the controller's ``traction.mu``)."""
    designed = design_gains(model, lead=lead, torque_limit=torque_limit, max_speed=max_speed,
                            period=settings.period, traction_mu=traction_mu,
                            offset=settings.offset, torque_fraction=settings.torque_fraction,
                            noise=settings.noise)
    return resolve(given, default, designed)
