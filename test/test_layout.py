"""The package's layout, enforced: the layers are subpackages and import only downwards.

Layers, lowest first: core < analysis < io < runtime < viz < ros < cli. Every module is
parsed with :mod:`ast` (nothing is imported, so a rule cannot hide behind an import
error) and every ``import`` statement in it counts, at module level, inside a function
or behind ``if TYPE_CHECKING:``. A function-local import is still a dependency of the
layer (the function fails without the package, and an install without it breaks at run
time), so "nothing under core/ or analysis/ imports matplotlib" is read strictly: no
import of it anywhere in the module. Drawing lives in viz/, whose modules import
matplotlib inside their plotting functions only to keep ``import`` light.
"""

from __future__ import annotations

import ast
import functools
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / 'floating_bridge_twin'

#: Layer -> the package's layers it may import (its own always allowed).
LAYERS = {
    'core': (),
    'analysis': ('core',),
    'io': ('core',),
    'runtime': ('core', 'analysis', 'io'),
    'viz': ('core', 'analysis', 'io'),
    'ros': ('core', 'analysis', 'io', 'runtime', 'viz'),
    'cli': ('core', 'analysis', 'io', 'runtime', 'viz', 'ros'),
}
#: Third-party packages the physics layers never import (ROS, MCAP, bags, viewers, plots).
NOT_IN_CORE_OR_ANALYSIS = ('rclpy', 'mcap', 'mcap_ros2', 'rosbags', 'rerun', 'matplotlib')
#: Layers that import no rclpy (cli reaches ROS only through ros/).
NO_RCLPY = ('core', 'analysis', 'io', 'runtime', 'viz', 'cli')
#: Longest hand-written module (lines); generated modules say so in their first line.
MAX_LINES = 600


def _modules(under: Path = PKG) -> list[Path]:
    return sorted(p for p in under.rglob('*.py') if '__pycache__' not in p.parts)


def _layer(path: Path) -> str | None:
    """The layer a package module belongs to (None: the package's own ``__init__``)."""
    rel = path.relative_to(PKG).parts
    return rel[0] if len(rel) > 1 else None


@functools.lru_cache(maxsize=None)
def _tree(path: Path) -> ast.Module:
    """The parsed module (parsed once per test session: every scan here reads them all)."""
    return ast.parse(path.read_text())


def _import_nodes(tree: ast.Module) -> list:
    """Every import statement of a module, at any depth."""
    return [n for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom))]


