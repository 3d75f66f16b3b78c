"""Packaging: a colcon build of the package and the console scripts (the layout: test_layout.py).

The colcon build runs on a copy of the package's sources in a temporary workspace (the
repository itself holds ``.venv``, which colcon would crawl), with the venv's ``bin`` first on
``PATH``. The installed tree is then used through ``PYTHONPATH`` and ``AMENT_PREFIX_PATH``, as
``setup.sh`` would set them.
"""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
PACKAGE = 'dpf_control'
SOURCES = ('setup.py', 'setup.cfg', 'package.xml', 'resource', 'config', 'dpf_control',
           'dpf_sim')
"""What the package build needs from the repository."""



def executables() -> dict[str, str]:
    """``EXECUTABLES`` of setup.py, read with ``ast`` (importing setup.py would run setup())."""
    tree = ast.parse((REPO / 'setup.py').read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == 'EXECUTABLES' for t in node.targets):
            return ast.literal_eval(node.value)
    raise AssertionError('setup.py has no EXECUTABLES')


def _run_help(paths: list[Path], env: dict[str, str], cwd: Path) -> dict[str, tuple[int, str]]:
    """Run ``<exe> --help`` for all ``paths`` concurrently; name -> (exit code, output)."""
    procs = {p.name: subprocess.Popen([str(p), '--help'], env=env, cwd=cwd, text=True,
                                      stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
             for p in paths}
    results = {}
    for name, proc in procs.items():
        out, _ = proc.communicate(timeout=60)
        results[name] = (proc.returncode, out)
    return results


# --- colcon build ------------------------------------------------------------------------------

class Workspace:
    def __init__(self, root: Path) -> None:
        self.root = root
        self.install = root / 'install'
        self.prefix = self.install / PACKAGE  # isolated layout (colcon's default)
        py = f'python{sys.version_info.major}.{sys.version_info.minor}'
        self.site_packages = self.prefix / 'lib' / py / 'site-packages'

    def env(self) -> dict[str, str]:
        env = dict(os.environ)
        env['PATH'] = f'{Path(sys.prefix) / "bin"}{os.pathsep}{env.get("PATH", "")}'
        env['PYTHONPATH'] = str(self.site_packages)
        env['AMENT_PREFIX_PATH'] = str(self.prefix)
        return env


@pytest.fixture(scope='module')
def workspace(tmp_path_factory: pytest.TempPathFactory) -> Workspace:
    colcon = Path(sys.prefix) / 'bin' / 'colcon'
    if not colcon.exists():
        colcon = Path(shutil.which('colcon') or 'colcon')
    root = tmp_path_factory.mktemp('colcon_ws')
    src = root / 'src' / PACKAGE
    src.mkdir(parents=True)
    ignore = shutil.ignore_patterns('__pycache__', '*.pyc', '*.egg-info')
    for name in SOURCES:
        path = REPO / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=ignore)
        else:
            shutil.copy2(path, src / name)
    ws = Workspace(root)
    env = dict(os.environ)
    env['PATH'] = f'{Path(sys.prefix) / "bin"}{os.pathsep}{env.get("PATH", "")}'
    env['COLCON_HOME'] = str(root / 'colcon_home')
    cmd = [str(colcon), '--log-base', str(root / 'log'), 'build',
           '--base-paths', str(root / 'src'),
           '--build-base', str(root / 'build'),
           '--install-base', str(ws.install),
           '--event-handlers', 'console_direct-']
    proc = subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f'colcon build failed:\n{proc.stdout}\n{proc.stderr}'
    return ws


@pytest.mark.slow
@pytest.mark.xdist_group('colcon')    # one worker builds the workspace once
def test_colcon_build_installs_executables_that_run(workspace: Workspace) -> None:
    lib = workspace.prefix / 'lib' / PACKAGE
    exes = executables()
    assert 'dpf_simulator' in exes
    missing = [exe for exe in exes if not (lib / exe).is_file()]
    assert not missing, f'not installed in {lib}: {missing}'
    assert all(os.access(lib / exe, os.X_OK) for exe in exes)
    results = _run_help([lib / exe for exe in exes], workspace.env(), workspace.root)
    for name, (code, out) in results.items():
        assert code == 0, f'{name} --help exited {code}:\n{out}'
        assert 'usage:' in out, name


