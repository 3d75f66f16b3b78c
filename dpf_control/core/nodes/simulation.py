"""A robot simulated the simulator node's way (pure, no ROS: the node converts messages).

:class:`Simulation` holds the engine (:func:`~dpf_control.core.nodes.sim_config.make_engine`)
and the step count, which is the simulated time: state ``k`` is stamped ``k * control_period``
and a new pose (a reset) takes the next step, so a new state always has a new stamp. It rules
on torque commands as the mode asks (README, "The lockstep protocol"): lockstep advances one
step on the command that answers the current state (:class:`~.lockstep.LockstepArbiter`),
realtime holds the latest command for the steps its wall clock makes due (:mod:`~.pacing`).
What the node should log comes back as :class:`Notes` (``(kind, message)`` pairs: the node
throttles per kind; kind ``''`` is a message of a change, logged once each time).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

from dpf_control.core.nodes.lockstep import LockstepArbiter
from dpf_control.core.nodes.pacing import Due, HeldCommand, Pacer, timeout_warning
from dpf_control.core.nodes.sim_config import ConfigChange, SimConfig, config_change, make_engine
from dpf_sim.engine import Engine

Note = tuple[str, str]
"""``(kind, message)``: the kind names the throttle of a repeated message (``''``: none)."""


class Notes(NamedTuple):
    """What to log, by level."""

    errors: tuple[Note, ...] = ()
    warnings: tuple[Note, ...] = ()
    infos: tuple[Note, ...] = ()


_NOTHING = Notes()


class Simulation:
    """The engine, the step count and the ruling on commands (module docstring)."""

    def __init__(self, config: SimConfig) -> None:
        self.config = config
        self.engine: Engine = make_engine(config)
        self.step = 0
        """Control periods since start (integrated, or taken by a new pose)."""
        self.rejected = 0
        """Torque commands refused as malformed."""
        self.arbiter = LockstepArbiter(config.mode == 'lockstep')
        self.pacer = Pacer()
        self.held = HeldCommand()

    @property
    def stamp_ns(self) -> int:
        """The current state's stamp (ns of simulated time)."""
        return self.step * self.config.period_ns

    @property
    def sim_time(self) -> float:
        """Simulated time (s) of the current state."""
        return self.stamp_ns * 1e-9

    @property
    def stopped(self) -> bool:
        """``stop_time`` reached: no more steps."""
        return self.config.stopped(self.sim_time)

    def reconfigure(self, config: SimConfig) -> ConfigChange:
        """Run-time parameters changed (the read-only ones cannot): the plant's from the next
        step on; returns what else changed."""
        change = config_change(self.config, config)
        self.config = config
        if change.plant:
            self.engine.set_options(config.plant)
        return change

    def place(self, x: float, y: float, yaw: float, speed: float = 0.0) -> None:
        """Put base_link at ``(x, y, yaw)`` moving at ``speed``: a new state with the next
        stamp (nothing integrated, the commands in flight dropped)."""
        self.engine.reset(x, y, yaw, speed=speed)
        self.step += 1

    def advance(self, tau: tuple[float, float]) -> Notes:
        """One control period with ``tau`` held (the engine's delay, limit and guard)."""
        self.step += 1
        if self.engine.step(tau[0], tau[1], self.config.control_period):
            return _NOTHING
        return Notes(errors=(('nonfinite', f'state became non-finite at step {self.step} with '
                              f'torque {self.engine.observe().effort}; robot put at rest at '
                              'its last finite pose'),))

    def command(self, data: Sequence[float], stamp: tuple[int, int] | None,
                sender: str | None, undecodable: str = '', held: bool = False
                ) -> tuple[bool, Notes]:
        """A torque command ``data`` stamped with the state it answers (``None``: unstamped)
        from ``sender``; returns whether it advanced the simulation (lockstep: a state to
        publish) and what to log. A malformed one (``undecodable``: why it could not be
        read) is refused and counted; a good one is not applied while ``held`` (inactive)
        or stopped."""
        if undecodable or len(data) != 2 or not all(map(math.isfinite, data)):
            self.rejected += 1
            what = f'(undecodable: {undecodable})' if undecodable else str(list(data))
            return False, Notes(errors=(('torque', f'rejected wheel_torques {what}: need 2 '
                                         'finite values [tau_right, tau_left] '
                                         f'({self.rejected} rejected so far)'),))
        if held or self.stopped:
            return False, _NOTHING
        notes = _NOTHING
        if stamp is not None:
            ruling = self.arbiter.rule(stamp[0] * 1_000_000_000 + stamp[1], sender,
                                       self.stamp_ns)
            if ruling.conflict or ruling.ignored:
                notes = Notes(errors=(('conflict', ruling.conflict),) if ruling.conflict else (),
                              warnings=(('ignored', ruling.ignored),) if ruling.ignored else ())
            if not ruling.apply:
                return False, notes
        tau = (data[0], data[1])
        if self.config.mode == 'lockstep':
            more = self.advance(tau)
            return True, notes._replace(errors=notes.errors + more.errors)
        if self.held.hold(tau, self.sim_time):
            notes = notes._replace(infos=(('', 'torque commands resumed'),))
        return False, notes

    def due(self, now: float) -> tuple[int, Notes]:
        """Realtime: the steps due at wall time ``now`` (:meth:`Pacer.due`)."""
        cfg = self.config
        due: Due = self.pacer.due(now, self.step, cfg.control_period, cfg.real_time_factor)
        if not due.dropped:
            return due.steps, _NOTHING
        return due.steps, Notes(warnings=(('behind', f'{due.dropped} steps behind real time; '
                                           'dropping them (real_time_factor too high?)'),))

    def held_step(self) -> Notes:
        """Realtime: one step with the command held (zero once it is older than
        ``command_timeout`` simulated seconds)."""
        tau, timed_out = self.held.torque(self.sim_time, self.config.command_timeout)
        notes = self.advance(tau)
        if timed_out:
            notes = notes._replace(warnings=(('', timeout_warning(self.config.command_timeout)),))
        return notes
