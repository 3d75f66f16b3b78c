"""The controller node's ``~/state`` as numbers: field names, codes, encoding (no ROS).

``~/state`` is a ``std_msgs/Float64MultiArray`` published every ``state_decimation``-th
control step. Its layout has one dimension whose ``label`` names the fields, comma-separated
(``size`` = ``stride`` = the number of fields), and ``data`` holds one number per field in
that order::

    layout.dim = [{label: "t,mode,regime,segment,h1,...", size: N, stride: N}]
    data = [12.34, 0.0, 0.0, 2.0, 0.0031, ...]

so any reader finds a field by its name (:func:`parse_label`), and fields can be added
without breaking readers. No NaN or inf is published: a field without a finite value (``det_phi``
of the velocity laws, ``h1`` of a singular step) is left out of that message. The fixed fields
(:data:`STATE_FIELDS`), first and in this order:

==================  ==========================================================================
``t``               stamp of the odometry answered (s; sim time for the simulator)
``mode``            index of the controller's ``mode`` in :data:`MODES`
``regime``          index of the regime in :data:`REGIMES` (-1: one not listed)
``segment``         path segment in use (-1: none)
``h1``              signed distance of the look-ahead point to the path (m; tracking: error)
``h1_dot``          its rate (m/s)
``speed_error``     speed reference minus actual speed (m/s)
``det_phi``         determinant of the decoupling matrix in use (absent for the velocity laws)
``saturated``       1 when the torques were scaled to ``torque_limit``, else 0
``finished``        1 when at rest at the end of the path, else 0
``law``             index of the control ``law`` in :data:`LAWS`
``tau_r``           right wheel torque sent (N m)
``tau_l``           left wheel torque sent (N m)
``desired_speed``   the desired speed in use (m/s)
==================  ==========================================================================

Then the law's estimates and their bounds, by the names of
:meth:`dpf_control.core.law.controller.Controller.law_estimates` (``theta.m_c``, ``theta.m_c.min``,
..., ``dob.h1``, ``dob.v``, ``integral.h1``, ``integral.v``); the velocity laws have none.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from dpf_control.core.law.controller import MODES as _TYPE_MODES
from dpf_control.core.law.controller import VELOCITY_MODES
from dpf_control.core.law.robust import LAWS

STATE_FIELDS: tuple[str, ...] = (
    't', 'mode', 'regime', 'segment', 'h1', 'h1_dot', 'speed_error', 'det_phi', 'saturated',
    'finished', 'law', 'tau_r', 'tau_l', 'desired_speed',
)
"""The fields every ``~/state`` message starts with, in this order."""

MODES: tuple[str, ...] = _TYPE_MODES + VELOCITY_MODES
"""``mode`` codes: the index of the mode in this tuple."""

REGIMES: tuple[str, ...] = (
    'follow', 'align', 'tracking', 'idle', 'singular', 'invalid', 'finished', 'goal', 'rotate',
    'pursuit', 'stanley', 'mppi', 'brake',
)
"""``regime`` codes: the index of the regime in this tuple (-1 for another)."""

__all__ = ['LAWS', 'MODES', 'REGIMES', 'STATE_FIELDS', 'decode', 'encode', 'label',
           'parse_label']


def code(name: str, names: Sequence[str]) -> float:
    """The index of ``name`` in ``names`` as a float, -1.0 if absent."""
    try:
        return float(names.index(name))
    except ValueError:
        return -1.0


def name_of(value: float, names: Sequence[str]) -> str:
    """The name a code stands for ('' for -1, NaN or out of range)."""
    if not math.isfinite(value):
        return ''
    i = int(value)
    return names[i] if i == value and 0 <= i < len(names) else ''


def encode(t: float, *, mode: str, regime: str, segment: int, h1: float, h1_dot: float,
           speed_error: float, det_phi: float, saturated: bool, finished: bool, law: str,
           tau_r: float, tau_l: float, desired_speed: float,
           estimates: Mapping[str, float] | None = None) -> tuple[tuple[str, ...], list[float]]:
    """The field names and the numbers of one state message (fixed fields, then estimates),
    the fields without a finite value left out."""
    values = [float(t), code(mode, MODES), code(regime, REGIMES), float(segment), float(h1),
              float(h1_dot), float(speed_error), float(det_phi), float(bool(saturated)),
              float(bool(finished)), code(law, LAWS), float(tau_r), float(tau_l),
              float(desired_speed)]
    extra = dict(estimates or {})
    pairs = [(n, v) for n, v in zip(STATE_FIELDS + tuple(extra),
                                    values + [float(v) for v in extra.values()], strict=True)
             if math.isfinite(v)]
    return tuple(n for n, _ in pairs), [v for _, v in pairs]


def label(names: Sequence[str]) -> str:
    """The layout label that names ``names`` (comma-separated)."""
    bad = [n for n in names if not n or ',' in n]
    if bad:
        raise ValueError(f'field names must be non-empty and without commas: {bad}')
    return ','.join(names)


def parse_label(text: str) -> tuple[str, ...]:
    """The field names of a layout label (inverse of :func:`label`)."""
    return tuple(text.split(',')) if text else ()


def decode(text: str, data: Sequence[float]) -> dict[str, float]:
    """``{field: value}`` of one message from its layout label and data.

    Raises:
        ValueError: The label does not name exactly one field per number.
    """
    names = parse_label(text)
    if len(names) != len(data):
        raise ValueError(f'the layout names {len(names)} fields for {len(data)} numbers')
    return {n: float(v) for n, v in zip(names, data, strict=True)}
