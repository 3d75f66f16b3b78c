"""One constructor for every ``mode`` of ``dpf_controller`` (pure core, no ROS).

``path_following`` and ``trajectory_tracking`` are the dynamic laws of
:class:`~dpf_control.core.law.controller.Controller`; ``regulated_pure_pursuit`` and ``stanley``
are the velocity-level peers (:mod:`dpf_control.core.peers.pure_pursuit`,
:mod:`dpf_control.core.peers.stanley`) behind a wheel PI loop, and so is ``mppi`` (Nav2's MPPI,
:mod:`dpf_control.core.peers.mppi`). All share ``configure``,
``set_path`` and ``step``.
"""

from __future__ import annotations

from dpf_control.core.law.controller import Controller, ControllerConfig
from dpf_control.core.peers.mppi import Mppi
from dpf_control.core.peers.pure_pursuit import RegulatedPurePursuit
from dpf_control.core.peers.stanley import Stanley
from dpf_control.core.peers.velocity import VelocityController

AnyController = Controller | VelocityController

_CLASSES: dict[str, type[VelocityController]] = {
    'regulated_pure_pursuit': RegulatedPurePursuit,
    'stanley': Stanley,
    'mppi': Mppi,
}


def make_controller(config: ControllerConfig) -> AnyController:
    """The controller of ``config.mode``."""
    return controller_class(config)(config)  # type: ignore[arg-type]


def controller_class(config: ControllerConfig) -> type[AnyController]:
    """The class that runs ``config.mode``."""
    return _CLASSES.get(config.mode, Controller)


def reconfigure(ctl: AnyController, config: ControllerConfig) -> AnyController:
    """``ctl`` reconfigured, or a new controller (without a path) when the mode's class differs.

    The caller gives a new controller its path again (``set_path`` needs the current pose).
    """
    if type(ctl) is controller_class(config):
        ctl.configure(config)  # type: ignore[arg-type]
        return ctl
    return make_controller(config)


def reference_lead(config: ControllerConfig) -> float:
    """Distance ahead of base_link of the point the mode's law puts on the path (m)."""
    if controller_class(config) in (RegulatedPurePursuit, Mppi):
        return 0.0
    return config.model.d + config.L
