"""No service call of any kind ends a node: lifecycle transitions that are not valid in the
current state (by id), the parameter services with arguments rclpy cannot read, ``~/reset``.

A callback that raises escapes from the executor's ``spin_once`` (here: into the test; in
``dpf_controller``/``dpf_simulator``: out of their spin loop, ending the process). Each call is
made from a client node in the same process and must be answered.
"""

from __future__ import annotations

import pytest
import rclpy
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetAvailableStates, GetAvailableTransitions, GetState
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import (
    DescribeParameters,
    GetParameters,
    GetParameterTypes,
    ListParameters,
    SetParameters,
    SetParametersAtomically,
)
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from dpf_control.ros.controller_node import ControllerNode
from dpf_control.ros.rosutil import make_executor, spin_until
from dpf_control.ros.simulator_node import SimulatorNode

pytestmark = pytest.mark.ros

WAIT = 10.0
NODES = {'dpf_controller': ControllerNode, 'dpf_simulator': SimulatorNode}


class Caller:
    """Calls the services of one node (``/<name>/...``) and returns the response."""

    def __init__(self, context: rclpy.Context, executor, name: str) -> None:
        self.executor = executor
        self.name = name
        self.node = rclpy.create_node(f'caller_of_{name}', context=context)
        executor.add_node(self.node)
        self._clients: dict[str, object] = {}

    def __call__(self, srv_type, service: str, request):
        client = self._clients.get(service)
        if client is None:
            client = self.node.create_client(srv_type, f'/{self.name}/{service}')
            assert spin_until(self.executor, client.service_is_ready, WAIT), service
            self._clients[service] = client
        future = client.call_async(request)   # a raising callback raises out of spin_once
        assert spin_until(self.executor, future.done, WAIT), f'{service} unanswered'
        return future.result()

    def change(self, *, transition_id: int = 0, label: str = '') -> bool:
        request = ChangeState.Request(transition=Transition(id=transition_id, label=label))
        return self(ChangeState, 'change_state', request).success

    def state(self) -> str:
        return self(GetState, 'get_state', GetState.Request()).current_state.label


def managed(context, executor, name: str) -> tuple[object, Caller]:
    node = NODES[name](context=context, parameter_overrides=[Parameter('managed', value=True)])
    executor.add_node(node)
    return node, Caller(context, executor, name)


# transition ids not registered from the state (Transition.msg numbers them)
INVALID_IDS = {
    'unconfigured': (Transition.TRANSITION_ACTIVATE, Transition.TRANSITION_DEACTIVATE,
                     Transition.TRANSITION_CLEANUP, Transition.TRANSITION_ACTIVE_SHUTDOWN,
                     Transition.TRANSITION_ON_CONFIGURE_SUCCESS, 99, 255),
    'inactive': (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_DEACTIVATE,
                 Transition.TRANSITION_UNCONFIGURED_SHUTDOWN, 99),
    'active': (Transition.TRANSITION_ACTIVATE, Transition.TRANSITION_CONFIGURE,
               Transition.TRANSITION_CLEANUP, Transition.TRANSITION_INACTIVE_SHUTDOWN, 99),
}


@pytest.mark.parametrize('kind', ['events', 'single'])
@pytest.mark.parametrize('name', sorted(NODES))
def test_a_transition_id_not_valid_in_the_state_is_refused(ros_context, name, kind,
                                                           capfd) -> None:
    executor = make_executor(ros_context, kind)
    try:
        _node, call = managed(ros_context, executor, name)
        for state, step in (('unconfigured', 'configure'), ('inactive', 'activate'),
                            ('active', None)):
            assert call.state() == state
            for transition_id in INVALID_IDS[state]:
                assert call.change(transition_id=transition_id) is False, (state, transition_id)
                assert call.state() == state
            if step is not None:
                assert call.change(label=step) is True
        # the refusals are logged (as 'transition 3 (activate) refused: not valid from
        # active'), but where rcutils writes depends on what set up logging before in this
        # process, so only the absence of rclpy's own failure is read from stderr
        err = capfd.readouterr().err
        assert 'Transition is not registered' not in err
        # valid ids still work
        assert call.change(transition_id=Transition.TRANSITION_DEACTIVATE) is True
        assert call.change(transition_id=Transition.TRANSITION_CLEANUP) is True
        assert call.state() == 'unconfigured'
        assert call.change(label='no such transition') is False
    finally:
        for n in list(executor.get_nodes()):
            executor.remove_node(n)
            n.destroy_node()
        executor.shutdown(timeout_sec=1.0)


