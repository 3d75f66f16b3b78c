"""The motion envelope: the speed bound on the torques, and the runaway watch.

**Speed** (:func:`speed_envelope`, written once for floats and arrays). Whatever the law
computes (the adaptive torque with estimates far off, an observer's compensation), the
torques are cut so that the model's forward acceleration,

    v' = (tau_r + tau_l - C_r - C_l) r / (2 (H_11 + H_12)),   C_r + C_l = -r m_c d w^2

cannot take ``|v|`` past ``max_speed`` within the period ``T``: the common part
``tau_r + tau_l`` is clipped to ``[S(a_lo), S(a_hi)]`` with ``a_hi = (max_speed - v) / T``,
``a_lo = (-max_speed - v) / T`` and ``S(a) = 2 (H_11 + H_12) a / r + C_r + C_l``, the
difference (the steering) kept; then the torque limit scales both. Beyond ``max_speed`` this
brakes (at the torque limit). On the plant the model describes, the speed so stays within
``max_speed``; a plant lighter or with less friction than the model overshoots by what the
model misses within one period (README: the margin). Where the bound does not bind, the
torques are the law's, bit for bit.

**Runaway** (:class:`RunawayWatch`, one robot). Once the robot has converged to the path
(``|h_1| < CONVERGED_DISTANCE`` for ``CONVERGED_TIME``), it runs away when it is more than
``runaway_distance`` off and the distance still grows (``h_1 h_1' > 0``): the controller then
stops adapting, brakes to rest, restarts its law from the model and re-acquires the path
(:class:`~dpf_control.core.law.controller.Controller`).
"""

from __future__ import annotations

import math
from typing import Any

CONVERGED_DISTANCE = 0.05
"""``|h_1|`` below this (m) counts as on the path for the runaway watch."""
CONVERGED_TIME = 1.0
"""On the path for this long (s of odometry time): converged."""
BRAKE_GAIN = 2.0
"""The brake of a runaway: ``v' = -BRAKE_GAIN v``, ``w' = -BRAKE_GAIN w`` (1/s), within the
torque limit."""
REST_SPEED = 0.05
"""At rest after a runaway brake: ``|v|`` below this (m/s) and ``|w|`` below it (rad/s)."""


def speed_envelope(k: Any, ops: Any, tau_r: Any, tau_l: Any, v: Any, w: Any, dt: Any
                   ) -> tuple[Any, Any]:
    """``(tau_r, tau_l)`` with the common part clipped so that the model's forward
    acceleration keeps ``|v| <= max_speed`` over ``dt`` (module docstring; ``k``: the loop
    constants, ``dt <= 0``: unchanged)."""
    if not ops.array:
        if dt <= 0.0:
            return tau_r, tau_l
        bias = -k.r * k.mcd * w * w
        total = tau_r + tau_l
        high = k.sum_per_accel * (k.max_speed - v) / dt + bias
        low = k.sum_per_accel * (-k.max_speed - v) / dt + bias
        if low <= total <= high:
            return tau_r, tau_l
        bounded, diff = (high if total > high else low), tau_r - tau_l
        return 0.5 * (bounded + diff), 0.5 * (bounded - diff)
    inv_dt = 1.0 / ops.maximum(dt, 1e-9)
    bias = -k.r * k.mcd * w * w
    high = k.sum_per_accel * (k.max_speed - v) * inv_dt + bias
    low = k.sum_per_accel * (-k.max_speed - v) * inv_dt + bias
    total = tau_r + tau_l
    bounded = ops.minimum(high, ops.maximum(low, total))
    if ops.array:
        bounded = ops.where(dt > 0.0, bounded, total)
    keep = bounded == total
    if keep is True:
        return tau_r, tau_l
    diff = tau_r - tau_l
    return (ops.where(keep, tau_r, 0.5 * (bounded + diff)),
            ops.where(keep, tau_l, 0.5 * (bounded - diff)))


class RunawayWatch:
    """Whether a robot that had converged to the path runs away from it (module docstring)."""

    __slots__ = ('converged', 'distance', 'near_for', 'runaways')

    def __init__(self, distance: float) -> None:
        self.distance = distance
        self.converged = False
        """On the path for :data:`CONVERGED_TIME` since the path was taken up."""
        self.near_for = 0.0
        self.runaways = 0
        """Runaways so far."""

    def reset(self) -> None:
        """The path taken up afresh: not converged."""
        self.converged = False
        self.near_for = 0.0

    def update(self, h: float, h_dot: float, dt: float) -> bool:
        """Take a step's ``h_1``, ``h_1'``; ``True``: a runaway starts (counted)."""
        if abs(h) < CONVERGED_DISTANCE:
            self.near_for += dt
            if self.near_for >= CONVERGED_TIME:
                self.converged = True
            return False
        self.near_for = 0.0
        if self.converged and abs(h) > self.distance and h * h_dot > 0.0 and math.isfinite(h):
            self.runaways += 1
            self.converged = False
            return True
        return False
