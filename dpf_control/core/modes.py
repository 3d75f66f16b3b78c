"""Every ``mode`` of ``dpf_controller`` behind one protocol, and one constructor (pure, no ROS).

``path_following`` and ``trajectory_tracking`` are the dynamic laws of
:class:`~dpf_control.core.law.controller.Controller`; ``regulated_pure_pursuit`` and ``stanley``
are the velocity-level peers (:mod:`dpf_control.core.peers.pure_pursuit`,
:mod:`dpf_control.core.peers.stanley`) behind a wheel PI loop, and so is ``mppi`` (Nav2's MPPI,
:mod:`dpf_control.core.peers.mppi`). Each is a :class:`PathController`: what the node, the
closed loops and the tools call, whatever the mode. A new mode is one entry in :data:`CLASSES`
(and its name among the ``mode`` choices).
"""

from __future__ import annotations

from typing import Protocol

from dpf_control.core.law.controller import (
    Controller,
    ControllerConfig,
    ControlOutput,
    PreparedPlan,
    Protection,
)
from dpf_control.core.law.speed_plan import SpeedPlan
from dpf_control.core.law.traction import Wheels
from dpf_control.core.paths.path import GeometricPath
from dpf_control.core.peers.mppi import Mppi
from dpf_control.core.peers.pure_pursuit import RegulatedPurePursuit
from dpf_control.core.peers.stanley import Stanley


class PathController(Protocol):
    """A controller of one robot along a path, whatever its law.

    It holds the path and its progress along it; :meth:`step` turns the measured pose and
    twist of base_link into wheel torques (``ControlOutput``, its ``regime`` a
    :class:`~dpf_control.core.law.regime.Regime`). It re-acquires the path where the robot is
    when the robot was moved under it (:class:`~dpf_control.core.law.relocation.RelocationWatch`)
    and when told to (:meth:`relocate`).
    """

    config: ControllerConfig
    path: GeometricPath | None
    segment: int
    """Index of the path segment in use."""
    relocations: int
    """Times the path was re-acquired where the robot is."""
    relocation_reason: str
    """Why the last re-acquisition happened (for a log)."""

    def __init__(self, config: ControllerConfig | None = None) -> None: ...

    @staticmethod
    def lead_for(config: ControllerConfig) -> float:
        """Distance ahead of base_link of the point the law puts on the path (m)."""
        ...

    @property
    def lead(self) -> float:
        """:meth:`lead_for` of the configuration in use."""
        ...

    @property
    def speed_plan(self) -> SpeedPlan | None:
        """The speed plan in use (``None``: none)."""
        ...

    @property
    def plan_stale(self) -> bool:
        """The plan in use was made for other settings; :meth:`use_plan` takes the new one."""
        ...

    def configure(self, config: ControllerConfig, *, replan: bool = True) -> None:
        """Replace the configuration of the same mode's class; ``replan`` false keeps the
        plan in use until :meth:`use_plan`."""
        ...

    def set_path(self, path: GeometricPath, x_o: float, y_o: float, phi: float,
                 plan: PreparedPlan | None = None) -> None:
        """Take a new path up where the robot is (with its plan, made elsewhere, if given)."""
        ...

    def relocate(self, x_o: float, y_o: float, phi: float, reason: str = '') -> None:
        """Re-acquire the path where the robot is (the time since the last step was not
        controlled: the law's filters restart)."""
        ...

    def use_plan(self, prepared: PreparedPlan) -> bool:
        """Take a plan made elsewhere if it fits the path and settings in use."""
        ...

    def step(self, t: float, x_o: float, y_o: float, phi: float, v: float, w: float,
             v_desired: float, wheels: Wheels | None = None) -> ControlOutput:
        """Torques for the base_link pose ``(x_o, y_o, phi)``, speed ``v``, yaw rate ``w``;
        ``wheels``: the joint states of the step, if there are any (the protections of README
        "Traction, wind-up and the envelope" need them)."""
        ...

    def protection(self) -> Protection:
        """What the protections did in the last step (for ``~/state`` and ``/diagnostics``)."""
        ...

    def law_estimates(self) -> dict[str, float]:
        """The law's estimates by name (for ``~/state``; empty when it has none)."""
        ...


CLASSES: dict[str, type[PathController]] = {
    'path_following': Controller,
    'trajectory_tracking': Controller,
    'regulated_pure_pursuit': RegulatedPurePursuit,
    'stanley': Stanley,
    'mppi': Mppi,
}
"""The class that runs each mode."""


def controller_class(config: ControllerConfig) -> type[PathController]:
    """The class that runs ``config.mode``."""
    return CLASSES[config.mode]


def make_controller(config: ControllerConfig) -> PathController:
    """The controller of ``config.mode``."""
    return controller_class(config)(config)


def reconfigure(ctl: PathController, config: ControllerConfig, *,
                replan: bool = True) -> PathController:
    """``ctl`` reconfigured, or a new controller (without a path) when the mode's class differs.

    The caller gives a new controller its path again (``set_path`` needs the current pose).
    """
    if type(ctl) is controller_class(config):
        ctl.configure(config, replan=replan)
        return ctl
    return make_controller(config)


def reference_lead(config: ControllerConfig) -> float:
    """Distance ahead of base_link of the point the mode's law puts on the path (m)."""
    return controller_class(config).lead_for(config)
