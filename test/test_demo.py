"""make demo's driver on one shipped scenario: runs, evaluation, report and figures."""

from __future__ import annotations

import pytest
from conftest import DOMAIN_ID

from dpf_control.tools import demo

pytestmark = pytest.mark.ros


def test_demo_on_one_scenario(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv('DPF_DOMAIN_BASE', str(DOMAIN_ID))
    out = tmp_path / 'demo'
    assert demo.main(['--out', str(out), '--only', 'mixed_path', '--workers', '1']) == 0
    printed = capsys.readouterr().out
    assert 'mixed_path/mixed_path' in printed and ', 0 lost' in printed
    report = (out / 'report.md').read_text()
    assert '## mixed_path' in report and '| mixed_path |' in report
    table = {cells[1].strip(): cells[2].strip() for cells in
             (line.split('|') for line in report.split('## mixed_path', 1)[1].splitlines())
             if len(cells) == 4 and cells[1].strip() not in ('metric', '---')}
    assert table['end reached'] == 'yes'
    assert float(table['progress [fraction]']) > 0.99
    assert float(table['P_l to path end [m]']) < 0.05
    assert abs(float(table['final speed [m/s]'])) < 0.05
    assert float(table['settled within 5 cm [s]']) < 15.0
    assert float(table['cross-track max after 5 cm [m]']) <= 0.05
    assert float(table['cross-track RMS after 5 cm [m]']) < 0.02
    assert 0.0 < float(table['torque peak [N m]']) <= 200.0
    assert float(table['near singular (det Phi)']) == 0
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


def test_out_that_is_not_a_demo_folder_is_never_removed(tmp_path, capsys):
    precious = tmp_path / 'thesis'
    precious.mkdir()
    (precious / 'chapter1.tex').write_text('precious')
    with pytest.raises(SystemExit) as exc:
        demo.main(['--out', str(precious), '--only', 'mixed_path'])
    assert exc.value.code == 2
    assert 'argument --out' in capsys.readouterr().err
    assert (precious / 'chapter1.tex').read_text() == 'precious'


def test_out_that_is_the_working_directory_is_never_removed(tmp_path, monkeypatch, capsys):
    (tmp_path / 'bags').mkdir()
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exc:
        demo.main(['--out', '.', '--only', 'mixed_path'])
    assert exc.value.code == 2
    assert 'working directory' in capsys.readouterr().err
    assert (tmp_path / 'bags').is_dir()


@pytest.mark.parametrize('argv,needle', [
    (['--workers', '0'], 'argument --workers'),
    (['--workers', '1000'], 'argument --workers'),
    (['--ros-args', '--bogus'], '--ros-args'),
])
def test_bad_options_are_usage_errors(tmp_path, capsys, argv, needle):
    with pytest.raises(SystemExit) as exc:
        demo.main(['--out', str(tmp_path / 'x'), *argv])
    assert exc.value.code == 2
    assert needle in capsys.readouterr().err
    assert not (tmp_path / 'x').exists()


def test_an_output_folder_that_cannot_be_made_is_one_line(capsys):
    assert demo.main(['--out', '/dev/null/demo', '--only', 'mixed_path']) == 1
    err = capsys.readouterr().err
    assert err.startswith('dpf_demo: error: ') and err.count('\n') == 1, err


def test_ctrl_c_stops_the_demo_quietly(tmp_path):
    """Ctrl-C at the terminal signals the demo and its workers: exit 130, no traceback."""
    import os
    import signal
    import subprocess
    import sys

    from processes import alive, children_of, wait_for

    proc = subprocess.Popen([sys.executable, '-m', 'dpf_control.tools.demo', '--out',
                             str(tmp_path / 'demo'), '--only', 'paper_3_3_1_circle',
                             '--workers', '1'], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, process_group=0,
                            env={**os.environ, 'DPF_DOMAIN_BASE': str(DOMAIN_ID)})
    workers: list[int] = []
    try:
        # the worker runs once its bag folder appears
        assert wait_for(lambda: bool(workers.extend(children_of(proc.pid)) or True)
                        and any((tmp_path / 'demo' / 'bags').rglob('*.mcap')), 60.0)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err
    assert 'Traceback' not in err and 'KeyboardInterrupt' not in err, err
    assert wait_for(lambda: not any(alive(pid) for pid in set(workers)), 60.0)


def test_a_previous_full_demo_output_may_be_replaced(tmp_path):
    """Everything a full demo writes (the short benchmark included) is its own to replace."""
    out = tmp_path / 'demo'
    for folder in ('bags', 'figures', 'benchmark'):
        (out / folder).mkdir(parents=True)
    (out / 'report.md').write_text('# report\n')
    assert demo.replaceable(out) is None
    (out / 'notes.txt').write_text('mine\n')
    assert 'notes.txt' in demo.replaceable(out)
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
