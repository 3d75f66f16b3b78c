"""One source of validation: a parameter dataclass refuses exactly what its fields' specs (the
nodes' parameter ranges) refuse, and the nodes' tables are made of those specs."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from dpf_control.core.law.controller import ControllerConfig, Gains
from dpf_control.core.law.robust import LawConfig
from dpf_control.core.nodes.controller_params import SPEC_TABLE
from dpf_control.core.nodes.diagnostics import Thresholds
from dpf_control.core.param_spec import ParamSpec, check_number, field_specs, interval
from dpf_control.core.peers.velocity_params import (
    MppiParams,
    PurePursuitParams,
    StanleyParams,
    WheelPIParams,
)

SAMPLES = [(Gains(), '', 'gain '), (LawConfig(), 'law.', 'law.'),
           (Thresholds(), 'diagnostics.', 'diagnostics.'), (ControllerConfig(), '', ''),
           (PurePursuitParams(), 'rpp.', ''), (StanleyParams(), 'stanley.', ''),
           (WheelPIParams(), 'wheel_pi.', ''), (MppiParams(), 'mppi.', '')]
CASES = [(obj, prefix, label, spec) for obj, prefix, label in SAMPLES
         for spec in field_specs(obj, prefix) if spec.low is not None]


def _field(spec: ParamSpec, prefix: str) -> str:
    return spec.name[len(prefix):]


@pytest.mark.parametrize('obj, prefix, label, spec', CASES,
                         ids=[case[3].name for case in CASES])
def test_the_dataclass_refuses_what_the_range_refuses(obj, prefix, label, spec) -> None:
    name = _field(spec, prefix)
    low, high = spec.low, spec.high
    step = max(1.0, abs(low), abs(high) if math.isfinite(high) else 0.0) * 1e-9
    refused = [low - step, math.nan, -math.inf, True]
    if spec.open_low:
        refused.append(low)
    if math.isfinite(high):
        refused += [high + step, math.inf]
    for value in refused:
        with pytest.raises(ValueError, match=f'{label}{name} must be '):
            replace(obj, **{name: value})
    for value in [v for v in (low + step, high if math.isfinite(high) else 1e300)
                  if v != low or not spec.open_low]:
        try:
            assert getattr(replace(obj, **{name: value}), name) == value
        except ValueError as err:     # a check across fields (min <= max, L = -d, ...)
            assert f'{label}{name} must be in' not in str(err)


def test_the_node_tables_are_the_fields_specs() -> None:
    for obj, prefix, _ in SAMPLES:
        for spec in field_specs(obj, prefix):
            node = SPEC_TABLE[spec.name]
            assert (node.default, node.low, node.high, node.open_low, node.description) == (
                spec.default, spec.low, spec.high, spec.open_low, spec.description), spec.name


def test_range_words_and_checks() -> None:
    assert interval(0.0, 1e4, open_low=True) == '(0, 10000]'
    assert interval(1e-12, math.inf) == '[1e-12, .inf]'
    assert check_number('2.5', 'x', 0.0, 3.0) == 2.5
    assert check_number(math.inf, 'x', 0.0, math.inf, open_low=True) == math.inf
    with pytest.raises(ValueError, match=r"^x must be in \(0, 3\], got 0$"):
        check_number(0, 'x', 0.0, 3.0, open_low=True)
    with pytest.raises(ValueError, match=r"^x must be a number, got 'a'$"):
        check_number('a', 'x', 0.0, 3.0)
    with pytest.raises(ValueError, match='an open low bound needs a range'):
        ParamSpec('x', 1.0, 'x', open_low=True)
    with pytest.raises(ValueError, match=r'default 0.0 outside the range \(0, 1\]'):
        ParamSpec('x', 0.0, 'x', 0.0, 1.0, open_low=True)
