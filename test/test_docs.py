"""The repository's references stay inside it, and its citations of docs/physics.md exist.

Every text file of the repository (package, tests, scripts, benchmarks, configuration,
README files, docs) is scanned:

- no file names a path outside the repository (the design and source folders the code
  was first written against, or a parent-directory escape into them);
- every ``*.md`` file a file names is a file of the repository (or one the code writes:
  ``summary.md``, ``sweep.md``, ``tables.md``), so a citation of a document that is not
  shipped fails here;
- ``physics.md`` is always cited by its repository path ``docs/physics.md``;
- every ``docs/physics.md section N`` (also ``sections N-M``) names a numbered heading
  of docs/physics.md.
"""

import os
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: This file names the patterns it looks for; it is scanned only for outside paths.
THIS = Path(__file__).resolve().relative_to(ROOT).as_posix()
PHYSICS = ROOT / 'docs' / 'physics.md'

#: Directories that are not part of the repository's content (build output, caches, venvs).
_SKIP_DIRS = {'.git', '.venv', 'venv', 'out', 'build', 'install', 'log', '__pycache__',
              '.pytest_cache', '.hypothesis', 'dist'}
_SKIP_SUFFIXES = {'.mcap', '.png', '.rrd', '.pyc', '.whl', '.gz', '.so'}
_MAX_BYTES = 4 << 20

#: Paths outside the repository. Built from pieces so that this file does not match itself.
_OUTSIDE = [re.compile(p) for p in (
    'shared' + r'/design', 'shared' + r'/source', r'\.\./' + 'shared', r'\.\./source/',
    r'(?<![\w.])/work' + r'/')]

#: ``*.md`` names the code writes as outputs, not files of the repository.
_GENERATED_MD = {'summary.md', 'sweep.md', 'tables.md', 'depth.md'}

#: Files of changes being merged separately that still cite a bare ``physics.md``; the
#: lead points them at docs/physics.md after merging and then removes them here (the
#: test below fails when an entry no longer needs to be here).

_MD_TOKEN = re.compile(r'(?<![\w/.-])([\w][\w./-]*\.md)\b')
_BARE_PHYSICS = re.compile(r'(?<!docs/)\bphysics\.md')
_CITATION = re.compile(
    r'docs/physics\.md[\'`"]*,?\s+sections?\s+(\d+(?:\.\d+)*)'
    r'(?:\s*(?:-|to|and)\s*(\d+(?:\.\d+)*))?')
_HEADING = re.compile(r'^#{2,}\s+(\d+(?:\.\d+)*)\.?\s', re.MULTILINE)


def _text_files():
    """(relative posix path, text) of every text file of the repository."""
    out = []
    for dirpath, dirnames, filenames in os.walk(ROOT):
        dirnames[:] = sorted(d for d in dirnames
                             if d not in _SKIP_DIRS and not d.endswith('.egg-info'))
        for name in sorted(filenames):
            if name == '.git':          # a worktree's link to its repository
                continue
            p = Path(dirpath) / name
            if p.suffix in _SKIP_SUFFIXES or p.is_symlink() or p.stat().st_size > _MAX_BYTES:
                continue
            try:
                text = p.read_text(encoding='utf-8')
            except UnicodeDecodeError:
                continue
            out.append((p.relative_to(ROOT).as_posix(), text))
    return out


def _line(text: str, pos: int) -> int:
    return text.count('\n', 0, pos) + 1


def _sections() -> set[str]:
    return set(_HEADING.findall(PHYSICS.read_text(encoding='utf-8')))


def test_the_scan_sees_the_repository():
    """The scan covers the package, tests, scripts, benchmarks, README files and docs
    (a walk that found nothing would pass every check below)."""
    files = {f for f, _ in _text_files()}
    for want in ('README.md', 'bags/README.md', 'benchmarks/README.md', 'docs/physics.md',
                 'docs/validation.md', 'floating_bridge_twin/core/dynamics.py',
                 'floating_bridge_twin/core/engines/fast_qp.py', 'test/test_docs.py',
                 'scripts/validation.py', 'benchmarks/bench_step.py'):
        assert want in files, want


def test_no_file_refers_outside_the_repository():
    """No text file names the design or source folders outside the repository."""
    bad = []
    for rel, text in _text_files():
        for pat in _OUTSIDE:
            for m in pat.finditer(text):
                bad.append(f'{rel}:{_line(text, m.start())}: {m.group(0)!r}')
    assert not bad, 'references outside the repository:\n' + '\n'.join(bad)


def test_every_cited_markdown_file_is_in_the_repository():
    """Every ``*.md`` named in a file resolves from the repository root or from the
    naming file's directory (outputs the code writes excepted)."""
    files = _text_files()
    bad = []
    for rel, text in files:
        if rel == THIS:
            continue
        here = (ROOT / rel).parent
        for m in _MD_TOKEN.finditer(text):
            tok = m.group(1)
            if Path(tok).name in _GENERATED_MD or tok == 'physics.md':
                continue                # a bare physics.md: the next test's concern
            if (ROOT / tok).is_file() or (here / tok).is_file():
                continue
            bad.append(f'{rel}:{_line(text, m.start())}: {tok}')
    assert not bad, 'markdown files named but not in the repository:\n' + '\n'.join(bad)


def test_physics_is_cited_by_its_repository_path():
    """``physics.md`` is always written ``docs/physics.md``: a bare name reads as the
    design document outside the repository."""
    bad = []
    for rel, text in _text_files():
        if rel in ('docs/physics.md', THIS):
            continue
        hits = [m.start() for m in _BARE_PHYSICS.finditer(text)]
        bad += [f'{rel}:{_line(text, p)}' for p in hits]
    assert not bad, 'bare physics.md (write docs/physics.md):\n' + '\n'.join(bad)


def test_cited_sections_exist():
    """Every ``docs/physics.md section N`` (and each section of ``sections N-M``) cited
    anywhere is a numbered heading of docs/physics.md; the package cites some."""
    have = _sections()
    assert {str(i) for i in range(1, 12)} <= have, sorted(have)
    bad, cited = [], set()
    for rel, text in _text_files():
        for m in _CITATION.finditer(text):
            lo, hi = m.group(1), m.group(2)
            want = [lo]
            if hi is not None:
                if lo.isdigit() and hi.isdigit():
                    want = [str(i) for i in range(int(lo), int(hi) + 1)]
                else:
                    want = [lo, hi]
            for sec in want:
                if rel.startswith('floating_bridge_twin/'):
                    cited.add(sec)
                if sec not in have:
                    bad.append(f'{rel}:{_line(text, m.start())}: section {sec}')
    assert not bad, 'cited sections missing from docs/physics.md:\n' + '\n'.join(bad)
    assert {'3', '4', '5', '8'} <= cited, sorted(cited)


def test_citation_pattern_reads_the_forms_used():
    """The citation pattern reads single sections, ranges and line breaks inside a
    docstring, and the bare-name pattern leaves ``docs/physics.md`` alone."""
    text = ('(docs/physics.md section 5) docs/physics.md sections 3-4\n'
            'the docs/physics.md\n    section 12.3 docs/physics.md section 7\'s formula')
    got = [(m.group(1), m.group(2)) for m in _CITATION.finditer(text)]
    assert got == [('5', None), ('3', '4'), ('12.3', None), ('7', None)]
    assert not _BARE_PHYSICS.search('see docs/physics.md')
    assert _BARE_PHYSICS.search('see physics.md section 2')
