"""Service callbacks that cannot end a node: every service answers, whatever it is asked.

rclpy's own services raise out of the executor on some requests, which ends the spin loop and
so the node's process: ``~/change_state`` with a transition id that is not registered in the
current state (``Transition is not registered``; the same transition by label is refused
cleanly), and ``~/set_parameters``/``~/set_parameters_atomically`` with a parameter type that
is not one of ``rcl_interfaces/ParameterType`` (``ValueError`` in
``Parameter.from_parameter_msg``). :func:`guard_services` wraps the callbacks of a node's
services so that

- ``~/change_state`` refuses a transition that is not available from the current state, by id
  or by label, with a warning naming it and the valid ones (``success: false``);
- ``~/set_parameters`` answers each parameter on its own (as rclpy does), a parameter of an
  unknown type or without a name refused with the reason, and ``~/set_parameters_atomically``
  refuses the whole set for one such parameter;
- any other exception in any service callback is logged (throttled, :func:`rosutil.guarded`)
  and answered with a failed response (``success: false`` where the response has it, an
  unsuccessful ``SetParametersResult`` per parameter, else an empty response).
"""

from __future__ import annotations

from typing import Any

from lifecycle_msgs.srv import ChangeState
from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from rclpy.parameter import Parameter
from rclpy.service import Service

from dpf_control.core.nodes.throttle import Throttle
from dpf_control.ros.rosutil import guarded

LOG_THROTTLE = 1.0
"""Least wall seconds between two warnings about the same refused transition."""

_GUARDED = '_dpf_service_guarded'   # marks a callback already wrapped


def unreadable(param: Any) -> str:
    """Why an ``rcl_interfaces/Parameter`` message cannot be set ('' if it can): a type that is
    not a ``ParameterType``, or no name (rclpy's check of undeclared names lets ``''`` pass,
    and the node would gain a parameter without a name)."""
    if not param.name:
        return 'refused: a parameter without a name'
    try:
        Parameter.Type(param.value.type)
    except ValueError:
        return (f'refused: parameter type {param.value.type} of {param.name!r} is not an '
                'rcl_interfaces/ParameterType (0-9)')
    return ''


def failed_response(srv_type: Any, request: Any, reason: str) -> Any:
    """A response of ``srv_type`` that says the request failed, with ``reason`` where the
    response has room for one."""
    response = srv_type.Response()
    if srv_type is SetParameters:
        response.results = [SetParametersResult(successful=False, reason=reason)
                            for _ in request.parameters]
    elif srv_type is SetParametersAtomically:
        response.result = SetParametersResult(successful=False, reason=reason)
    else:
        if hasattr(response, 'success'):
            response.success = False
        if hasattr(response, 'message'):
            response.message = reason
    return response


def _transition_label(node: Any, transition_id: int) -> str:
    for entry in node._state_machine.transition_graph:
        if entry[0] == transition_id:
            return str(entry[1])
    return 'no such transition'


def _checked_change_state(node: Any, original: Any) -> Any:
    """``~/change_state`` refusing a transition not available from the current state."""

    throttle = Throttle(LOG_THROTTLE)

    def change_state(request: ChangeState.Request, response: ChangeState.Response) -> Any:
        transition = request.transition
        machine = node._state_machine
        available = [(entry[0], str(entry[1])) for entry in machine.available_transitions]
        if transition.label:
            ok = any(label == transition.label for _, label in available)
            what = repr(transition.label)
        else:
            ok = any(tid == transition.id for tid, _ in available)
            what = f'{transition.id} ({_transition_label(node, transition.id)})'
        if ok:
            return original(request, response)
        state = machine.current_state[1]
        if throttle.ready(f'{state} {what}'):
            valid = ', '.join(f'{label} ({tid})' for tid, label in available) or 'none'
            node.get_logger().warning(f'~/change_state: transition {what} refused: not valid '
                                      f'from {state} (valid: {valid})')
        response.success = False
        return response

    change_state.__name__ = 'change_state'
    return change_state


def _each_parameter(node: Any, original: Any) -> Any:
    """``~/set_parameters``: each parameter set on its own, a failure refusing only it."""

    def set_parameter(param: Any) -> Any:
        return original(SetParameters.Request(parameters=[param]),
                        SetParameters.Response()).results[0]

    safe = guarded(node, set_parameter)

    def one(param: Any) -> Any:
        why = unreadable(param)
        if why:
            return SetParametersResult(successful=False, reason=why)
        return safe(param) or SetParametersResult(
            successful=False, reason='refused: setting it failed (see the log)')

    def set_parameters(request: Any, response: Any) -> Any:
        response.results = [one(param) for param in request.parameters]
        return response

    set_parameters.__name__ = 'set_parameters'
    return set_parameters


def _all_parameters(original: Any) -> Any:
    """``~/set_parameters_atomically``: refused at once for a parameter of an unknown type."""

    def set_parameters_atomically(request: Any, response: Any) -> Any:
        for param in request.parameters:
            why = unreadable(param)
            if why:
                response.result = SetParametersResult(successful=False, reason=why)
                return response
        return original(request, response)

    set_parameters_atomically.__name__ = 'set_parameters_atomically'
    return set_parameters_atomically


def guard_service(node: Any, service: Service) -> None:
    """Wrap ``service``'s callback as the module docstring says (once)."""
    callback = service.callback
    if getattr(callback, _GUARDED, False):
        return
    srv_type = service.srv_type
    if srv_type is ChangeState:
        callback = _checked_change_state(node, callback)
    elif srv_type is SetParameters:
        callback = _each_parameter(node, callback)
    elif srv_type is SetParametersAtomically:
        callback = _all_parameters(callback)

    def failed(request: Any, response: Any) -> Any:
        return failed_response(srv_type, request, 'refused: the request failed (see the log)')

    wrapped = guarded(node, callback, failed)
    setattr(wrapped, _GUARDED, True)
    service.callback = wrapped


def guard_services(node: Any) -> None:
    """Guard every service ``node`` has now (rclpy's parameter and lifecycle services, the
    node's own)."""
    for service in list(node.services):
        guard_service(node, service)
