"""What the controller and the simulator share as lifecycle nodes (``rclpy.lifecycle``).

:class:`ManagedNode` starts the node the unmanaged way (configure and activate at once, the
default) or leaves it ``unconfigured`` for a lifecycle manager (parameter ``managed``), and
keeps what ``configure`` creates (publishers, subscriptions, services, timers) so that
``cleanup`` destroys exactly that: :meth:`ManagedNode.configured` around the creation,
:meth:`ManagedNode.release_configured` to destroy it. The transitions out of ``active`` and
``inactive`` are the same for both nodes: ``deactivate`` holds (:meth:`ManagedNode.hold`),
``cleanup`` releases (:meth:`ManagedNode.release`), ``shutdown`` does both and an error
releases everything without holding (a subclass supplies ``hold`` and ``release``).

No service call ends the node: the callbacks of its services (rclpy's lifecycle and parameter
services, and those ``configure`` creates) are wrapped by
:func:`~dpf_control.ros.service_guard.guard_services` (a transition not valid in the current
state is refused, an exception is logged and answered with a failure).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from typing import Any

from rclpy.exceptions import ParameterException
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.service import Service
from rclpy.subscription import Subscription
from rclpy.timer import Timer

from dpf_control.core.param_spec import ParamSpec
from dpf_control.ros.ros_params import declare, unknown_overrides
from dpf_control.ros.service_guard import guard_service, guard_services


class ManagedNode(LifecycleNode):
    """A lifecycle node that tracks what its ``configure`` creates."""

    configure_error: str = ''
    """Why the last ``configure`` failed ('' if it did not); set by the subclass."""
    active: bool = False
    """In the lifecycle state ``active`` (set by the subclass's ``on_activate``)."""
    _starting: bool = False
    """Configuring itself at start (unmanaged): a failure is raised, not logged."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._configured: list[Any] = []
        guard_services(self)

    def declare_specs(self, specs: Iterable[ParamSpec]) -> None:
        """Declare the node's parameters (integer literals taken for doubles); an override of
        the wrong type or out of range destroys the node and raises ``ValueError`` with the
        reason; an override that names no parameter is warned about, naming the closest."""
        try:
            declare(self, specs)
        except ParameterException as err:
            self.destroy_node()
            raise ValueError(f'invalid parameters: {err}') from err
        for warning in unknown_overrides(self):
            self.get_logger().warning(warning)

    def configure_failed(self, error: str) -> TransitionCallbackReturn:
        """A failed ``configure``: ``error`` kept (:attr:`configure_error`) and logged (unless
        the node configures itself at start: :meth:`start` raises it)."""
        self.configure_error = error
        if not self._starting:
            self.get_logger().error(f'configure failed, still unconfigured: {error}')
        return TransitionCallbackReturn.FAILURE

    def start(self) -> None:
        """Unmanaged (``managed`` false): configure and activate now; a failed configure
        destroys the node and raises ``ValueError`` with the reason. Managed: stay
        ``unconfigured`` for a lifecycle manager."""
        if self.get_parameter('managed').value:
            self.get_logger().info('managed: unconfigured, waiting for a lifecycle manager '
                                   '(~/change_state: configure, activate)')
            return
        self._starting = True
        try:
            configured = self.trigger_configure() == TransitionCallbackReturn.SUCCESS
        finally:
            self._starting = False
        if not configured:
            error = self.configure_error or 'configure raised (see the log)'
            self.destroy_node()
            raise ValueError(error)
        self.trigger_activate()

    def _interfaces(self) -> list[Any]:
        """The node's publishers, subscriptions, services and timers (rclpy's own too)."""
        return [*self.publishers, *self.subscriptions, *self.services, *self.timers]

    @contextmanager
    def configured(self) -> Iterator[None]:
        """Everything created inside this block is destroyed by :meth:`release_configured`."""
        before = self._interfaces()
        try:
            yield
        finally:
            created = [e for e in self._interfaces() if e not in before]
            self._configured += created
            for entity in created:
                if isinstance(entity, Service):
                    guard_service(self, entity)

    def replace_configured(self, old: Any, new: Any) -> None:
        """``new`` (created outside :meth:`configured`) takes the place of ``old``, which the
        caller destroys: ``cleanup`` destroys ``new``."""
        self._configured = [new if e is old else e for e in self._configured]

    def release_configured(self) -> None:
        """Destroy what was created inside :meth:`configured`."""
        for entity in self._configured:
            if isinstance(entity, Timer):
                self.destroy_timer(entity)
            elif isinstance(entity, Subscription):
                self.destroy_subscription(entity)
            elif isinstance(entity, Service):
                self.destroy_service(entity)
            else:
                self.destroy_publisher(entity)
        self._configured = []

    def log_transition_error(self, state: LifecycleState) -> None:
        """``on_error``'s log line (rclpy swallows the exception of a transition)."""
        self.get_logger().error(f'a transition from {state.label} raised: everything '
                                'released, back to unconfigured')

    def hold(self) -> None:
        """Leave ``active`` (``deactivate``, ``shutdown``): the subclass stops its work."""
        self.active = False

    def release(self) -> None:
        """Destroy what ``configure`` created and forget it (``cleanup``, ``shutdown``)."""
        self.release_configured()

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.hold()
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.release()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """From any state: hold if active, then as ``cleanup``."""
        if self.active:
            self.hold()
        self.release()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """A transition raised: release everything and go back to unconfigured."""
        self.log_transition_error(state)
        self.active = False
        self.release()
        return TransitionCallbackReturn.SUCCESS
