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
usual anti-windup). Given joint states, the controller adds traction control
(:mod:`dpf_control.core.law.traction`): the limit of each step is also what the learned floor
carries (backed off while a wheel slips), the integrators hold while a wheel slips, and a
torque's magnitude rises at most ``wheel_pi.torque_rate`` (a PI answers a speed step with a
torque step, which a poor floor does not carry).
"""

from __future__ import annotations

import math

from dpf_control.core.peers.velocity_params import WheelPIParams
from dpf_sim.model import reduced_inertia
from dpf_sim.params import RobotParams


def pi_gains(model: RobotParams, params: WheelPIParams) -> tuple[float, float]:
    """``(K_p, K_i)`` by pole placement on the wheel inertia ``J = H_11`` (module docstring)."""
    inertia, _ = reduced_inertia(model)
    w_n, zeta = params.bandwidth, params.damping
    return 2.0 * zeta * w_n * inertia, w_n * w_n * inertia


class WheelPI:
    """Two wheel-velocity PI loops with conditional-integration anti-windup."""

    def __init__(self, model: RobotParams, params: WheelPIParams, torque_limit: float) -> None:
        self.b, self.r = model.b, model.r
        self.k_p, self.k_i = pi_gains(model, params)
        self.torque_limit = torque_limit
        self.integral = [0.0, 0.0]
        self.last = (0.0, 0.0)
        """The last output (the base of ``rise``)."""

    def reset(self) -> None:
        """Forget the integrators (a new path)."""
        self.integral = [0.0, 0.0]

    def wheel_rates(self, v: float, w: float) -> tuple[float, float]:
        """``(nu_r, nu_l) = ((v + b w) / r, (v - b w) / r)``."""
        return (v + self.b * w) / self.r, (v - self.b * w) / self.r

    def torques(self, v_cmd: float, w_cmd: float, v: float, w: float, dt: float,
                limit: float | None = None, hold: bool = False,
                rise: float = math.inf) -> tuple[float, float, bool]:
        """``(tau_r, tau_l, saturated)`` for the command ``(v_cmd, w_cmd)`` and measured ``v, w``.

        ``dt`` is the time since the previous call (0 on the first). ``limit``: this step's
        torque limit (the traction limit, :func:`~dpf_control.core.law.traction.wheel_limit`;
        ``None``: ``torque_limit``); ``hold``: no integration this step (a wheel slips);
        ``rise``: most a torque's magnitude may grow over the last output (N m; both scaled
        together, as saturated where it binds).
        """
        limit = self.torque_limit if limit is None else limit
        ref = self.wheel_rates(v_cmd, w_cmd)
        meas = self.wheel_rates(v, w)
        err = (ref[0] - meas[0], ref[1] - meas[1])
        trial = (self.integral[0] + err[0] * dt, self.integral[1] + err[1] * dt)
        tau = [self.k_p * e + self.k_i * i for e, i in zip(err, trial, strict=True)]
        peak = max(abs(tau[0]), abs(tau[1]))
        saturated = False
        if not math.isfinite(peak):
            self.last = (0.0, 0.0)
            return 0.0, 0.0, True
        if peak > limit:
            scale = limit / peak
            tau = [t * scale for t in tau]
            saturated = True
        if rise < math.inf:
            caps = [abs(old) + rise for old in self.last]
            scale = min([1.0, *(c / abs(t) for c, t in zip(caps, tau, strict=True) if abs(t) > c)])
            if scale < 1.0:
                tau = [t * scale for t in tau]
                saturated = True
        if not (saturated or hold):
            self.integral = list(trial)
        self.last = (tau[0], tau[1])
        return tau[0], tau[1], saturated
