"""README.md stays true to the code: its Layout tree, its module paths and its Python examples.

- The "## Layout" tree lists exactly the package's subpackages (every directory of
  ``floating_bridge_twin`` with an ``__init__.py``, one line each), every directory it
  lists exists, and every top-level directory holding tracked files is in it.
- Every dotted ``floating_bridge_twin.<module>[.<name>]`` the README names imports and has
  that name, every ``floating_bridge_twin/...`` path exists, every ``*.py`` it names is a
  path from the repository root, and no module name of the flat layout that is gone
  (``integrator``, ``fast_step``, ``predict``, ``ros_convert``) is used.
- Every fenced ``python`` block of the README runs as written, from the repository root.
"""

import importlib
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / 'README.md'
PKG = 'floating_bridge_twin'

#: Module names of the flat layout that no longer exist under any name (predict became
#: analysis/prediction, fast_step core/engines/fast, ros_convert ros/convert, and
#: integrator.step the one core.engines.step).
_GONE = ('integrator', 'fast_step', 'predict', 'ros_convert')

_TREE_CHARS = '│├└─ '
_DOTTED = re.compile(rf'(?<![\w/.-]){PKG}((?:\.\w+)+)(\*?)')
_SLASHED = re.compile(rf'(?<![\w/.-]){PKG}/[\w/.-]*\w/?')
_PY_FILE = re.compile(r'(?<![\w/.*-])(\w[\w./-]*\.py)\b')
_GONE_NAME = re.compile(r'`(?:\w+[./])*(' + '|'.join(_GONE) + r')\.\w')
_PY_BLOCK = re.compile(r'^```python\n(.*?)^```\s*$', re.MULTILINE | re.DOTALL)


def _text() -> str:
    return README.read_text(encoding='utf-8')


def _section(text: str, title: str) -> str:
    """Body of the ``## title`` section (up to the next ``## `` heading)."""
    m = re.search(rf'^## {re.escape(title)}\n(.*?)(?=^## |\Z)', text, re.MULTILINE | re.DOTALL)
    assert m, f'README has no "## {title}" section'
    return m.group(1)


def parse_tree(section: str) -> list[str]:
    """Directory paths (posix, no trailing slash) of the indented code block's tree lines.

    A line names a directory when its first word (after tree-drawing characters) ends in
    ``/``; its depth is the column of that word, so a name is a child of the nearest line
    above it that starts further left.
    """
    out, stack = [], []                 # stack: (column, path) of the open parents
    for line in section.splitlines():
        if not line.startswith('    ') or not line.strip():
            continue
        body = line[4:]
        col = len(body) - len(body.lstrip(_TREE_CHARS))
        word = body[col:].split(' ', 1)[0]
        if not word.endswith('/'):
            continue
        while stack and stack[-1][0] >= col:
            stack.pop()
        path = '/'.join([p for _, p in stack] + [word.rstrip('/')])
        stack.append((col, word.rstrip('/')))
        out.append(path)
    return out


def _subpackages() -> set[str]:
    return {p.parent.relative_to(ROOT).as_posix() for p in (ROOT / PKG).rglob('__init__.py')
            if '__pycache__' not in p.parts}


def test_tree_parser_reads_nesting():
    """The tree parser gives nested paths from the drawing's columns, skips prose and file
    lines, and closes a branch when a line starts further left."""
    sec = ('Some prose with a/ slash.\n\n'
           '    pkg/       the package\n'
           '    ├── a/     first\n'
           '    │   └── b/ inside a\n'
           '    ├── c/     second\n'
           '    setup.py   a file\n'
           '    docs/      top level\n')
    assert parse_tree(sec) == ['pkg', 'pkg/a', 'pkg/a/b', 'pkg/c', 'docs']


def test_layout_lists_exactly_the_subpackages():
    """Every subpackage of floating_bridge_twin (a directory with an ``__init__.py``) has
    its line in the Layout tree, once, and the tree lists no package directory that is
    not one."""
    listed = parse_tree(_section(_text(), 'Layout'))
    assert len(listed) == len(set(listed)), f'listed twice: {listed}'
    in_pkg = {p for p in listed if p == PKG or p.startswith(PKG + '/')}
    have = _subpackages()
    assert {PKG, f'{PKG}/core', f'{PKG}/core/engines', f'{PKG}/cli'} <= have  # the scan works
    assert in_pkg == have, (f'missing from the Layout: {sorted(have - in_pkg)}; '
                            f'not subpackages: {sorted(in_pkg - have)}')


