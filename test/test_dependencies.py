"""``package.xml`` lists every run and test dependency that the code imports.

The imports of the package's modules (and of its benchmarks) must be ``exec_depend``s, the
imports of the tests ``test_depend``s (or ``exec_depend``s). Import names are mapped to rosdep
keys below; a new third-party import fails here until it is mapped and listed.
"""

from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OWN = {'dpf_control', 'dpf_sim', 'bench', 'test', *(f.stem for f in (ROOT / 'test').glob('*.py'))}
OPTIONAL: set[str] = set()
"""Imported only by an optional feature that says what to install (none now)."""

ROSDEP_KEYS = {
    'rclpy': 'rclpy',
    'rcl_interfaces': 'rcl_interfaces',
    'ament_index_python': 'ament_index_python',
    'builtin_interfaces': 'builtin_interfaces',
    'std_msgs': 'std_msgs',
    'std_srvs': 'std_srvs',
    'geometry_msgs': 'geometry_msgs',
    'nav_msgs': 'nav_msgs',
    'sensor_msgs': 'sensor_msgs',
    'rosgraph_msgs': 'rosgraph_msgs',
    'diagnostic_msgs': 'diagnostic_msgs',
    'visualization_msgs': 'visualization_msgs',
    'lifecycle_msgs': 'lifecycle_msgs',
    'numpy': 'python3-numpy',
    'scipy': 'python3-scipy',
    'yaml': 'python3-yaml',
    'matplotlib': 'python3-matplotlib',
    'rosbags': 'python3-rosbags-pip',
    'mcap': 'python3-mcap-pip',
    'mcap_ros2': 'python3-mcap-ros2-support-pip',
    'zstandard': 'python3-zstandard',
    'lz4': 'python3-lz4',
    'mujoco': 'python3-mujoco-pip',
    'numba': 'python3-numba',
    'tqdm': 'python3-tqdm',
    'dask': 'python3-dask',
    'distributed': 'python3-distributed',
    'pyarrow': 'python3-pyarrow',
    'pytest': 'python3-pytest',
    'hypothesis': 'python3-hypothesis',
}
"""Import name -> rosdep key (ROS packages by name, Python ones as ``python3-*``)."""


def _imports(files: list[Path]) -> dict[str, str]:
    """Top-level third-party modules imported by ``files`` -> the first file importing each."""
    found: dict[str, str] = {}
    for file in files:
        tree = ast.parse(file.read_text(encoding='utf-8'), filename=str(file))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split('.')[0]
                if top not in sys.stdlib_module_names and top not in OWN | OPTIONAL:
                    found.setdefault(top, str(file.relative_to(ROOT)))
    return found


def _depends(kinds: tuple[str, ...]) -> set[str]:
    root = ET.parse(ROOT / 'package.xml').getroot()
    return {el.text.strip() for kind in kinds for el in root.iter(kind) if el.text}


def _check(imports: dict[str, str], listed: set[str], kind: str) -> None:
    unmapped = {name: where for name, where in imports.items() if name not in ROSDEP_KEYS}
    assert not unmapped, f'imports with no rosdep key in {__name__}.ROSDEP_KEYS: {unmapped}'
    missing = {ROSDEP_KEYS[name]: where for name, where in imports.items()
               if ROSDEP_KEYS[name] not in listed}
    assert not missing, f'package.xml lacks these {kind}s (key: first importer): {missing}'


def test_run_dependencies_are_exec_depends():
    files = sorted([*(ROOT / 'dpf_control').rglob('*.py'), *(ROOT / 'dpf_sim').rglob('*.py'),
                    *(ROOT / 'bench').rglob('*.py')])
    _check(_imports(files), _depends(('exec_depend', 'depend')), 'exec_depend')


def test_test_dependencies_are_listed():
    files = sorted((ROOT / 'test').rglob('*.py'))
    _check(_imports(files), _depends(('exec_depend', 'depend', 'test_depend')), 'test_depend')