def _imports_in(source, package: str) -> list[tuple[int, str]]:
    """(line, absolute dotted name) of every import in ``source`` (text or a parsed
    module), however deep, with relative imports resolved against ``package`` (the dotted
    package it stands in); ``from floating_bridge_twin import viz`` also yields
    ``floating_bridge_twin.viz``."""
    out = []
    tree = ast.parse(source) if isinstance(source, str) else source
    for node in _import_nodes(tree):
        if isinstance(node, ast.Import):
            out.extend((node.lineno, a.name) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split('.')
                base = parts[:len(parts) - node.level + 1]
                mod = '.'.join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ''
            out.append((node.lineno, mod))
            if mod == 'floating_bridge_twin':
                out.extend((node.lineno, f'{mod}.{a.name}') for a in node.names)
    return out


@functools.lru_cache(maxsize=None)
def _imports(path: Path) -> list[tuple[int, str]]:
    """:func:`_imports_in` of a module of the package (once per session)."""
    package = '.'.join(('floating_bridge_twin',) + path.relative_to(PKG).parts[:-1])
    return _imports_in(_tree(path), package)


def _top(name: str) -> str:
    return name.split('.')[0]


def _first_paragraph_only(doc: str) -> bool:
    return '\n\n' not in doc.strip()


def test_every_layer_is_a_subpackage_with_a_one_paragraph_docstring():
    """Each layer (and every subpackage below one, e.g. core/engines) is a directory with
    an ``__init__.py`` whose module docstring exists and is a single paragraph (no blank
    line), saying what lives there and what it may import; the package root holds no
    module but its ``__init__.py``, and no directory of modules that is not a layer."""
    for layer in LAYERS:
        assert (PKG / layer / '__init__.py').is_file(), f'{layer}/ is not a subpackage'
    inits = [p for p in _modules() if p.name == '__init__.py' and p.parent != PKG]
    bad = []
    for init in inits:
        doc = ast.get_docstring(ast.parse(init.read_text()), clean=True)
        if not doc or not _first_paragraph_only(doc):
            bad.append(str(init.relative_to(ROOT)))
    assert not bad, f'__init__.py without a one-paragraph docstring: {bad}'
    # no loose modules beside the layers: the package root holds only __init__.py
    loose = [p.name for p in PKG.glob('*.py') if p.name != '__init__.py']
    assert not loose, f'modules outside the layers: {loose}'
    unknown = sorted(d.name for d in PKG.iterdir()
                     if d.is_dir() and d.name != '__pycache__' and d.name not in LAYERS
                     and any(d.glob('*.py')))
    assert not unknown, f'subpackages that are not layers: {unknown}'


def test_core_and_analysis_import_no_ros_mcap_rosbags_rerun_or_matplotlib():
    """No module under core/ or analysis/ imports rclpy, mcap, mcap_ros2, rosbags, rerun or
    matplotlib anywhere (module level or inside a function)."""
    bad = []
    for path in _modules():
        if _layer(path) in ('core', 'analysis'):
            for line, name in _imports(path):
                if _top(name) in NOT_IN_CORE_OR_ANALYSIS:
                    bad.append(f'{path.relative_to(ROOT)}:{line} imports {name}')
    assert not bad, '\n'.join(bad)


def test_only_ros_imports_rclpy():
    """core/, analysis/, io/, runtime/, viz/ and cli/ import no rclpy anywhere (cli reaches
    ROS only through ros/), so all of them but ros/ run and are tested without ROS."""
    bad = []
    for path in _modules():
        if _layer(path) in NO_RCLPY:
            for line, name in _imports(path):
                if _top(name) == 'rclpy':
                    bad.append(f'{path.relative_to(ROOT)}:{line} imports {name}')
    assert not bad, '\n'.join(bad)


def test_layers_import_only_lower_layers():
    """Every import of the package's own modules goes to the module's own layer or to one
    it may use (core < analysis < io < runtime < viz < ros < cli; io imports only core;
    runtime and viz import core, analysis and io); the package root imports nothing of
    the package."""
    bad = []
    for path in _modules():
        layer = _layer(path)
        allowed = () if layer is None else (layer,) + LAYERS[layer]
        for line, name in _imports(path):
            parts = name.split('.')
            if parts[0] != 'floating_bridge_twin' or len(parts) == 1 or parts[1] not in LAYERS:
                continue            # third party, or the root package's ``__version__``
            if parts[1] not in allowed:
                bad.append(f'{path.relative_to(ROOT)}:{line} ({layer or "package root"}) '
                           f'imports {name}')
    assert not bad, '\n'.join(bad)


def test_the_scanner_sees_local_relative_and_package_imports():
    """The import scanner sees what the rules need: a function-local import, a relative
    import (resolved to its absolute name), ``from floating_bridge_twin import viz`` and
    an import behind ``if TYPE_CHECKING:``."""
    src = ('from typing import TYPE_CHECKING\n'
           'def f():\n    import matplotlib.pyplot as plt\n'
           'from ..viz import replay\n'
           'from . import hydro\n'
           'from floating_bridge_twin import viz\n'
           'if TYPE_CHECKING:\n    import rclpy.node\n')
    names = [n for _, n in _imports_in(src, 'floating_bridge_twin.core')]
    assert 'matplotlib.pyplot' in names
    assert 'floating_bridge_twin.core' in names                 # from . import hydro
    assert names.count('floating_bridge_twin.viz') == 2         # relative and from-import
    assert 'rclpy.node' in names


def _module_name(path: Path) -> str:
    """Dotted name of a module of the package (a package: its ``__init__``'s)."""
    parts = ('floating_bridge_twin',) + path.relative_to(PKG).with_suffix('').parts
    return '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)


def _module_edges(source, name: str, is_package: bool, modules) -> set[tuple[str, int]]:
    """(imported module, line) of every import of another module of ``modules`` in
    ``source`` (text or a parsed module; the module ``name``), at any depth: ``from a.b
    import c`` counts as an import of ``a.b.c`` where that is a module, else of ``a.b``;
    relative imports are resolved. A function-level import counts: it is still a
    dependency, only later."""
    package = name if is_package else name.rpartition('.')[0]
    out = set()
    tree = ast.parse(source) if isinstance(source, str) else source
    for node in _import_nodes(tree):
        if isinstance(node, ast.Import):
            out.update((a.name, node.lineno) for a in node.names if a.name in modules)
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ''
            if node.level:
                parts = package.split('.')
                mod = '.'.join(parts[:len(parts) - node.level + 1] + ([mod] if mod else []))
            for a in node.names:
                sub = f'{mod}.{a.name}'
                if sub in modules:
                    out.add((sub, node.lineno))
                elif mod in modules:
                    out.add((mod, node.lineno))
    return {(m, line) for m, line in out if m != name}


def _import_cycles(graph: dict) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan) of ``graph``
    (module -> {(imported module, line)}): each is a set of modules that import each
    other in a circle."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w, _ in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _package_graph() -> dict:
    paths = {_module_name(p): p for p in _modules()}
    return {n: _module_edges(_tree(p), n, p.name == '__init__.py', paths)
            for n, p in paths.items()}


