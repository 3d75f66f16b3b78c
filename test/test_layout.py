"""The package layout as a rule: every module lives in a layer, and layers import downwards only.

=========================  ==========================================  =========================
layer                      what it holds                               may import
=========================  ==========================================  =========================
``dpf_sim``                the plant: model, integration, noise        numpy, scipy
``dpf_control.core``       geometry, paths, laws, controllers, batch   ``dpf_sim``
``dpf_control.bags``       bag files, MCAP, CDR codecs, topic names    + core, rosbags, mcap
``dpf_control.analysis``   scenarios, metrics, evaluation, sweeps,     + bags, matplotlib
                           benchmark, plots
``dpf_control.ros``        nodes, recorder, player, runner, QoS        + analysis, rclpy, messages
``dpf_control.tools``      command-line programs                       everything
=========================  ==========================================  =========================

Nothing imports ``dpf_control.tools`` but the tools, so library code cannot hide in a program,
and ``dpf_sim`` imports nothing of ``dpf_control`` (no package cycle). A module outside these
directories, or a new subpackage, fails :func:`test_every_module_is_in_a_layer` until it is
given a place here. The rules count every import: nested, inside functions (lazy), and
``importlib.import_module('x')``; only imports under ``if TYPE_CHECKING:`` are exempt.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent

ROS = ('rclpy', 'rosidl', 'rcl_interfaces', 'rosgraph_msgs')
"""Import prefixes of ROS itself (message packages are caught by their suffixes)."""
ROS_SUFFIXES = ('_msgs', '_srvs', '_interfaces')
BAG_LIBRARIES = ('rosbags', 'mcap', 'mcap_ros2', 'rosbag2_py')

LAYERS: dict[str, tuple[str, ...]] = {
    'dpf_sim': ('dpf_sim',),
    'dpf_control.core': ('dpf_sim', 'dpf_control.core'),
    'dpf_control.bags': ('dpf_sim', 'dpf_control.core', 'dpf_control.bags'),
    'dpf_control.analysis': ('dpf_sim', 'dpf_control.core', 'dpf_control.bags',
                             'dpf_control.analysis'),
    'dpf_control.ros': ('dpf_sim', 'dpf_control.core', 'dpf_control.bags',
                        'dpf_control.analysis', 'dpf_control.ros'),
    'dpf_control.tools': ('dpf_sim', 'dpf_control'),
}
"""Each layer and the packages it may import from (its own included)."""

MAY_IMPORT_ROS = {'dpf_control.ros', 'dpf_control.tools'}
"""The layers that may import ROS (rclpy, message packages)."""
MAY_IMPORT_BAG_LIBRARIES = {'dpf_control.bags', 'dpf_control.ros', 'dpf_control.tools'}
"""The layers that may import rosbags and mcap."""

PACKAGE_INIT = ('dpf_control/__init__.py',)


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == 'TYPE_CHECKING') or (
        isinstance(test, ast.Attribute) and test.attr == 'TYPE_CHECKING')


def imported_modules(path: Path) -> list[tuple[int, str]]:
    """Every module a file imports (any depth, also inside functions), except under
    ``if TYPE_CHECKING:``; also ``importlib.import_module('x')`` / ``__import__('x')``.
    Relative imports are resolved against the file's package."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = '.'.join(path.relative_to(REPO).with_suffix('').parts[:-1])
    found: list[tuple[int, str]] = []

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            found.extend((node.lineno, alias.name) for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split('.')[:len(package.split('.')) - node.level + 1]
                module = '.'.join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ''
            found.append((node.lineno, module))
            found.extend((node.lineno, f'{module}.{alias.name}') for alias in node.names)
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant):
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, 'id', '')
            if name in ('import_module', '__import__') and isinstance(node.args[0].value, str):
                found.append((node.lineno, node.args[0].value))
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return found


def _within(module: str, prefix: str) -> bool:
    return module == prefix or module.startswith(prefix + '.')


def is_ros(module: str) -> bool:
    top = module.split('.')[0]
    return top.startswith(ROS) or top.endswith(ROS_SUFFIXES)


def is_bag_library(module: str) -> bool:
    return module.split('.')[0] in BAG_LIBRARIES


def layer_of(path: Path) -> str | None:
    """The layer of a source file, or ``None`` if it is outside every layer."""
    dotted = '.'.join(path.relative_to(REPO).with_suffix('').parts)
    for layer in sorted(LAYERS, key=len, reverse=True):
        if _within(dotted, layer) and dotted != layer.split('.')[0] + '.__init__':
            return layer
    return None


def sources() -> list[Path]:
    return sorted([*(REPO / 'dpf_control').rglob('*.py'), *(REPO / 'dpf_sim').rglob('*.py')])


def violations(path: Path, layer: str) -> list[str]:
    """The imports of ``path`` that break ``layer``'s rule, as ``file:line: module (why)``."""
    bad = []
    own = LAYERS[layer]
    for line, module in imported_modules(path):
        where = f'{path.relative_to(REPO)}:{line}: {module}'
        if _within(module, 'dpf_control') or _within(module, 'dpf_sim'):
            if module in ('dpf_control', 'dpf_sim'):
                continue
            if not any(_within(module, p) for p in own):
                bad.append(f'{where} (a layer above {layer})')
        elif is_ros(module) and layer not in MAY_IMPORT_ROS:
            bad.append(f'{where} (ROS in {layer})')
        elif is_bag_library(module) and layer not in MAY_IMPORT_BAG_LIBRARIES:
            bad.append(f'{where} (a bag library in {layer})')
    return bad


