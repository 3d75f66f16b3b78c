"""Node parameters as plain data: one :class:`ParamSpec` per parameter (no ROS here).

A node's table of specs is the one place that holds each parameter's default, range,
description and read-only flag. The nodes declare their parameters from it (the ROS
descriptors come from :func:`dpf_control.ros.rosutil.descriptor`, so rclpy itself refuses a
value of the wrong type, out of range or read-only), and the shipped YAML files are written
from it by :func:`yaml_text` (``make params``); a test fails when a shipped file and its
table disagree.

Ranges are intervals ``[low, high]``, or ``(low, high]`` when ``open_low`` (a value must be
above ``low``, e.g. a gain ``> 0``); an upper bound may be infinite (rclpy then accepts ``inf``
itself, as the bound's edge). ROS's ``FloatingPointRange`` and ``IntegerRange`` are closed, so
the descriptor holds ``[low, high]`` and the node's own validation refuses ``low`` itself
where the bound is open. rclpy accepts a double within a relative ``1e-6`` of either bound
(``Node.PARAM_REL_TOL``), so a value just beyond a bound passes rclpy's check: the node's own
validation still refuses it. Float ranges have no step (rclpy's step check is relative to the
value, so it would accept almost anything far from zero).

One source of validation: the core's parameter dataclasses (the law's gains, the robust laws,
the velocity peers, the diagnostics thresholds) declare each field's range and description
with :func:`spec_field`; their ``__post_init__`` checks them with :func:`check_fields`, and
the nodes' tables are made from the same fields with :func:`field_specs`. So a range is
written once, and a scenario file or a sweep is refused what the node refuses.

``make params`` (:mod:`dpf_control.tools.params`) rewrites ``config/controller.yaml`` and
``config/sim.yaml`` from the tables (:func:`dpf_control.core.nodes.shipped.shipped_files`).
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, fields
from typing import Any, NamedTuple

Value = bool | int | float | str | list[float] | list[str]
INDENT = 2
WIDTH = 99


@dataclass(frozen=True)
class ParamSpec:
    """One node parameter: ``name`` (dotted for groups), its ``default`` (which also fixes its
    type), a ``description`` with the unit, an optional closed range ``[low, high]`` (numbers
    only), the allowed ``choices`` (strings only; checked by the node, listed in the
    descriptor's constraints), ``read_only`` (fixed once the node is created) and ``section``,
    a heading written above it in the YAML file."""

    name: str
    default: Value
    description: str
    low: float | None = None
    high: float | None = None
    read_only: bool = False
    choices: tuple[str, ...] = ()
    section: str = ''
    open_low: bool = False
    """Values must be above ``low`` (``low`` itself refused by the node, not by rclpy)."""

    def __post_init__(self) -> None:
        if (self.low is None) != (self.high is None):
            raise ValueError(f'{self.name}: give both bounds of the range or neither')
        if self.open_low and self.low is None:
            raise ValueError(f'{self.name}: an open low bound needs a range')
        if self.low is not None:
            if isinstance(self.default, bool) or not isinstance(self.default, (int, float)):
                raise ValueError(f'{self.name}: a range needs a numeric default')
            assert self.high is not None
            if not (math.isfinite(self.low) and self.low <= self.default <= self.high) or (
                    self.open_low and self.default == self.low):
                raise ValueError(f'{self.name}: default {self.default} outside the range '
                                 f'{self.constraints} (the low bound finite)')
        if self.choices and self.default not in self.choices:
            raise ValueError(f'{self.name}: default {self.default!r} not in {self.choices}')

    @property
    def constraints(self) -> str:
        """The constraints in words (the descriptor's ``additional_constraints``)."""
        parts = []
        if self.low is not None:
            assert self.high is not None
            parts.append(interval(self.low, self.high, self.open_low))
        if self.choices:
            parts.append('one of ' + ', '.join(self.choices))
        if self.read_only:
            parts.append('read-only')
        return '; '.join(parts)


def interval(low: float, high: float, open_low: bool = False) -> str:
    """``[low, high]`` or ``(low, high]`` in words (``[0, 10000]``, ``(0, .inf]``)."""
    return f'{"(" if open_low else "["}{_bound(low)}, {_bound(high)}]'


def check_number(value: Any, name: str, low: float | None, high: float | None,
                 open_low: bool = False) -> float:
    """``float(value)`` if it is a number within the range (a bound ``None``: none on that
    side), else ``ValueError`` (``<name> must be in <range>, got <value>``; a ``bool`` is no
    number)."""
    low = -math.inf if low is None else low
    high = math.inf if high is None else high
    if isinstance(value, bool):
        raise ValueError(f'{name} must be a number, got {value!r}')
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be a number, got {value!r}') from None
    if not ((low < out if open_low else low <= out) and out <= high):   # False for NaN
        raise ValueError(f'{name} must be in {interval(low, high, open_low)}, got {value!r}')
    return out


# --- fields of the core's parameter dataclasses -----------------------------------------------

class FieldSpec(NamedTuple):
    """What :func:`spec_field` puts in a dataclass field's metadata."""

    description: str
    low: float | None = None
    high: float | None = None
    open_low: bool = False


_SPEC = 'dpf_spec'


def spec_field(default: Any, description: str, low: float | None = None,
               high: float | None = None, *, open_low: bool = False) -> Any:
    """A dataclass field with its description and range (numbers; ``None``: no range)."""
    return field(default=default,
                 metadata={_SPEC: FieldSpec(description, low, high, open_low)})


def check_fields(obj: Any, label: str = '') -> None:
    """Check each ranged field of the frozen dataclass ``obj`` and store it as a float, or as
    an ``int`` where the default is one (then a whole number is required); ``label`` goes
    before the field's name in the message (``'gain '``, ``'law.'``)."""
    for f in fields(obj):
        spec = f.metadata.get(_SPEC)
        if spec is None or spec.low is None:
            continue
        name, raw = f'{label}{f.name}', getattr(obj, f.name)
        value: float = check_number(raw, name, spec.low, spec.high, spec.open_low)
        if isinstance(f.default, int) and not isinstance(f.default, bool):
            if not value.is_integer():
                raise ValueError(f'{name} must be a whole number, got {raw!r}')
            value = int(value)
        object.__setattr__(obj, f.name, value)


def field_specs(obj: Any, prefix: str = '', **options: Any) -> tuple[ParamSpec, ...]:
    """The node parameters of the dataclass instance ``obj``'s fields that have a spec:
    named ``prefix + field``, its value the default; ``options`` for every spec
    (``read_only``, ...)."""
    out = []
    for f in fields(obj):
        spec = f.metadata.get(_SPEC)
        if spec is not None:
            out.append(ParamSpec(f'{prefix}{f.name}', getattr(obj, f.name), spec.description,
                                 spec.low, spec.high, open_low=spec.open_low, **options))
    return tuple(out)


def defaults(specs: Iterable[ParamSpec]) -> dict[str, Value]:
    """``{name: default}``."""
    return {s.name: s.default for s in specs}


def table(specs: Sequence[ParamSpec]) -> dict[str, ParamSpec]:
    """``{name: spec}``; a ``ValueError`` for a name given twice."""
    out: dict[str, ParamSpec] = {}
    for spec in specs:
        if spec.name in out:
            raise ValueError(f'parameter {spec.name} specified twice')
        out[spec.name] = spec
    return out


# --- YAML --------------------------------------------------------------------------------------

def _number(value: float) -> str:
    """A float as YAML that every reader takes for a float (``1.0e-05``, not ``1e-05``)."""
    if math.isinf(value):
        return '.inf' if value > 0 else '-.inf'
    text = repr(float(value))
    if 'e' in text and '.' not in text.split('e')[0]:
        mantissa, exponent = text.split('e')
        text = f'{mantissa}.0e{exponent}'
    return text


def _bound(value: float) -> str:
    """A bound in words: ``0``, ``0.05``, ``10000``, ``1e+09``, ``.inf``."""
    if math.isinf(value):
        return '.inf' if value > 0 else '-.inf'
    if float(value).is_integer() and abs(value) < 1e7:
        return str(int(value))
    return f'{value:g}'


def _scalar(value: Value) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return _number(value)
    if isinstance(value, str):
        return "'" + value.replace("'", "''") + "'"
    return '[' + ', '.join(_scalar(v) for v in value) + ']'


def _comment(text: str, indent: int) -> list[str]:
    prefix = ' ' * indent + '# '
    return textwrap.wrap(text, WIDTH - len(prefix), initial_indent=prefix,
                         subsequent_indent=prefix, break_on_hyphens=False)


def yaml_text(node: str, specs: Sequence[ParamSpec], header: Sequence[str] = (),
              nested: bool = False) -> str:
    """The parameter file of ``node``: ``/**/<node>: ros__parameters:`` (the node in any
    namespace, so ``-r __ns:=/r1`` keeps the file's values) with every spec's default,
    each under a comment with its description and constraints (``header``: comment lines
    at the top). ``nested`` writes ``a.b`` as ``b`` under ``a:`` (one level)."""
    lines = [f'# {h}'.rstrip() for h in header]
    lines += [f'/**/{node}:', ' ' * INDENT + 'ros__parameters:']
    base = 2 * INDENT
    group = None
    for spec in specs:
        key, indent = spec.name, base
        if nested and '.' in spec.name:
            head, key = spec.name.split('.', 1)
            if head != group:
                lines += _comment(spec.section, base) if spec.section else []
                lines.append(' ' * base + f'{head}:')
                group = head
            indent = base + INDENT
        else:
            group = None
            lines += _comment(spec.section, base) if spec.section else []
        note = spec.description + (f'; {spec.constraints}' if spec.constraints else '')
        lines += _comment(note, indent)
        lines.append(' ' * indent + f'{key}: {_scalar(spec.default)}')
    return '\n'.join(lines) + '\n'