def test_no_import_cycle_between_modules():
    """No two modules of the package import each other, directly or round a longer
    circle, counting every import statement (function-level too: a lazy import that only
    hides a circle is still one). Each circle found is listed with the import lines
    that close it."""
    graph = _package_graph()
    assert len(graph) > 100 and any(graph.values())          # the scan sees the package
    cycles = _import_cycles(graph)
    assert not cycles, '\n'.join(
        ' <-> '.join(c) + ': ' + ', '.join(f'{v}:{line} imports {w}' for v in c
                                           for w, line in sorted(graph[v]) if w in c)
        for c in cycles)


def test_the_cycle_scanner_finds_direct_long_and_lazy_cycles():
    """The cycle scan finds a two-module circle closed by a function-level import, a
    three-module circle of ``from pkg import module`` and relative imports, and none in
    a chain that only goes one way."""
    mods = {'floating_bridge_twin.x', 'floating_bridge_twin.x.a', 'floating_bridge_twin.x.b',
            'floating_bridge_twin.x.c', 'floating_bridge_twin.x.d'}
    src = {'a': 'from floating_bridge_twin.x import b\n',
           'b': 'def f():\n    from floating_bridge_twin.x.a import g\n',
           'c': 'from . import d\n',
           'd': 'import floating_bridge_twin.x.a\n'}
    graph = {f'floating_bridge_twin.x.{k}': _module_edges(v, f'floating_bridge_twin.x.{k}',
                                                          False, mods)
             for k, v in src.items()}
    graph['floating_bridge_twin.x'] = set()
    assert _import_cycles(graph) == [['floating_bridge_twin.x.a', 'floating_bridge_twin.x.b']]
    graph['floating_bridge_twin.x.a'].add(('floating_bridge_twin.x.c', 1))
    assert _import_cycles(graph) == [[f'floating_bridge_twin.x.{k}' for k in 'abcd']]
    graph['floating_bridge_twin.x.b'] = set()
    graph['floating_bridge_twin.x.d'] = set()
    assert _import_cycles(graph) == []


def test_importing_the_reference_engine_does_not_import_numba():
    """A fresh interpreter that imports core.engines.reference and takes one reference step
    through the ``core.engines.step`` dispatch has not imported numba (nor the fast
    engine)."""
    code = (
        'import sys\n'
        'import floating_bridge_twin.core.engines.reference\n'
        'from floating_bridge_twin.core import engines\n'
        'from floating_bridge_twin.core.model import BridgeModel\n'
        'from floating_bridge_twin.core.state import equilibrium_state\n'
        'm = BridgeModel(engine="reference")\n'
        's = equilibrium_state(m)\n'
        'engines.step(m, s)\n'
        'assert s.steps == 1\n'
        'bad = sorted(k for k in sys.modules if k == "numba" or k.startswith("numba.")\n'
        '             or k.startswith("floating_bridge_twin.core.engines.fast"))\n'
        'print(bad)\n'
        'sys.exit(1 if bad else 0)\n')
    r = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                       cwd=ROOT, timeout=120, check=False)
    assert r.returncode == 0, f'numba imported: {r.stdout} {r.stderr}'


def _generated(path: Path) -> bool:
    first = path.read_text().split('\n', 1)[0]
    return 'generated' in first.lower()


@pytest.mark.parametrize('folder', ['floating_bridge_twin', 'scripts', 'benchmarks'])
def test_no_hand_written_module_over_600_lines(folder):
    """Every hand-written module of the package, the scripts and the benchmarks has at most
    MAX_LINES lines; a longer one must be generated and say so in its first line (as
    io/msgdefs.py does: ``# Generated by scripts/gen_msgdefs.py ...``)."""
    long = []
    for path in _modules(ROOT / folder):
        n = len(path.read_text().splitlines())
        if n > MAX_LINES and not _generated(path):
            long.append(f'{path.relative_to(ROOT)}: {n} lines')
    assert not long, f'hand-written modules over {MAX_LINES} lines: {long}'


def test_generated_module_marker_is_recognised():
    """io/msgdefs.py (over 600 lines) is recognised as generated by its first line, and a
    hand-written module is not."""
    assert _generated(PKG / 'io' / 'msgdefs.py')
    assert not _generated(PKG / 'core' / 'model.py')