def test_every_module_is_in_a_layer() -> None:
    stray = [str(p.relative_to(REPO)) for p in sources()
             if layer_of(p) is None and str(p.relative_to(REPO)) not in PACKAGE_INIT
             and p.relative_to(REPO).as_posix() != 'dpf_sim/__init__.py']
    assert not stray, ('modules outside the layers (put them in core/, bags/, analysis/, ros/ '
                       'or tools/, or give a new subpackage its rule here):\n' + '\n'.join(stray))
    packages = {p.parent for p in sources()}
    assert all((d / '__init__.py').is_file() for d in packages)


def test_each_layer_has_modules() -> None:
    counts = {layer: sum(layer_of(p) == layer for p in sources()) for layer in LAYERS}
    assert all(n >= 2 for n in counts.values()), counts


@pytest.mark.parametrize('path', sources(), ids=lambda p: str(p.relative_to(REPO)))
def test_module_imports_follow_its_layer(path: Path) -> None:
    layer = layer_of(path)
    if layer is None:
        pytest.skip('package __init__')
    bad = violations(path, layer)
    assert not bad, 'imports that break the layer rule (see this test module):\n' + '\n'.join(bad)


def test_the_rule_catches_what_it_should(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The checker itself: nested, lazy, dynamic, relative and upward imports are all caught."""
    fake = tmp_path / 'dpf_control' / 'core'
    fake.mkdir(parents=True)
    sample = fake / 'sample.py'
    sample.write_text(
        'from typing import TYPE_CHECKING\n'
        'import math, nav_msgs.msg\n'
        'from dpf_sim.model import reduced_inertia\n'
        'if TYPE_CHECKING:\n'
        '    import rclpy\n'
        'def f():\n'
        '    from rosbags.rosbag2 import Writer\n'
        '    import importlib\n'
        '    importlib.import_module("std_srvs.srv")\n'
        '    from ..tools import cli\n'
        'class C:\n'
        '    def g(self):\n'
        '        from dpf_control.ros.rosutil import guarded\n'
    )
    monkeypatch.setattr(sys.modules[__name__], 'REPO', tmp_path)
    assert layer_of(sample) == 'dpf_control.core'
    bad = [b.split(': ', 1)[1] for b in violations(sample, 'dpf_control.core')]
    assert bad == ['nav_msgs.msg (ROS in dpf_control.core)',
                   'rosbags.rosbag2 (a bag library in dpf_control.core)',
                   'rosbags.rosbag2.Writer (a bag library in dpf_control.core)',
                   'std_srvs.srv (ROS in dpf_control.core)',
                   'dpf_control.tools (a layer above dpf_control.core)',
                   'dpf_control.tools.cli (a layer above dpf_control.core)',
                   'dpf_control.ros.rosutil (a layer above dpf_control.core)',
                   'dpf_control.ros.rosutil.guarded (a layer above dpf_control.core)']
    assert violations(sample, 'dpf_control.tools') == []


def test_pure_layers_import_without_ros_at_run_time() -> None:
    """Importing every module of the pure layers (and what they import) loads no ROS module."""
    modules = ['.'.join(p.relative_to(REPO).with_suffix('').parts) for p in sources()
               if layer_of(p) in ('dpf_sim', 'dpf_control.core', 'dpf_control.bags',
                                  'dpf_control.analysis')]
    script = (
        'import importlib, sys\n'
        f'for name in {modules!r}:\n'
        '    importlib.import_module(name)\n'
        'print("\\n".join(sorted(sys.modules)))\n'
    )
    proc = subprocess.run([sys.executable, '-c', script], cwd=REPO, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    loaded = [m for m in proc.stdout.split() if is_ros(m)]
    assert not loaded, f'pure modules pulled in {loaded}'
    assert len(modules) > 30


def module_name(path: Path) -> str:
    parts = path.relative_to(REPO).with_suffix('').parts
    return '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)


def import_graph(paths: list[Path]) -> dict[str, set[str]]:
    """``{module: the package modules it imports}``, every import counted (lazy ones too);
    ``from a import b`` counts ``a.b`` when that is a module, else ``a``."""
    known = {module_name(p): p for p in paths}
    graph: dict[str, set[str]] = {}
    for name, path in known.items():
        edges = set()
        for _, module in imported_modules(path):
            while module and module not in known:
                module = module.rpartition('.')[0]
            if module and module != name:
                edges.add(module)
        graph[name] = edges
    return graph


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return cycles


def test_no_import_cycles() -> None:
    """No module imports itself through others (lazy imports count: a cycle hidden in a function
    is still a tangle to read)."""
    cycles = import_cycles(import_graph(sources()))
    assert not cycles, 'import cycles:\n' + '\n'.join(' <-> '.join(c) for c in cycles)


def test_the_cycle_check_finds_a_lazy_cycle(tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    pkg = tmp_path / 'dpf_control' / 'core'
    pkg.mkdir(parents=True)
    (pkg / '__init__.py').write_text('')
    (pkg / 'a.py').write_text('from dpf_control.core.b import f\n')
    (pkg / 'b.py').write_text('def f():\n    from dpf_control.core import c\n')
    (pkg / 'c.py').write_text('import dpf_control.core.a\n')
    (pkg / 'd.py').write_text('from dpf_control.core import a\n')
    monkeypatch.setattr(sys.modules[__name__], 'REPO', tmp_path)
    graph = import_graph(sorted(pkg.glob('*.py')))
    assert graph['dpf_control.core.d'] == {'dpf_control.core', 'dpf_control.core.a'}
    assert import_cycles(graph) == [['dpf_control.core.a', 'dpf_control.core.b',
                                     'dpf_control.core.c']]
