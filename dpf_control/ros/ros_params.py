"""ROS parameter descriptors from :class:`~dpf_control.core.param_spec.ParamSpec` tables.

A descriptor carries the spec's description, its range (``FloatingPointRange`` for doubles,
``IntegerRange`` with step 1 for integers), the choices and open bounds in
``additional_constraints`` and ``read_only``: rclpy refuses a value of another type, out of
range or for a read-only parameter before any callback of the node sees it (and at
declaration, so a bad override fails the node's construction with
``rclpy.exceptions.ParameterException``).
"""

from __future__ import annotations

from collections.abc import Iterable

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node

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


def declare(node: Node, specs: Iterable[ParamSpec]) -> None:
    """Declare every spec on ``node`` with its default and descriptor (overrides applied)."""
    node.declare_parameters('', [(s.name, s.default, descriptor(s)) for s in specs])


def parameter_help(specs: Iterable[ParamSpec]) -> str:
    """The parameters for ``--help``: one line each, with default, description, constraints."""
    lines = ['parameters:']
    for spec in specs:
        extra = f'; {spec.constraints}' if spec.constraints else ''
        lines.append(f'  {spec.name} (default {spec.default!r}): {spec.description}{extra}')
    return '\n'.join(lines)
