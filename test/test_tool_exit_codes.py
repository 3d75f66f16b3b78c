"""Exit codes of dpf_run, dpf_sweep, dpf_path, dpf_speed and the demo, run as a person runs them.

For each tool: a usage error exits 2 with argparse's usage and a message naming the option; a
runtime error exits 1 with exactly one line ``PROG: error: ...`` and no traceback; ``--debug``
shows the traceback of that runtime error.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

SCENARIO = 'name: s\npath: line 3\ndesired_speed: 1\nduration: 1\n'


def command(tool: str) -> list[str]:
    module = {'dpf_run': 'dpf_control.tools.run', 'dpf_sweep': 'dpf_control.tools.sweep',
              'dpf_path': 'dpf_control.tools.path', 'dpf_speed': 'dpf_control.tools.speed',
              'dpf_demo': 'dpf_control.tools.demo'}[tool]
    return [sys.executable, '-m', module]


def run(tool: str, *args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([*command(tool), *args], capture_output=True, text=True, timeout=120,
                          cwd=cwd, env=dict(os.environ))


@pytest.fixture
def scenario(tmp_path) -> str:
    path = tmp_path / 'scenario.yaml'
    path.write_text(SCENARIO)
    return str(path)


USAGE = [
    ('dpf_run', ['{scenario}', '--log-level', 'loud'], 'argument --log-level'),
    ('dpf_run', ['{scenario}', '--variant', 'nope'], '--variant: unknown variant'),
    ('dpf_run', ['{scenario}', '--ros-args', '--bogus'], '--ros-args'),
    ('dpf_sweep', ['--period', '1e-9'], 'argument --period'),
    ('dpf_sweep', ['--workers', '0'], 'argument --workers'),
    ('dpf_path', ['line 1', '--shape', 'x'], 'unrecognized arguments'),
    ('dpf_speed', ['1', '--timeout', 'x'], 'argument --timeout'),
    ('dpf_speed', ['1', '--topic', ''], 'argument --topic'),
    ('dpf_demo', ['--workers', '-1'], 'argument --workers'),
    ('dpf_demo', ['--only', 'nope'], 'argument --only'),
]


@pytest.mark.parametrize('tool,args,needle', USAGE, ids=[f'{t}-{a[-2]}' for t, a, _ in USAGE])
def test_usage_errors_exit_2_naming_the_option(tool, args, needle, scenario, tmp_path) -> None:
    argv = [a.format(scenario=scenario) for a in args]
    if tool in ('dpf_sweep', 'dpf_demo'):
        argv += ['--out', str(tmp_path / 'out')]
    proc = run(tool, *argv)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith('usage: ') and needle in proc.stderr, proc.stderr
    assert 'Traceback' not in proc.stderr


RUNTIME = [
    ('dpf_run', ['/nonexistent/scenario.yaml'], 'cannot read'),
    ('dpf_run', ['{scenario}', '--bag', '/dev/null/bag'],
     'cannot create the bag folder /dev/null: /dev/null is not a folder'),
    ('dpf_sweep', ['--out', '/dev/null/sweep', '--duration', '0.1', '--quiet'],
     'Not a directory'),
    ('dpf_sweep', ['--path-file', '/nonexistent/path.yaml', '--quiet'], 'cannot read'),
    ('dpf_path', ['--file', '/nonexistent/path.yaml'],
     'cannot read /nonexistent/path.yaml: No such file or directory'),
    ('dpf_path', ['line 1', '--once', '--timeout', '0', '--topic', '/nobody_listens'],
     'no subscriber on /nobody_listens within 0 s; the path was sent but'),
    ('dpf_speed', ['1', '--once', '--timeout', '0', '--topic', '/nobody_listens'],
     'no subscriber on /nobody_listens'),
    ('dpf_demo', ['--out', '/dev/null/demo', '--only', 'mixed_path'], 'Not a directory'),
]


DEBUGGED = {t: i for i, (t, _, _) in reversed(list(enumerate(RUNTIME)))}
"""The first runtime case of each tool is also run with ``--debug`` (one per tool: the flag is
the shared :func:`dpf_control.tools.cli.run_tool`'s, each tool only has to pass it on)."""


@pytest.mark.parametrize('index', range(len(RUNTIME)),
                         ids=[f'{t}-{a[0].strip("{}")}' for t, a, _ in RUNTIME])
def test_runtime_errors_exit_1_with_one_line(index, scenario) -> None:
    tool, args, needle = RUNTIME[index]
    argv = [a.format(scenario=scenario) for a in args]
    proc = run(tool, *argv)
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f'{tool}: error: '), proc.stderr
    assert needle in lines[0]
    if DEBUGGED[tool] != index:
        return
    debug = run(tool, *argv, '--debug')
    assert debug.returncode == 1
    assert 'Traceback' in debug.stderr and debug.stderr.endswith(lines[0] + '\n')
