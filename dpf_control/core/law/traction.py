"""Traction: what the floor carries, wheel slip seen in the joint states, traction control.

Written once for floats (one robot) and numpy arrays (a batch), as
:mod:`dpf_control.core.law.robust` is (an ``ops`` namespace for what differs).

**What the floor carries** (``traction.mu``, the floor the robot is expected on). With the
normal loads ``N_r``, ``N_l`` of the model's mass distribution
(:func:`dpf_sim.contact.contact_loads`: the casters carry the rest of the weight and no
horizontal force) a wheel transmits at most ``mu N_i`` along its rolling direction, so its
torque is bounded by

    |tau_i| <= min(torque_limit, mu N_i r)

as well as by the motors, and the axle's lateral force by ``mu (N_r + N_l)``
(the speed plan's third row, :mod:`dpf_control.core.law.speed_plan`).

**Slip, from the joint states** (:class:`Wheels`: the wheels' own rates ``nu_i`` and applied
torques, with the lateral speed of the odometry). The contact of wheel ``i`` slides at

    sigma_r = v + b w - r nu_r,   sigma_l = v - b w - r nu_l   (along; v, w the chassis)

and the axle at ``v_lat`` across (the odometry's ``twist.linear.y``). A wheel *slips* while
``max(|sigma_r|, |sigma_l|, |v_lat|) > max(slip_speed, 4 noise)`` (grip again below half of
it; ``noise`` the standard deviation of the slip speeds as measured, from the odometry's twist
covariance). While a
contact slides its force is the Coulomb one, ``mu N``, so the floor's ``mu`` can be read off:

    mu_i = |tau_i - I_w nu_i'| / (r N_i)           (a wheel spinning or skidding)
    mu_t = m |w v + v_lat'| / (N_r + N_l)           (the axle sliding sideways)

(``tau_i`` the applied torque of the joint states, ``nu_i'`` and ``v_lat'`` differences over
the period), read from the second step of a slip on, while the slide does not slow (one on its
way back to grip may be braked by less than the full friction, as in a soft contact model);
the episode's mean counts. The first step of a slip is only partly a slide: it takes what the
contacts that now slide carried in the step before, in grip (the same balances; the torque rises
by little a step, so the grip ended just above it). The *learned* ``mu``
(:attr:`TractionState.mu`) is

    mu <- max(min_mu, min(mu_0, LEARN mu_slide))            while slipping
    mu <- mu + (traction.mu - mu) min(1, T / recovery_time)   otherwise

(``mu_0`` the learned value when the slip began, ``mu_slide`` the estimate; ``LEARN`` = 0.9
keeps the torques a little below what the sliding contact carried, so that the wheels grip
again for good instead of slipping at the edge). It relaxes back up to ``traction.mu`` with the
time constant ``recovery_time`` while the wheels grip. The normal loads are the static ones:
where the real loads move (braking, turning), the learned ``mu`` is the floor as seen through
them.

**Torque rise** (``torque_rate``, off by default: the laws' torques follow the state smoothly,
and a limit delays every start). On a floor worse than the one configured nothing says where
the grip ends until a wheel slides, and a wheel whose torque exceeds its grip by ``e`` spins up
at ``e / I_w`` (the LABMATE's ``I_w`` = 0.005 kg m^2: 2 N m over grip spin its rim 0.6 m/s
faster in one 10 ms period). So a torque's magnitude rises at most ``torque_rate T`` a step
(:func:`ramp`, both wheels scaled together): where the grip ends the excess is at most that,
and the slip is caught in the step it starts. Falls are not limited.

**Traction control.** Each step's torque limit is ``min(torque_limit, g mu N_i r)`` with the
learned ``mu``, ``g = backoff`` while a wheel slips (the torque drops below what the contact
carries, so a spinning wheel slows back to the chassis), ``1`` once it grips; the speed plan is
scaled to the learned ``mu`` (:func:`plan_factor`): where the floor is worse than configured the
robot slows. Nothing of the law is learned from a sliding step (the caller holds its observers
and estimates).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any, NamedTuple

from dpf_control.core.param_spec import check_fields, spec_field
from dpf_sim.contact import contact_loads
from dpf_sim.params import RobotParams

__all__ = [
    'LEARN',
    'TractionConfig',
    'TractionState',
    'Wheels',
    'effort_short',
    'lateral_speed',
    'observe',
    'plan_factor',
    'ramp',
    'traction_constants',
    'wheel_limit',
]

NOISE_SIGMAS = 4.0
"""A slip speed counts beyond ``max(slip_speed, NOISE_SIGMAS noise)``."""
LEARN = 0.9
"""The learned ``mu`` is this fraction of what a sliding contact carried (module docstring)."""


@dataclass(frozen=True)
class TractionConfig:
    """The floor and the traction control (``config/controller.yaml``, ``traction.*``)."""

    mu: float = spec_field(1.0, "friction coefficient of the floor the robot is expected on: "
                           "each wheel's torque at most mu N_i r as well as torque_limit, the "
                           "axle's lateral force at most mu N_axle (speed plan and step)",
                           0.0, 10.0, open_low=True)
    slip_speed: float = spec_field(0.05, 'a wheel slips while a contact slides faster than '
                                   'this (m/s): |v +- b w - r nu_i| or |v_lat|; it grips '
                                   'again below half of it', 1e-4, 10.0)
    recovery_time: float = spec_field(20.0, 'time constant of the learned mu back up to '
                                      'traction.mu while the wheels grip (s)', 1e-3, 1e6)
    backoff: float = spec_field(0.5, 'while a wheel slips the torques are at most this '
                                'fraction of what the learned mu carries', 0.0, 1.0,
                                open_low=True)
    min_mu: float = spec_field(0.05, 'the learned mu never goes below this', 1e-3, 10.0)
    torque_rate: float = spec_field(math.inf, "a wheel torque's magnitude rises at most this "
                                    'fast (N m/s; .inf: no limit, the law as on a gripping '
                                    'floor), so that a wheel that loses its grip does so by '
                                    'little', 0.0, math.inf, open_low=True)

    def __post_init__(self) -> None:
        check_fields(self, 'traction.')
        if self.min_mu > self.mu:
            raise ValueError(f'traction.min_mu {self.min_mu} above traction.mu {self.mu}')


class Wheels(NamedTuple):
    """What the joint states (and the odometry's lateral speed) tell of the wheels in a step."""

    rate_r: Any
    """Right wheel's own rate (rad/s)."""
    rate_l: Any
    effort_r: Any
    """Torque applied to the right wheel over the last period (N m)."""
    effort_l: Any
    v_lat: Any = 0.0
    """Lateral speed of base_link (m/s, ``twist.linear.y``)."""
    noise: Any = 0.0
    """Standard deviation of the slip speeds as measured (m/s; from the odometry's twist
    covariance: ``sqrt(var v + b^2 var w)``): a slip must stand out of it (4 sigma)."""


def traction_constants(get: Callable[[Callable[[Any], float]], Any]) -> SimpleNamespace:
    """What :func:`observe` and :func:`wheel_limit` need of a ``ControllerConfig``, computed
    once: ``get(fn)`` evaluates ``fn(config)`` (a float for one robot, a column for a batch)."""
    def loads(c: Any) -> Any:
        return contact_loads(c.model)

    return SimpleNamespace(
        b=get(lambda c: c.model.b), r=get(lambda c: c.model.r), i_w=get(lambda c: c.model.I_w),
        m=get(lambda c: c.model.m), n_r=get(lambda c: loads(c).right),
        n_l=get(lambda c: loads(c).left), n_axle=get(lambda c: loads(c).axle),
        n_min=get(lambda c: min(loads(c).right, loads(c).left)),
        mu=get(lambda c: c.traction.mu), min_mu=get(lambda c: c.traction.min_mu),
        slip=get(lambda c: c.traction.slip_speed),
        recovery=get(lambda c: c.traction.recovery_time),
        backoff=get(lambda c: c.traction.backoff), torque_limit=get(lambda c: c.torque_limit),
        rate=get(lambda c: c.traction.torque_rate))


def traction_torque(model: RobotParams, mu: float) -> float:
    """``mu N r`` of the less loaded driving wheel (N m): what its contact carries."""
    loads = contact_loads(model)
    return mu * min(loads.right, loads.left) * model.r


class _Last(NamedTuple):
    """The last step's readings that :func:`observe` differences."""

    rate_r: Any
    rate_l: Any
    v_lat: Any
    sigma_r: Any
    sigma_l: Any


class TractionState:
    """Per robot: the learned ``mu``, whether a wheel slips, for how long, the last wheel
    measurements (floats, or arrays of shape ``(N,)``)."""

    def __init__(self, mu: Any, zero: Any = 0.0) -> None:
        self.mu = zero + mu
        self.slipping: Any = zero != zero   # False (or an array of them)
        self.slip_time = zero + 0.0
        """Total time with a wheel slipping (s)."""
        self.slip_for = zero + 0.0
        """How long the current slip lasts (s; 0 while gripping)."""
        self.speed = zero + 0.0
        """The largest slip speed of the last step (m/s)."""
        self.peak = zero + 0.0
        """The largest slip speed so far (m/s)."""
        self.last: _Last | None = None
        self.mu0 = self.mu        # the learned mu when the current slip began
        self.first = self.mu      # the estimate of its first step
        self.sum = zero + 0.0     # the sum and count of the current slip's readings
        self.count = zero + 0.0
        self.carried = zero + 0.0
        """The largest torque a wheel applied while every contact gripped (N m; since the
        last slip): :func:`ramp` lets the torques jump up to it."""
        # what each contact carried in its last step of grip (as a friction coefficient)
        self.use_r = self.use_l = self.use_t = zero + 0.0

    def restart(self) -> None:
        """Forget the last measurement (the next one has no rates to difference)."""
        self.last = None


def observe(st: TractionState, k: Any, ops: Any, dt: Any, v: Any, w: Any, wheels: Wheels
            ) -> Any:
    """Take one step's wheel measurements (module docstring): update the slip state and the
    learned ``mu``; returns the slipping mask (a bool for one robot)."""
    sig_r = v + k.b * w - k.r * wheels.rate_r
    sig_l = v - k.b * w - k.r * wheels.rate_l
    lat = wheels.v_lat
    a_r, a_l, a_t = abs(sig_r), abs(sig_l), abs(lat)
    speed = ops.maximum(ops.maximum(a_r, a_l), a_t)
    was = st.slipping
    threshold = ops.maximum(k.slip, NOISE_SIGMAS * wheels.noise)
    slipping = speed > ops.where(was, 0.5 * threshold, threshold)
    onset = slipping & (was ^ True)
    inf = math.inf
    last = st.last
    if not ops.array and not slipping and not was:
        return _grip_step(st, k, dt, v, w, wheels, (sig_r, sig_l, speed))
    s_r, s_l, s_t = a_r > threshold, a_l > threshold, a_t > threshold
    if last is None or (not ops.array and dt <= 0.0):
        use_r, use_l, use_t = st.use_r, st.use_l, st.use_t
        reading: Any = inf
        bound: Any = 0.0
    else:
        # what each contact carries, as a friction coefficient: the wheel's balance
        # tau - I_w nu' = r F, the axle's m (w v + v_lat') = L
        inv_dt = 1.0 / ops.maximum(dt, 1e-9)
        use_r = abs(wheels.effort_r - k.i_w * (wheels.rate_r - last.rate_r) * inv_dt) \
            / (k.r * k.n_r)
        use_l = abs(wheels.effort_l - k.i_w * (wheels.rate_l - last.rate_l) * inv_dt) \
            / (k.r * k.n_l)
        use_t = k.m * abs(w * v + (lat - last.v_lat) * inv_dt) / k.n_axle
        # a slide that does not slow carries the full friction (one on its way back to grip
        # may be braked by less, as in a soft contact model)
        reading = ops.minimum(ops.minimum(
            ops.where(s_r & (a_r >= abs(last.sigma_r)), use_r, inf),
            ops.where(s_l & (a_l >= abs(last.sigma_l)), use_l, inf)),
            ops.where(s_t & (a_t >= abs(last.v_lat)), use_t, inf))
        # any sliding contact carries at most mu N (slowing or not): a lower bound of mu
        bound = ops.maximum(ops.maximum(ops.where(s_r, use_r, 0.0), ops.where(s_l, use_l, 0.0)),
                            ops.where(s_t, use_t, 0.0))
        if ops.array:
            ok = dt > 0.0
            reading = ops.where(ok, reading, inf)
            bound = ops.where(ok, bound, 0.0)
            use_r, use_l, use_t = (ops.where(ok, a, b) for a, b in ((use_r, st.use_r),
                                                                    (use_l, st.use_l),
                                                                    (use_t, st.use_t)))
    # the first step of a slip: what the contacts that now slide carried in the step before
    # (in grip, so at most mu N too) and in this one; the episode's largest such lower bound
    first = ops.maximum(ops.maximum(ops.where(s_r, st.use_r, 0.0), ops.where(s_l, st.use_l, 0.0)),
                        ops.where(s_t, st.use_t, 0.0))
    sliding = slipping & (onset ^ True) & (reading < inf)
    st.mu0 = ops.where(onset, st.mu, st.mu0)
    st.first = ops.where(onset, ops.maximum(first, bound),
                         ops.where(slipping, ops.maximum(st.first, bound), st.first))
    st.sum = ops.where(onset, 0.0, st.sum) + ops.where(sliding, reading, 0.0)
    st.count = ops.where(onset, 0.0, st.count) + ops.where(sliding, 1.0, 0.0)
    mean = st.sum / ops.maximum(st.count, 1.0)
    estimate = ops.where(st.count > 0.0, ops.maximum(mean, st.first), st.first)
    slid = ops.maximum(k.min_mu, ops.minimum(st.mu0, LEARN * estimate))
    grip = st.mu + (k.mu - st.mu) * ops.minimum(1.0, dt / k.recovery)
    st.mu = ops.where(slipping, slid, grip)
    # the usage of gripping contacts, for the next onset
    st.use_r = ops.where(s_r, st.use_r, use_r)
    st.use_l = ops.where(s_l, st.use_l, use_l)
    st.use_t = ops.where(s_t, st.use_t, use_t)
    grip_torque = ops.maximum(abs(wheels.effort_r), abs(wheels.effort_l))
    st.carried = ops.where(slipping, 0.0, ops.maximum(st.carried, grip_torque))
    st.slip_time = st.slip_time + ops.where(slipping, dt, 0.0)
    st.slip_for = ops.where(slipping, st.slip_for + dt, 0.0)
    st.speed = speed
    st.peak = ops.maximum(st.peak, speed)
    st.slipping = slipping
    st.last = _Last(wheels.rate_r, wheels.rate_l, lat, sig_r, sig_l)
    return slipping


def _grip_step(st: TractionState, k: Any, dt: float, v: float, w: float, wheels: Wheels,
               slips: tuple[float, float, float]) -> bool:
    """:func:`observe` for one robot whose wheels grip now and gripped in the last step (the
    common step, in plain floats): what the contacts carry, the learned ``mu`` relaxing back
    up, nothing of a slip episode."""
    last = st.last
    if last is not None and dt > 0.0:
        inv_dt = 1.0 / max(dt, 1e-9)
        st.use_r = abs(wheels.effort_r - k.i_w * (wheels.rate_r - last.rate_r) * inv_dt) \
            / (k.r * k.n_r)
        st.use_l = abs(wheels.effort_l - k.i_w * (wheels.rate_l - last.rate_l) * inv_dt) \
            / (k.r * k.n_l)
        st.use_t = k.m * abs(w * v + (wheels.v_lat - last.v_lat) * inv_dt) / k.n_axle
    st.mu = st.mu + (k.mu - st.mu) * min(1.0, dt / k.recovery)
    st.carried = max(st.carried, abs(wheels.effort_r), abs(wheels.effort_l))
    st.slip_for = 0.0
    sig_r, sig_l, speed = slips
    st.speed = speed
    if speed > st.peak:
        st.peak = speed
    st.slipping = False
    st.last = _Last(wheels.rate_r, wheels.rate_l, wheels.v_lat, sig_r, sig_l)
    return False


def effort_short(ops: Any, wheels: Wheels, sent: tuple[tuple[Any, Any], ...], tolerance: Any,
                 fraction: Any) -> Any:
    """The torque applied (joint states) is none of the recent commands ``sent`` (newest
    first: the one of the last step, then those before it, a plant's command delay) within
    ``tolerance + fraction |tau|`` at a wheel: a motor short of its command (its own limit, a
    current limit) or a command not applied."""
    if not ops.array:   # one robot: the first command it matches ends the search
        for tau_r, tau_l in sent:
            if abs(wheels.effort_r - tau_r) <= tolerance + fraction * abs(tau_r) and \
                    abs(wheels.effort_l - tau_l) <= tolerance + fraction * abs(tau_l):
                return False
        return True
    short: Any = True
    for tau_r, tau_l in sent:
        off_r = abs(wheels.effort_r - tau_r) > tolerance + fraction * abs(tau_r)
        off_l = abs(wheels.effort_l - tau_l) > tolerance + fraction * abs(tau_l)
        short = short & (off_r | off_l)
    return short


def wheel_limit(st: TractionState, k: Any, ops: Any) -> Any:
    """This step's torque limit: ``min(torque_limit, g mu N r)`` with the learned ``mu``,
    ``g = backoff`` while a wheel slips (else 1)."""
    carried = ops.where(st.slipping, k.backoff, 1.0) * st.mu * k.r * k.n_min
    return ops.minimum(k.torque_limit, carried)


def ramp(k: Any, ops: Any, tau_r: Any, tau_l: Any, last_r: Any, last_l: Any, dt: Any,
         free: Any = 0.0) -> tuple[Any, Any]:
    """``(tau_r, tau_l)`` scaled together so that neither magnitude rises by more than
    ``torque_rate dt`` over the last step's (``last_r``, ``last_l``), nor beyond ``free``
    (:attr:`TractionState.carried`: what the floor has carried) faster."""
    if not ops.array and k.rate == math.inf:
        return tau_r, tau_l
    step = k.rate * ops.maximum(dt, 0.0)
    if ops.array:
        step = ops.where(k.rate == math.inf, math.inf, step)   # (inf 0 is no limit either)
    cap_r = ops.maximum(abs(last_r) + step, free)
    cap_l = ops.maximum(abs(last_l) + step, free)
    m_r, m_l = abs(tau_r), abs(tau_l)
    if not ops.array:
        if m_r <= cap_r and m_l <= cap_l:
            return tau_r, tau_l
        scale = min(cap_r / m_r if m_r > cap_r else 1.0, cap_l / m_l if m_l > cap_l else 1.0)
        return tau_r * scale, tau_l * scale
    scale = ops.minimum(ops.where(m_r > cap_r, cap_r / ops.maximum(m_r, 1e-300), 1.0),
                        ops.where(m_l > cap_l, cap_l / ops.maximum(m_l, 1e-300), 1.0))
    return tau_r * scale, tau_l * scale


def lateral_speed(st: TractionState, k: Any, v: float, w: float, margin: float) -> float:
    """The speed command ``v`` of a velocity law cut so that its turn at ``w`` needs no more
    lateral force than ``margin`` of what the learned floor carries: ``|v w| <= margin mu
    N_axle / m`` (the speed plan's lateral row on an arc; the velocity laws have no plan)."""
    a_max = margin * st.mu * k.n_axle / k.m
    if abs(v * w) <= a_max:
        return v
    return math.copysign(a_max / abs(w), v)


def plan_factor(st: TractionState, k: Any) -> Any:
    """``mu_learned / traction.mu`` (at most 1): the speed plan's squared speeds and rates are
    scaled by it (exact where the floor bounds the plan, conservative where the motors do)."""
    return st.mu / k.mu