@pytest.mark.slow
@pytest.mark.xdist_group('colcon')    # one worker builds the workspace once
def test_colcon_install_is_found_through_the_ament_index(workspace: Workspace) -> None:
    script = (
        'import dpf_sim, dpf_control\n'
        'from ament_index_python.packages import get_package_share_directory\n'
        'from dpf_control.analysis.resources import config_file\n'
        f'print(get_package_share_directory({PACKAGE!r}))\n'
        'print(dpf_sim.__file__)\n'
        'print(config_file("sim.yaml"))\n'
    )
    proc = subprocess.run([sys.executable, '-c', script], env=workspace.env(),
                          cwd=workspace.root, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    share, module, sim_yaml = (Path(line) for line in proc.stdout.split())
    assert share == workspace.prefix / 'share' / PACKAGE
    assert module.is_relative_to(workspace.site_packages)  # the installed copy, not the repo
    assert sim_yaml == share / 'config' / 'sim.yaml'
    assert (share / 'package.xml').is_file()
    marker = workspace.prefix / 'share' / 'ament_index' / 'resource_index' / 'packages'
    assert (marker / PACKAGE).is_file()
    for source in sorted((REPO / 'config').rglob('*.yaml')):
        installed = share / 'config' / source.relative_to(REPO / 'config')
        assert installed.is_file(), f'{installed} not installed'
        assert installed.read_bytes() == source.read_bytes()


# --- console scripts of the development venv ---------------------------------------------------

def _venv_script(exe: str) -> Path | None:
    """The venv's console script: ``bin/`` or, with setup.cfg's ``[develop] script_dir``,
    ``lib/dpf_control/``."""
    for directory in (Path(sysconfig.get_path('scripts')), Path(sys.prefix) / 'lib' / PACKAGE):
        if (directory / exe).is_file():
            return directory / exe
    return None


def test_venv_console_scripts_help_exits_zero(tmp_path: Path) -> None:
    exes = executables()
    scripts = {exe: _venv_script(exe) for exe in exes}
    missing = [exe for exe, path in scripts.items() if path is None]
    assert not missing, f'console scripts not installed in the venv {sys.prefix}: {missing}'
    results = _run_help([p for p in scripts.values() if p is not None], dict(os.environ),
                        tmp_path)
    for name, (code, out) in results.items():
        assert code == 0, f'{name} --help exited {code}:\n{out}'
        assert 'usage:' in out, name


@pytest.mark.parametrize('tool,needle', [('record', '--recover'), ('replay', '--start-paused'),
                                         ('bag', 'recover')])
def test_bag_tools_help_does_not_start_ros(tool: str, needle: str) -> None:
    """``dpf_record``, ``dpf_replay`` and ``dpf_bag --help`` exit 0 without importing rclpy."""
    import subprocess
    import sys

    code = (
        'import sys\n'
        f'from dpf_control.tools import {tool}\n'
        'try:\n'
        f'    {tool}.main(["--help"])\n'
        'except SystemExit as exc:\n'
        '    assert exc.code == 0, exc.code\n'
        'assert "rclpy" not in sys.modules\n'
    )
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=20)
    assert done.returncode == 0, done.stderr
    prog = 'dpf_bag' if tool == 'bag' else f'dpf_{tool}'
    assert f'usage: {prog}' in done.stdout and needle in done.stdout


def test_a_hung_test_fails_instead_of_holding_the_run(pytestconfig: pytest.Config,
                                                      tmp_path: Path) -> None:
    """pytest-timeout is active with the suite's limit, and it turns a hang into a failure."""
    import subprocess
    import sys

    assert pytestconfig.pluginmanager.hasplugin('timeout')
    assert 60.0 <= float(pytestconfig.getini('timeout')) <= 600.0
    (tmp_path / 'test_hang.py').write_text('import time\n\ndef test_hang():\n    time.sleep(60)\n')
    done = subprocess.run([sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider',
                           '-p', 'no:xdist', '--timeout', '1', str(tmp_path / 'test_hang.py')],
                          cwd=tmp_path, capture_output=True, text=True, timeout=50)
    assert done.returncode == 1 and 'Timeout' in done.stdout, done.stdout
