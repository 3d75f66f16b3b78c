"""Wheel-velocity PI loop: a velocity command ``(v, w)`` to wheel torques (no ROS).

This is the pipeline a ROS user runs on effort joints today: ``diff_drive_controller`` turns
``cmd_vel`` into wheel rates (inverse kinematics of the differential drive),

    ``nu_r* = (v* + b w*) / r``,   ``nu_l* = (v* - b w*) / r``,

and a PID on each wheel joint's velocity turns the rate error into a torque,

    ``tau_i = K_p e_i + K_i int e_i dt``,   ``e_i = nu_i* - nu_i``.

Tuning: the reduced dynamics ``H nu' + C(nu) = tau`` (:mod:`dpf_sim.model`) have nearly equal
common and differential inertias for this platform (``H_11 = 0.380``, ``H_12 = -0.015`` kg m^2
for the nominal robot), so each wheel is close to a pure inertia ``J = H_11`` and the PI gives
the closed loop ``J s^2 + K_p s + K_i``. Pole placement with natural frequency ``w_n`` and
damping ``zeta`` gives ``K_p = 2 zeta w_n J``, ``K_i = w_n^2 J``. The defaults
``w_n = 10 rad/s``, ``zeta = 1`` (``K_p = 7.6 N m s``, ``K_i = 38 N m``) put the wheel loop
a decade faster than the path laws above it (their time constants are 0.4 s and more) and a
decade below the 100 Hz control rate (``w_n T = 0.1``). They were checked on the benchmark
(``config/compare_tuning.yaml``, README "Baselines and benchmark"): at 20 rad/s the
cross-track RMS changes by less than 5 % while pure pursuit's peak torque doubles; at 5 rad/s
Stanley overshoots more and loses a case under wheel friction. The gains are computed from
the controller's model (so a model mass error detunes them, as it would a hand-tuned PID).

Saturation: both torques are scaled together to ``torque_limit`` (as the dynamic controller
does), and the integrators hold while the output is saturated (conditional integration, the
usual anti-windup).

The arithmetic of a step is :func:`pi_step`, written once for one robot (floats,
:data:`~dpf_control.core.law.ops.FLOAT_OPS`: :class:`WheelPI`) and for a batch (arrays of one
value per robot, :data:`~dpf_control.core.law.ops.ARRAY_OPS`:
:class:`~dpf_control.core.peers.batch.BatchVelocityController`).
"""

from __future__ import annotations

from typing import Any

from dpf_control.core.law.ops import FLOAT_OPS
from dpf_control.core.peers.velocity_params import WheelPIParams
from dpf_sim.model import reduced_inertia
from dpf_sim.params import RobotParams

Value = Any
"""A float (one robot) or a numpy array (one value per robot)."""


def pi_gains(model: RobotParams, params: WheelPIParams) -> tuple[float, float]:
    """``(K_p, K_i)`` by pole placement on the wheel inertia ``J = H_11`` (module docstring)."""
    inertia, _ = reduced_inertia(model)
    w_n, zeta = params.bandwidth, params.damping
    return 2.0 * zeta * w_n * inertia, w_n * w_n * inertia


def pi_step(k: Any, ops: Any, integral: tuple[Value, Value], v_cmd: Value, w_cmd: Value,
            v: Value, w: Value, dt: Value) -> tuple[Value, Value, Any, tuple[Value, Value]]:
    """``(tau_r, tau_l, saturated, integral)``: one step of both wheel loops.

    ``nu* = (v* +- b w*) / r`` and ``nu = (v +- b w) / r``, ``e = nu* - nu``, the trial integral
    ``I + e dt`` and ``tau = K_p e + K_i (I + e dt)``; beyond ``torque_limit`` both torques are
    scaled together and the integrals hold (conditional integration), and non-finite torques
    are zero (saturated, integrals held). ``k``: ``b``, ``r``, ``k_p``, ``k_i`` and
    ``torque_limit`` (floats, or one per robot).
    """
    b, r = k.b, k.r
    e_r = (v_cmd + b * w_cmd) / r - (v + b * w) / r
    e_l = (v_cmd - b * w_cmd) / r - (v - b * w) / r
    trial_r, trial_l = integral[0] + e_r * dt, integral[1] + e_l * dt
    tau_r = k.k_p * e_r + k.k_i * trial_r
    tau_l = k.k_p * e_l + k.k_i * trial_l
    limit = k.torque_limit
    peak = ops.maximum(abs(tau_r), abs(tau_l))
    ok = ops.isfinite(tau_r) & ops.isfinite(tau_l)
    over = peak > limit
    if ok is True and over is False:
        return tau_r, tau_l, False, (trial_r, trial_l)
    scale = limit / ops.maximum(peak, limit)      # limit / peak where over
    keep = ok & (over ^ True)
    tau_r = ops.where(ok, ops.where(over, tau_r * scale, tau_r), 0.0)
    tau_l = ops.where(ok, ops.where(over, tau_l * scale, tau_l), 0.0)
    held = (ops.where(keep, trial_r, integral[0]), ops.where(keep, trial_l, integral[1]))
    return tau_r, tau_l, ops.not_(ok) | over, held


class WheelPI:
    """Two wheel-velocity PI loops with conditional-integration anti-windup."""

    def __init__(self, model: RobotParams, params: WheelPIParams, torque_limit: float) -> None:
        self.b, self.r = model.b, model.r
        self.k_p, self.k_i = pi_gains(model, params)
        self.torque_limit = torque_limit
        self.integral = [0.0, 0.0]

    def reset(self) -> None:
        """Forget the integrators (a new path)."""
        self.integral = [0.0, 0.0]

    def wheel_rates(self, v: float, w: float) -> tuple[float, float]:
        """``(nu_r, nu_l) = ((v + b w) / r, (v - b w) / r)``."""
        return (v + self.b * w) / self.r, (v - self.b * w) / self.r

    def torques(self, v_cmd: float, w_cmd: float, v: float, w: float,
                dt: float) -> tuple[float, float, bool]:
        """``(tau_r, tau_l, saturated)`` for the command ``(v_cmd, w_cmd)`` and measured ``v, w``.

        ``dt`` is the time since the previous call (0 on the first).
        """
        tau_r, tau_l, saturated, integral = pi_step(self, FLOAT_OPS,
                                                    (self.integral[0], self.integral[1]),
                                                    v_cmd, w_cmd, v, w, dt)
        self.integral = list(integral)
        return tau_r, tau_l, saturated
