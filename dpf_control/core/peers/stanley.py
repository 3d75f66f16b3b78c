"""The Stanley steering law (Thrun et al. 2006; Hoffmann et al. 2007) on a differential drive.

Stanley steers the front axle: with ``e`` the signed cross-track error of the front point
(left positive) and ``psi = theta_path - phi`` the heading error at its foot, the steering
angle is

    ``delta = psi - atan(k e / (k_soft + |v|))``,   clamped to ``+-max_steer``.

On a differential drive the front point is ``P_f = P_o + l X`` with ``l = d + L`` (the
controller's reference point ``P_l``), and the direction of its velocity relative to the
heading is ``atan(l w / v)``: a steered wheel at ``P_f``. The law's ``delta`` is realised by the
yaw rate ``w = v tan(delta) / l``; for small errors ``e' = -k e`` (time constant ``1 / k``)
and, the kinematics being exact, there is no steady offset on arcs. Speed: ``v = v_d``, or
``min(v_d, sqrt(2 a s_rem), lambda s_rem)`` on the last segment when the robot is to stop at
the end (``s_rem`` the arc length left; constant deceleration, then exponential); once within
1 cm and at rest the command is zero (a goal checker's end of the motion, as for pure
pursuit). Forward motion only: a negative desired speed (or ``L < -d``) stops the robot.

The arithmetic of a step is :func:`stanley_command`, written once for one robot (floats and
:data:`~dpf_control.core.law.ops.FLOAT_OPS`: :class:`Stanley`) and for a batch (arrays and
:data:`~dpf_control.core.law.ops.ARRAY_OPS`:
:class:`~dpf_control.core.peers.batch.BatchVelocityController`).
"""

from __future__ import annotations

import math
from typing import Any

from dpf_control.core.law.ops import FLOAT_OPS
from dpf_control.core.law.regime import Regime
from dpf_control.core.paths.geometry import wrap_angle
from dpf_control.core.peers.velocity import VelocityCommand, VelocityController

Value = Any
"""A float (one robot) or a numpy array (one value per robot)."""


def stanley_command(p: Any, ops: Any, lead: Value, phi: Value, v: Value, v_d: Value, h: Value,
                    tx: Value, ty: Value, stopping: Any, remaining: Value
                    ) -> tuple[Value, Value, Any]:
    """``(v, w, finished)``: the Stanley law (module docstring) for the front point ``lead``
    ahead of base_link at signed distance ``h`` from the path, ``(t_x, t_y)`` the tangent at its
    foot; ``stopping`` (on the last segment, to stop at the end) with ``remaining`` arc length
    left. ``finished``: within 1 cm of the end and at rest."""
    psi = wrap_angle(ops.arctan2(ty, tx) - phi)
    delta = psi - ops.arctan(p.k * h / (p.k_soft + abs(v)))
    delta = ops.maximum(-p.max_steer, ops.minimum(p.max_steer, delta))
    forward = lead > 0.0
    speed = ops.where((v_d > 0.0) & forward, v_d, 0.0)
    finished: Any = False
    if stopping is not False:
        left = ops.maximum(remaining, 0.0)
        slow = ops.minimum(ops.minimum(speed, ops.sqrt(2.0 * p.stop_decel * left)),
                           p.stop_gain * left)
        speed = ops.where(stopping, slow, speed)
        finished = stopping & (abs(remaining) < 0.01) & (abs(v) < 0.01)
    rate = ops.where(forward, speed * ops.tan(delta) / ops.where(forward, lead, 1.0), 0.0)
    return speed, rate, finished


class Stanley(VelocityController):
    """The Stanley law on the front point ``P_l`` (module docstring), then the wheel PI."""

    def reset(self) -> None:
        self._done = False

    def command(self, x_o: float, y_o: float, phi: float, v: float, w: float, v_d: float,
                dt: float) -> VelocityCommand:
        cfg, p, path = self.config, self.config.velocity.stanley, self.path
        assert path is not None
        lead = self.lead
        fx, fy = x_o + lead * math.cos(phi), y_o + lead * math.sin(phi)
        self.segment, proj = path.locate(fx, fy, self.segment)
        h = proj.distance
        if self._done:
            return VelocityCommand(0.0, 0.0, h, Regime.FINISHED, True)
        tx, ty = proj.tangent
        stopping = cfg.stop_at_end and self.segment == len(path.segments) - 1
        remaining = path.segments[-1].length - proj.s
        speed, rate, finished = stanley_command(p, FLOAT_OPS, lead, phi, v, v_d, h, tx, ty,
                                                stopping, remaining)
        self._done = finished
        fx_ref, fy_ref = proj.foot
        return VelocityCommand(speed, rate, h, Regime.STANLEY, finished, fx_ref, fy_ref)
