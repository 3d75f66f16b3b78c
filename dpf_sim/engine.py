"""What a simulator steps: an :class:`Engine` (one robot), and :class:`NativeEngine`, the
package's own plant (:class:`~dpf_sim.integrate.Plant`, the reduced dynamics of eq. 12).

An engine holds the robot's state and advances it one control period at a time with the
commanded wheel torques held (zero-order hold); what it tells about the robot
(:class:`Observation`) is what a simulator publishes: the pose of base_link (``P_o``, the
midpoint of the driving-wheel axis) in ``odom``, its twist in base_link, and the wheel joints
with the torque actually applied (after the command delay and the motor limit). Another engine
(a contact-physics simulation) implements the same protocol, so the simulator node, the
closed loops and the benchmark can run a case on either.

The command delay (``PlantOptions.command_delay``) is the engine's: each :meth:`Engine.step`
applies the command pushed ``command_delay`` steps earlier.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Protocol

from dpf_sim import model
from dpf_sim.integrate import Plant
from dpf_sim.params import CommandDelay, PlantOptions, RobotParams

DIVERGED = 1e150
"""A state component beyond this magnitude counts as diverged (a step that leaves the finite
range puts the robot at rest at its last finite pose instead)."""


class Observation(NamedTuple):
    """The robot as a simulator publishes it.

    ``x, y, yaw``: base_link in ``odom`` (m, rad); ``v``, ``v_lat``, ``w``: base_link's
    forward and lateral speed (m/s, in base_link: ``twist.linear.x``, ``.y``) and yaw rate
    (rad/s); ``wheel_position``, ``wheel_velocity``: ``(right, left)`` joint angles (rad) and
    rates (rad/s) of the wheels themselves (they differ from ``v``, ``w`` while a wheel slips);
    ``effort``: ``(right, left)`` torque applied over the last step (N m).
    """

    x: float
    y: float
    yaw: float
    v: float
    v_lat: float
    w: float
    wheel_position: tuple[float, float]
    wheel_velocity: tuple[float, float]
    effort: tuple[float, float]


class Engine(Protocol):
    """One simulated robot, stepped one control period at a time."""

    name: str
    """Short name (``native``, ...)."""

    def set_options(self, options: PlantOptions) -> None:
        """Change the plant effects from the next step on (the state is kept)."""

    def reset(self, x: float, y: float, yaw: float, speed: float = 0.0) -> None:
        """Put base_link at ``(x, y, yaw)`` moving straight at ``speed``; forget the commands
        in flight and the applied torque."""

    def step(self, tau_r: float, tau_l: float, period: float) -> bool:
        """Advance ``period`` s with the command ``(tau_r, tau_l)`` (delayed, saturated, held).
        Returns ``False`` if the state left the finite range: the robot is then put at rest at
        its last finite pose."""

    def observe(self) -> Observation:
        """The robot now."""


class NativeEngine:
    """:class:`~dpf_sim.integrate.Plant` as an :class:`Engine`: ``substeps`` RK4 steps per
    control period, the command delay of :class:`~dpf_sim.params.CommandDelay`."""

    name = 'native'

    def __init__(self, params: RobotParams, options: PlantOptions | None = None,
                 substeps: int = 1) -> None:
        if substeps < 1:
            raise ValueError(f'substeps must be >= 1, got {substeps}')
        self.params = params
        self.substeps = int(substeps)
        options = options or PlantOptions()
        self.plant = Plant(params, options)
        self.delay = CommandDelay(options.command_delay)
        self.state: tuple[float, ...] = self._layout(model.state_from_pose(0.0, 0.0, 0.0,
                                                                           params))
        self.applied: tuple[float, float] = (0.0, 0.0)

    @property
    def options(self) -> PlantOptions:
        return self.plant.options

    def set_options(self, options: PlantOptions) -> None:
        """Options the plant refuses (a robot that tips over with slip) change nothing.
        Switching slip on starts the robot rolling; off, it rolls on at its wheel rates."""
        self.plant.set_options(options)
        if options.command_delay != self.delay.steps:
            self.delay.resize(options.command_delay)
        self.state = self._layout(self.state)

    def _layout(self, state: tuple[float, ...]) -> tuple[float, ...]:
        """``state`` in the plant's layout: ten entries with slip, seven without."""
        if self.plant.options.slip:
            return model.slip_state(state)
        return tuple(float(v) for v in state[:model.STATE_SIZE])

    def reset(self, x: float, y: float, yaw: float, speed: float = 0.0) -> None:
        self.set_state(model.state_from_pose(x, y, yaw, self.params, speed=speed))

    def set_state(self, state: tuple[float, ...]) -> None:
        """Replace the state (``(x_c, y_c, phi, theta_r, theta_l, theta_r', theta_l')``, with
        slip the three slip speeds after them, :data:`dpf_sim.model.SLIP_STATE_NAMES`; a
        seven-entry state rolls); the commands in flight and the applied torque are
        forgotten."""
        if len(state) not in (model.STATE_SIZE, model.SLIP_STATE_SIZE):
            raise ValueError(f'a state has {model.STATE_SIZE} or {model.SLIP_STATE_SIZE} '
                             f'entries, got {len(state)}')
        self.state = self._layout(tuple(state))
        self.applied = (0.0, 0.0)
        self.delay.clear()

    def step(self, tau_r: float, tau_l: float, period: float) -> bool:
        applied = self.plant.saturate(*self.delay.push((tau_r, tau_l)))
        self.applied = applied
        try:
            new: tuple[float, ...] | None = self.plant.step(self.state, applied, period,
                                                            self.substeps)
        except (ArithmeticError, ValueError):   # math.cos(inf), overflow: as non-finite
            new = None
        if new is None or not all(abs(v) < DIVERGED for v in new):   # False for NaN
            old = self.state
            self.state = (*old[:5], *(0.0 for _ in old[5:]))
            return False
        self.state = new
        return True

    def observe(self) -> Observation:
        """Odometry from the chassis (:func:`dpf_sim.model.chassis_twist`: with slip it
        differs from the wheels' own rates while a wheel slides), joint states from the
        wheels."""
        p, s = self.params, self.state
        x_o, y_o, yaw = model.base_pose(s, p)
        v, v_lat, w = model.chassis_twist(s, p)
        return Observation(
            x=x_o, y=y_o, yaw=yaw, v=v, v_lat=v_lat, w=w,
            wheel_position=(s[3], s[4]), wheel_velocity=(s[5], s[6]), effort=self.applied)


def is_finite_observation(obs: Observation) -> bool:
    """Every number of ``obs`` finite."""
    return all(math.isfinite(v) for v in (obs.x, obs.y, obs.yaw, obs.v, obs.v_lat, obs.w,
                                          *obs.wheel_position, *obs.wheel_velocity,
                                          *obs.effort))