def _param(name: str, type_: int, **value) -> ParameterMsg:
    return ParameterMsg(name=name, value=ParameterValue(type=type_, **value))


@pytest.mark.parametrize('name', sorted(NODES))
def test_the_parameter_services_answer_odd_arguments(ros_context, executor, name) -> None:
    node, call = managed(ros_context, executor, name)
    assert call.change(label='configure') and call.change(label='activate')
    a_double = 'k_p' if name == 'dpf_controller' else 'real_time_factor'
    before = node.get_parameter(a_double).value
    odd = [
        _param(a_double, 99),                                   # no such parameter type
        _param(a_double, 255, double_value=2.0),
        _param(a_double, ParameterType.PARAMETER_NOT_SET),      # undeclare it
        _param(a_double, ParameterType.PARAMETER_STRING, string_value='fast'),
        _param(a_double, ParameterType.PARAMETER_DOUBLE, double_value=float('nan')),
        _param(a_double, ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[1.0]),
        _param('', ParameterType.PARAMETER_DOUBLE, double_value=1.0),
        _param('no.such.parameter', ParameterType.PARAMETER_BOOL, bool_value=True),
        _param('managed', ParameterType.PARAMETER_BOOL, bool_value=False),   # read-only
    ]
    response = call(SetParameters, 'set_parameters', SetParameters.Request(parameters=odd))
    assert len(response.results) == len(odd)
    assert not any(r.successful for r in response.results)
    assert 'parameter type 99' in response.results[0].reason
    for param in odd:
        response = call(SetParametersAtomically, 'set_parameters_atomically',
                        SetParametersAtomically.Request(parameters=[param, odd[0]]))
        assert response.result.successful is False
    assert node.get_parameter(a_double).value == before
    names = ['', 'no.such.parameter', a_double, '\u00e9' * 300]
    assert call(GetParameters, 'get_parameters', GetParameters.Request(names=names)) is not None
    assert call(DescribeParameters, 'describe_parameters',
                DescribeParameters.Request(names=names)) is not None
    assert call(GetParameterTypes, 'get_parameter_types',
                GetParameterTypes.Request(names=names)) is not None
    for prefixes, depth in (([], 0), (['', '.', '..', 'robot.'], 2**64 - 1), (['x' * 1000], 1)):
        assert call(ListParameters, 'list_parameters',
                    ListParameters.Request(prefixes=prefixes, depth=depth)) is not None
    for srv, service in ((GetAvailableStates, 'get_available_states'),
                         (GetAvailableTransitions, 'get_available_transitions'),
                         (GetAvailableTransitions, 'get_transition_graph')):
        assert call(srv, service, srv.Request()) is not None
    assert call.state() == 'active'
    assert call(SetParameters, 'set_parameters', SetParameters.Request(parameters=[
        _param(a_double, ParameterType.PARAMETER_DOUBLE, double_value=2.0)])).results[0].successful
    assert node.get_parameter(a_double).value == 2.0


def test_reset_is_answered_in_every_state(ros_context, executor) -> None:
    node, call = managed(ros_context, executor, 'dpf_simulator')
    assert call.change(label='configure')
    for label in ('activate', 'deactivate', 'activate'):
        response = call(Trigger, 'reset', Trigger.Request())
        assert response.success, response.message
        assert call.change(label=label)
    assert call(Trigger, 'reset', Trigger.Request()).success
    assert call.state() == 'active' and node.active
