"""One code table of regimes: the scalar controller, the batch controller, ``~/state`` and the
README say the same number for the same regime."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from dpf_control.bags import controller_state
from dpf_control.core.law import batch_controller
from dpf_control.core.law.batch_controller import BatchController
from dpf_control.core.law.controller import Controller, ControllerConfig
from dpf_control.core.law.regime import LABELS, Regime
from dpf_control.core.paths.pathspec import parse_spec_text

README = Path(__file__).resolve().parent.parent / 'README.md'


def test_the_codes_are_the_wire_codes_users_have_in_bags() -> None:
    assert LABELS == controller_state.REGIMES
    for regime in Regime:
        assert controller_state.code(regime.label, controller_state.REGIMES) == regime
        assert controller_state.name_of(float(regime), controller_state.REGIMES) == regime.label
        assert Regime.from_label(regime.label) is regime
    with pytest.raises(ValueError, match='unknown regime'):
        Regime.from_label('cruise')


def test_the_readme_table_lists_every_code() -> None:
    row = next(line for line in README.read_text().splitlines() if line.startswith('| `regime`'))
    listed = dict((int(code), name) for code, name in re.findall(r'(\d+) `(\w+)`', row))
    assert listed == {int(r): r.label for r in Regime}


def test_the_batch_controller_reports_the_same_codes() -> None:
    assert (batch_controller.FOLLOW, batch_controller.ALIGN, batch_controller.TRACKING,
            batch_controller.INVALID) == (Regime.FOLLOW, Regime.ALIGN, Regime.TRACKING,
                                          Regime.INVALID)
    path = parse_spec_text('line 5')
    config = ControllerConfig(stop_at_end=False)
    batch = BatchController(path, config, 2)
    batch.reset(np.array([0.0, 0.0]), np.array([0.3, 0.0]), np.array([0.0, 0.0]))
    out = batch.step(0.0, np.array([0.0, math.nan]), np.array([0.3, 0.0]),
                     np.zeros(2), np.zeros(2), np.zeros(2), 1.0)
    scalar = Controller(config)
    scalar.set_path(path, 0.0, 0.3, 0.0)
    ref = scalar.step(0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0)
    assert out.regime[0] == ref.regime == Regime.FOLLOW
    invalid = scalar.step(0.01, math.nan, 0.0, 0.0, 0.0, 0.0, 1.0)
    assert out.regime[1] == invalid.regime == Regime.INVALID
