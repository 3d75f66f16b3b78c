"""The demo's slippery-floor section (:mod:`dpf_control.analysis.slippery`): its runs, table
and figure, on the package's plant with slip (MuJoCo's runs are the traction targets' tests)."""

from __future__ import annotations

import math

import pytest

from dpf_control.analysis import slippery


def test_the_section_shows_the_unprotected_law_sliding_off_and_the_protected_one_on_the_path(
        tmp_path, monkeypatch) -> None:
    chosen = ('default law, unprotected', 'default law')
    monkeypatch.setattr(slippery, 'CONTROLLERS',
                        {k: slippery.CONTROLLERS[k] for k in chosen})
    runs = slippery.run_all(engines=('native',))
    assert [(r.engine, r.label) for r in runs] == [('native', k) for k in chosen]
    off, on = (r.figures for r in runs)
    assert math.isnan(off['settled']) and off['slipping'] > 10.0 and not off['finished']
    assert on['settled'] < 10.0 and on['after'] <= 0.06 and on['slipping'] < 1.0
    assert on['finished'] and on['peak_torque'] <= slippery.FLOOR.torque_limit + 1e-9

    lines = slippery.section(runs, tmp_path / 'f.png', 'figures/f.png')
    rows = {cells[2].strip(): [c.strip() for c in cells[3:-1]]
            for cells in (line.split('|') for line in lines if line.startswith('| native'))}
    assert rows['default law, unprotected'][0] == 'never'
    assert rows['default law, unprotected'][4] == 'no'
    assert float(rows['default law'][0]) == pytest.approx(on['settled'], abs=0.05)
    assert rows['default law'][4] == 'yes'
    assert '![slippery floor](figures/f.png)' in lines
    assert (tmp_path / 'f.png').stat().st_size > 10_000


def test_figures_of_a_run_that_never_comes_within_5_cm() -> None:
    import numpy as np

    class Trace:
        t = np.arange(4) * 0.01
        h1 = np.array([0.3, 0.2, 0.1, 0.09])
        tau = np.array([[1.0, -2.0]] * 4)
        finished = np.zeros(4, bool)

        def slip_speed(self):
            return np.array([0.0, 0.1, 0.0, 0.0])

    f = slippery.figures(Trace())
    assert math.isinf(f['after']) and math.isnan(f['settled'])
    assert f['slipping'] == pytest.approx(0.01) and f['peak_slip'] == 0.1
    assert f['peak_torque'] == 2.0 and f['finished'] == 0.0