def test_layout_paths_exist_and_cover_the_top_level():
    """Every directory the Layout lists exists, and every top-level directory that holds
    files under version control is listed."""
    listed = parse_tree(_section(_text(), 'Layout'))
    missing = [p for p in listed if not (ROOT / p).is_dir()]
    assert not missing, f'listed in the Layout but not directories: {missing}'
    try:
        files = subprocess.run(['git', 'ls-files'], cwd=ROOT, capture_output=True, text=True,
                               check=True, timeout=60).stdout.split()
    except (OSError, subprocess.CalledProcessError) as err:
        pytest.skip(f'no git checkout to list the tracked directories: {err}')
    top = {f.split('/', 1)[0] for f in files if '/' in f and not f.startswith('.')}
    assert {'floating_bridge_twin', 'test', 'docs'} <= top, sorted(top)
    assert top <= set(listed), f'top-level directories missing from the Layout: ' \
                               f'{sorted(top - set(listed))}'


def _resolve(dotted: str, star: bool) -> str | None:
    """None when ``floating_bridge_twin<dotted>`` is a module or a module's attribute
    (``star``: an attribute with that prefix); else why not."""
    parts = (PKG + dotted).split('.')
    for cut in range(len(parts), 0, -1):
        mod_name = '.'.join(parts[:cut])
        try:
            obj = importlib.import_module(mod_name)
        except ModuleNotFoundError as err:
            if err.name is not None and not mod_name.startswith(err.name):
                raise               # the module exists but one of its imports is missing
            continue
        rest = parts[cut:]
        for i, name in enumerate(rest):
            last = i == len(rest) - 1
            if last and star:
                if not any(a.startswith(name) for a in dir(obj)):
                    return f'{mod_name} has no name starting with {name!r}'
                return None
            if not hasattr(obj, name):
                return f'{".".join(parts[:cut + i])} has no {name!r}'
            obj = getattr(obj, name)
        return None
    return 'no such module'


def test_dotted_module_paths_resolve():
    """Every ``floating_bridge_twin.x.y[.name]`` in the README imports (and has the name)."""
    found = _DOTTED.findall(_text())
    assert len(found) >= 5, found
    bad = []
    for dotted, star in sorted(set(found)):
        why = _resolve(dotted.rstrip('.'), bool(star))
        if why:
            bad.append(f'{PKG}{dotted}{star}: {why}')
    assert not bad, 'README names that do not resolve:\n' + '\n'.join(bad)


def test_file_paths_exist():
    """Every ``floating_bridge_twin/...`` path and every ``*.py`` file the README names
    exists from the repository root (no bare ``node.py`` of the flat layout)."""
    text = _text()
    paths = set(_SLASHED.findall(text)) | set(_PY_FILE.findall(text))
    assert f'{PKG}/ros/node.py' in paths and 'scripts/make_bags.py' in paths, sorted(paths)
    missing = sorted(p for p in paths if not (ROOT / p).exists())
    assert not missing, 'README paths that do not exist:\n' + '\n'.join(missing)


def test_no_module_name_of_the_flat_layout():
    """No backticked name in the README starts from a module that is gone (the pattern
    itself catches each of them)."""
    for old in _GONE:
        for used in (f'`{old}.x`', f'`{old}.py`', f'`{PKG}.{old}.y`', f'`{PKG}/{old}.py`'):
            assert _GONE_NAME.search(used), used
    for fine in ('`floating_bridge_twin.analysis.prediction.predict`', '`predict(model)`'):
        assert not _GONE_NAME.search(fine), fine
    text = _text()
    hits = [text[m.start():text.find('`', m.start() + 1) + 1] for m in _GONE_NAME.finditer(text)]
    assert not hits, f'README uses module names that no longer exist: {hits}'


_RUNNER = r'''
import sys
blocks = sys.stdin.read().split('\0')
for i, code in enumerate(blocks):
    print(f'--- block {i}', flush=True)
    exec(compile(code, f'README.md python block {i}', 'exec'), {'__name__': '__main__'})
print('--- done', flush=True)
'''


def test_python_blocks_run_as_written():
    """Every fenced ``python`` block of the README runs, each in a fresh namespace, from
    the repository root (one interpreter for all, so the package loads once), and prints."""
    blocks = _PY_BLOCK.findall(_text())
    assert len(blocks) >= 2, 'the Python API and wave-accumulation examples are missing'
    assert any('from floating_bridge_twin.core.engines import step' in b for b in blocks)
    env = dict(os.environ)
    inherited = [p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p]
    env['PYTHONPATH'] = os.pathsep.join([str(ROOT)] + inherited)
    env.setdefault('MPLBACKEND', 'Agg')
    r = subprocess.run([sys.executable, '-c', _RUNNER], input='\0'.join(blocks), cwd=ROOT,
                       env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, f'README example failed:\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}'
    out = r.stdout.split('--- block ')
    assert r.stdout.rstrip().endswith('--- done'), r.stdout[-2000:]
    for i, chunk in enumerate(out[1:]):
        printed = chunk.split('\n', 1)[1].replace('--- done', '').strip()
        assert printed, f'README python block {i} printed nothing'
