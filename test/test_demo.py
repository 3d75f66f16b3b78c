"""make demo's driver on one shipped scenario: runs, evaluation, report and figures."""

from __future__ import annotations

import pytest
from conftest import DOMAIN_ID

from dpf_control import demo

pytestmark = pytest.mark.ros


def test_demo_on_one_scenario(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv('DPF_DOMAIN_BASE', str(DOMAIN_ID))
    out = tmp_path / 'demo'
    assert demo.main(['--out', str(out), '--only', 'mixed_path', '--workers', '1']) == 0
    printed = capsys.readouterr().out
    assert 'mixed_path/mixed_path' in printed and ', 0 lost' in printed
    report = (out / 'report.md').read_text()
    assert '## mixed_path' in report and '| mixed_path |' in report
    assert '## paper_3_2_line' not in report
    for fig in ('mixed', 'mixed_speed'):
        assert f'![{fig}](figures/{fig}_' in report
    pngs = sorted(p.name for p in (out / 'figures').glob('*.png'))
    assert 'mixed_path.png' in ' '.join(pngs) and 'mixed_speed_speed.png' in pngs
    assert all(p.stat().st_size > 10_000 for p in (out / 'figures').glob('*.png'))
    assert (out / 'bags' / 'mixed_path' / 'mixed_path' / 'metadata.yaml').is_file()


def test_unknown_scenario_is_a_usage_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        demo.main(['--out', str(tmp_path / 'x'), '--only', 'nope'])
    assert exc.value.code == 2
    assert 'unknown scenario(s) nope' in capsys.readouterr().err
    assert not (tmp_path / 'x').exists()


def test_demo_real_plant_section(tmp_path, monkeypatch):
    """The Fig. 7(b) circle with masses x2 through the nodes: the real-plant table shows the
    paper's law with its ~2.8 cm offset and the robust law on the path."""
    monkeypatch.setenv('DPF_DOMAIN_BASE', str(DOMAIN_ID))
    out = tmp_path / 'demo'
    assert demo.main(['--out', str(out), '--only', 'real_plant_mass_circle',
                      '--workers', '1']) == 0
    report = (out / 'report.md').read_text()
    assert "## Real plant: the paper's law against the robust law" in report
    rows = {line.split('|')[2].strip(): [c.strip() for c in line.split('|')[3:-1]]
            for line in report.splitlines() if line.startswith('| real_plant_mass_circle |')}
    assert set(rows) == {'paper', 'robust'}
    final = {law: float(cells[4]) for law, cells in rows.items()}
    assert 20.0 < final['paper'] < 35.0 and final['robust'] < 5.0
    assert float(rows['robust'][1]) < 5.0 and float(rows['robust'][2]) < 1.0
    assert '![real_mass_circle](figures/real_mass_circle_' in report
