"""ROS parameter descriptors from :class:`~dpf_control.core.param_spec.ParamSpec` tables.

A descriptor carries the spec's description, its range (``FloatingPointRange`` for doubles,
``IntegerRange`` with step 1 for integers), the choices and open bounds in
``additional_constraints`` and ``read_only``: rclpy refuses a value of another type, out of
range or for a read-only parameter before any callback of the node sees it (and at
declaration, so a bad override fails the node's construction with
``rclpy.exceptions.ParameterException``).

Integer literals for double parameters are taken as doubles (:func:`widened`): ``-p
real_time_factor:=4``, ``initial_pose:=[1, 2, 0]`` or ``real_time_factor: 4`` in a parameter
file arrive typed as integers (rcl types a literal by its spelling), and a statically typed
double parameter would refuse them. :func:`declare` converts the overrides before declaring
and registers a pre-set callback that converts the values of ``set_parameters`` (and of the
parameter services) before rclpy checks their type. :func:`unknown_overrides` names the
overrides that match no declared parameter (a misspelt ``-p k_pp:=1.0``), with the closest
known name.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

from dpf_control.core.param_spec import ParamSpec


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """The ROS descriptor of ``spec`` (see the module docstring)."""
    out = ParameterDescriptor(description=spec.description, read_only=spec.read_only,
                              additional_constraints=spec.constraints)
    if spec.low is not None:
        assert spec.high is not None
        if isinstance(spec.default, int):
            out.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high),
                                              step=1)]
        else:
            out.floating_point_range = [FloatingPointRange(
                from_value=float(spec.low), to_value=float(spec.high), step=0.0)]
    return out


def _float_list(value: object) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, float) for v in value)


def widened(param: Parameter, default: object) -> Parameter:
    """``param`` as a double (array) where the parameter's ``default`` is one and ``param``
    is an integer (array), else ``param`` itself: ``4`` is taken for ``4.0``."""
    if isinstance(default, float) and param.type_ == Parameter.Type.INTEGER:
        return Parameter(param.name, Parameter.Type.DOUBLE, float(param.value))
    if _float_list(default) and param.type_ == Parameter.Type.INTEGER_ARRAY:
        return Parameter(param.name, Parameter.Type.DOUBLE_ARRAY,
                         [float(v) for v in param.value])
    return param


def declare(node: Node, specs: Iterable[ParamSpec]) -> None:
    """Declare every spec on ``node`` with its default and descriptor (overrides applied,
    integer literals for doubles widened, now and in later ``set_parameters``)."""
    specs = list(specs)
    defaults = {s.name: s.default for s in specs}
    overrides = node._parameter_overrides   # rclpy's: the -p, --params-file and kwarg values
    for name, param in list(overrides.items()):
        if name in defaults:
            overrides[name] = widened(param, defaults[name])
    node.declare_parameters('', [(s.name, s.default, descriptor(s)) for s in specs])

    def widen(params: list[Parameter]) -> list[Parameter]:
        return [widened(p, defaults[p.name]) if p.name in defaults else p for p in params]

    node.add_pre_set_parameters_callback(widen)


def unknown_overrides(node: Node) -> list[str]:
    """A warning for each parameter given to ``node`` (``-p``, a parameter file) that it
    does not have, naming the closest parameter it has; QoS overrides are left out."""
    known = sorted(node._parameters)
    out = []
    for name in sorted(node._parameter_overrides):
        if node.has_parameter(name) or name.startswith('qos_overrides.'):
            continue
        close = difflib.get_close_matches(name, known, n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ''
        out.append(f"parameter '{name}' is not a parameter of {node.get_name()}: "
                   f'ignored{hint}')
    return out


def parameter_help(specs: Iterable[ParamSpec]) -> str:
    """The parameters for ``--help``: one line each, with default, description, constraints."""
    lines = ['parameters:']
    for spec in specs:
        extra = f'; {spec.constraints}' if spec.constraints else ''
        lines.append(f'  {spec.name} (default {spec.default!r}): {spec.description}{extra}')
    return '\n'.join(lines)
