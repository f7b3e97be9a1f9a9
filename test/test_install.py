"""``pip install`` of the built wheel into a fresh venv, used from outside the source tree.

The ``wheel`` fixture copies the sources to a temporary directory (the working tree
stays free of build output) and builds the wheel there with ``pip wheel --no-deps
--no-build-isolation --no-index``. The ``venv`` fixture makes a fresh venv (no pip,
no site packages) and installs the wheel into it with pip. By default the venv first
gets the dependency closure of the wheel's ``Requires-Dist`` exactly as this test's
environment has it installed (the pins of requirements.txt): every file of each
distribution in the closure, linked by symlink under real directories, so pip writes
nothing into this environment (Python may add a missing ``.pyc`` to a linked package,
as it would here). pip then installs the wheel offline (``--no-index``,
no pip configuration), resolving every requirement against the venv's installed
distributions: a missing requirement, or a range that excludes a pin, fails there.
This costs ~10 s instead of ~2.5 min and 1.2 GB for a resolution from PyPI;
``FBT_INSTALL_TEST_FULL=1`` does the full PyPI install instead (pip's own
configuration and index).

The commands then run from a directory outside the tree with no ``PYTHONPATH``, no
``AMENT_PREFIX_PATH``, this environment's paths removed from ``PATH`` and
``LD_LIBRARY_PATH``, and the user site off. numba's first compile of the fast
kernels in a fresh install takes ~35 s of CPU (every other test uses the source
tree's cache), so they run with ``NUMBA_DISABLE_JIT=1`` (numba is imported, the
kernels run as Python); ``FBT_INSTALL_TEST_FULL=1`` compiles them.
"""

import ast
import email.parser
import importlib.metadata as md
import json
import os
import re
import signal
import subprocess
import sys
import sysconfig
import threading
import time
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest
from proc_helpers import ros_domain
from tree_helpers import copy_sources
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parent.parent
PKG = 'floating_bridge_twin'
#: What the wheel is built from (setup.py's packages, data_files and MANIFEST.in).
SOURCES = ('package.xml', 'setup.py', 'setup.cfg', 'MANIFEST.in', 'README.md',
           'requirements.txt', 'resource', PKG, 'msg_config', 'bags')
FULL = os.environ.get('FBT_INSTALL_TEST_FULL') == '1'
DEV_PREFIX = Path(sys.prefix)
#: install_requires entries (canonical names) that have no rosdep key: a ROS install
#: gets them with pip. Every other entry must be an exec_depend of package.xml.
NO_ROSDEP_KEY = {'mcap', 'zstandard', 'rerun-sdk', 'foxglove-sdk', 'capytaine', 'dask',
                 'distributed'}
#: rosdep keys of the non-ROS requirements (ros-<pkg> wheels map to <pkg>).
ROSDEP_KEY = {'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'numba': 'python3-numba',
              'pyyaml': 'python3-yaml', 'matplotlib': 'python3-matplotlib',
              'mcap-ros2-support': 'mcap-ros2-support', 'rosbags': 'python3-rosbags-pip',
              'tqdm': 'python3-tqdm', 'threadpoolctl': 'python3-threadpoolctl'}


def _pip_env() -> dict:
    """This environment without pip's settings (offline pip calls see no index or links)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith('PIP_')}
    env.update(PIP_CONFIG_FILE=os.devnull, PIP_DISABLE_PIP_VERSION_CHECK='1', PIP_NO_INPUT='1')
    env.pop('PYTHONPATH', None)
    return env


def _pip(*args, timeout=300, full_config=False):
    env = dict(os.environ) if full_config else _pip_env()
    env.pop('PYTHONPATH', None)
    r = subprocess.run([sys.executable, '-m', 'pip', *args], env=env, capture_output=True,
                       text=True, timeout=timeout)
    assert r.returncode == 0, f'pip {" ".join(args)}\n{r.stdout}\n{r.stderr}'
    return r


@pytest.fixture(scope='module')
def wheel(tmp_path_factory) -> Path:
    """The wheel built from a copy of the sources."""
    tmp = tmp_path_factory.mktemp('build')
    src = tmp / 'src'
    src.mkdir()
    copy_sources(SOURCES, src)
    _pip('wheel', '--no-deps', '--no-build-isolation', '--no-index', '-q',
         '-w', str(tmp / 'dist'), str(src))
    (whl,) = (tmp / 'dist').glob(f'{PKG}-*.whl')
    return whl


def _wheel_metadata(whl: Path):
    with zipfile.ZipFile(whl) as z:
        (name,) = [n for n in z.namelist() if n.endswith('.dist-info/METADATA')]
        return email.parser.Parser().parsestr(z.read(name).decode())


def _runtime_requires(whl: Path) -> list[Requirement]:
    """The wheel's Requires-Dist without the extras' (``test``) entries."""
    reqs = [Requirement(r) for r in _wheel_metadata(whl).get_all('Requires-Dist')]
    return [r for r in reqs if r.marker is None or 'extra' not in str(r.marker)]


def _top_levels(dist: md.Distribution) -> set[str]:
    """The top-level import names that an installed distribution provides."""
    names = set((dist.read_text('top_level.txt') or '').split())
    for f in dist.files or []:
        top = f.parts[0]
        if len(f.parts) > 1 and top not in ('..', '__pycache__') and '.' not in top:
            names.add(top)                      # a package directory
        elif len(f.parts) == 1 and f.suffix in ('.py', '.so', '.pyd'):
            names.add(top.split('.')[0])        # a module file
    return names


def _closure(reqs: list[Requirement]) -> dict[str, md.Distribution]:
    """Installed distributions (this environment) that ``reqs`` need, transitively."""
    found: dict[str, md.Distribution] = {}
    done = set()
    todo = list(reqs)
    while todo:
        req = todo.pop()
        key = (canonicalize_name(req.name), frozenset(req.extras))
        if key in done:
            continue
        done.add(key)
        try:
            dist = md.distribution(req.name)
        except md.PackageNotFoundError:
            pytest.fail(f'{req} (a requirement of the wheel) is not installed here')
        found[key[0]] = dist
        for text in dist.requires or []:
            sub = Requirement(text)
            extras = [''] + sorted(req.extras)
            if sub.marker is None or any(sub.marker.evaluate({'extra': e}) for e in extras):
                todo.append(sub)
    return found


def _wheel_dirs(whl: Path) -> set[tuple[str, ...]]:
    """Directories (relative to the venv) that installing ``whl`` writes into, with their
    parents: site-packages (and its ``__pycache__``), bin, the data_files' directories."""
    site = Path(sysconfig.get_path('purelib')).relative_to(sysconfig.get_path('data'))
    paths = [site / '__pycache__', Path('bin')]
    with zipfile.ZipFile(whl) as z:
        for name in z.namelist():
            parts = Path(name).parts
            if parts[0].endswith('.data') and parts[1] == 'data':
                paths.append(Path(*parts[2:]).parent)
            else:
                paths.append(site)
    return {p.parts[:i] for p in paths for i in range(1, len(p.parts) + 1)}


def _link_closure(dists: dict[str, md.Distribution], venv: Path, real: set) -> int:
    """Link every recorded file of ``dists`` (under this prefix) into ``venv``.

    Each file is linked at its highest directory that is not in ``real``, the
    directories the wheel's install writes into: those are made as real directories,
    so pip writes nothing into this environment. Returns the number of symlinks."""
    prefix = str(DEV_PREFIX)
    lib64 = (DEV_PREFIX / 'lib64').is_symlink()
    points = set()
    for name, dist in dists.items():
        assert dist.files is not None, f'{name} has no RECORD'
        base = str(dist.locate_file(''))
        for f in dist.files:
            rel = os.path.relpath(os.path.normpath(os.path.join(base, f)), prefix)
            parts = tuple(rel.split(os.sep))
            if parts[0] in ('..', 'bin'):
                continue                # outside this prefix; scripts run this interpreter
            if parts[0] == 'lib64' and lib64:
                parts = ('lib',) + parts[1:]
            i = 1
            while i < len(parts) and parts[:i] in real:
                i += 1
            points.add(parts[:i])
    for sub in sorted(real):
        venv.joinpath(*sub).mkdir(exist_ok=True)
    n = 0
    for sub in sorted(points):
        src, dst = DEV_PREFIX.joinpath(*sub), venv.joinpath(*sub)
        if src.exists() and not (dst.exists() or dst.is_symlink()):
            dst.symlink_to(src)
            n += 1
    return n


@pytest.fixture(scope='module')
def venv(wheel, tmp_path_factory) -> Path:
    """A fresh venv with the wheel installed by pip (see the module docstring)."""
    if not FULL and sys.prefix == sys.base_prefix:
        pytest.skip('the offline install links the dependencies of a venv (make test '
                    'runs in .venv); FBT_INSTALL_TEST_FULL=1 installs them from PyPI')
    t0 = time.monotonic()
    venv = tmp_path_factory.mktemp('venv') / 'v'
    subprocess.run([sys.executable, '-m', 'venv', '--without-pip', str(venv)], check=True,
                   timeout=120)
    py = venv / 'bin' / 'python'
    if FULL:
        _pip('--python', str(py), 'install', '-q', str(wheel), timeout=1200, full_config=True)
    else:
        n = _link_closure(_closure(_runtime_requires(wheel)), venv, _wheel_dirs(wheel))
        assert n > 100, n
        _pip('--python', str(py), 'install', '--no-index', '--no-cache-dir', '-q', str(wheel))
    print(f'venv ready in {time.monotonic() - t0:.1f} s', file=sys.stderr)
    return venv


def _venv_env(venv: Path) -> dict:
    """The environment of a user of the venv: nothing of this one's paths or settings."""
    drop = ('PYTHONPATH', 'PYTHONHOME', 'AMENT_PREFIX_PATH', 'COLCON_PREFIX_PATH',
            'VIRTUAL_ENV', '_ROS_WHEELS_BOOTSTRAP_COMPLETE')
    env = {k: v for k, v in os.environ.items() if k not in drop and not k.startswith('PIP_')}

    def strip(var):
        return [p for p in env.get(var, '').split(os.pathsep)
                if p and not Path(p).resolve().is_relative_to(DEV_PREFIX.resolve())]
    env['PATH'] = os.pathsep.join([str(venv / 'bin')] + strip('PATH'))
    env['LD_LIBRARY_PATH'] = os.pathsep.join(strip('LD_LIBRARY_PATH'))
    env.update(VIRTUAL_ENV=str(venv), PYTHONNOUSERSITE='1', PYTHONUNBUFFERED='1',
               ROS_DOMAIN_ID=str(ros_domain()),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    if not FULL:
        env['NUMBA_DISABLE_JIT'] = '1'
    return env


def _start(venv, cwd, *cmd, merge=True, **env) -> subprocess.Popen:
    """``venv/bin/CMD ...`` in ``cwd`` with the venv user's environment (plus ``env``);
    stderr goes into stdout if ``merge``."""
    return subprocess.Popen([str(venv / 'bin' / cmd[0]), *cmd[1:]], cwd=cwd,
                            env={**_venv_env(venv), **env}, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT if merge else subprocess.PIPE, text=True)


def _finish(proc: subprocess.Popen, name: str, timeout=120) -> str:
    """The stdout of ``proc`` once it has ended with status 0 and no traceback."""
    out, err = proc.communicate(timeout=timeout)
    text = out + (err or '')
    assert proc.returncode == 0, f'{name}: status {proc.returncode}\n{text}'
    assert 'Traceback' not in text, text
    return out


def _share(venv) -> Path:
    return venv / 'share' / PKG


# ============================================================================ metadata
def test_requirements_pins_inside_install_requires(wheel):
    """requirements.txt pins exactly the wheel's runtime requirements (same names and
    extras, both ways) and every pin lies in its install_requires range."""
    pins = {}
    for line in (ROOT / 'requirements.txt').read_text().splitlines():
        line = line.split('#', 1)[0].strip()
        if line:
            req = Requirement(line)
            (spec,) = req.specifier
            assert spec.operator == '==', f'{line}: requirements.txt pins with =='
            pins[canonicalize_name(req.name)] = (req.extras, spec.version)
    reqs = {canonicalize_name(r.name): r for r in _runtime_requires(wheel)}
    assert set(pins) == set(reqs)
    for name, req in reqs.items():
        extras, version = pins[name]
        assert extras == req.extras, (name, extras, req.extras)
        assert req.specifier, f'{req}: install_requires gives a range'
        assert req.specifier.contains(version), f'{req} excludes the pin {version}'


def test_third_party_imports_are_install_requires(wheel):
    """Every module outside the standard library that the package imports (anywhere in a
    module, also inside functions) belongs to a distribution in install_requires."""
    provided = set()
    for req in _runtime_requires(wheel):
        provided |= _top_levels(md.distribution(req.name))
    missing = {}
    for path in sorted((ROOT / PKG).rglob('*.py')):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module]
            else:
                continue
            for top in {n.split('.')[0] for n in names}:
                if top != PKG and top not in sys.stdlib_module_names and top not in provided:
                    missing.setdefault(top, []).append(str(path.relative_to(ROOT)))
    assert not missing, f'imports not covered by install_requires: {missing}'


def test_package_xml_exec_depends_match_install_requires(wheel):
    """package.xml's exec_depends are the rosdep keys of install_requires: ros-<pkg>
    wheels are <pkg>, the others map by ROSDEP_KEY; NO_ROSDEP_KEY entries have none."""
    deps = {e.text for e in ET.parse(ROOT / 'package.xml').getroot().iter('exec_depend')}
    want = set()
    for req in _runtime_requires(wheel):
        name = canonicalize_name(req.name)
        if name in NO_ROSDEP_KEY:
            continue
        want.add(name[4:].replace('-', '_') if name.startswith('ros-') else ROSDEP_KEY[name])
    assert deps == want, (sorted(deps - want), sorted(want - deps))


def test_wheel_contents(wheel):
    """The wheel holds the package, the bundled configs and bags under share/, the ament
    index marker and package.xml, and the five console scripts; no tests."""
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        (ep,) = [n for n in names if n.endswith('.dist-info/entry_points.txt')]
        scripts = z.read(ep).decode()
    data = f'{PKG}-0.1.0.data/data/share/'
    for f in sorted((ROOT / 'msg_config').glob('*.yaml')):
        assert f'{data}{PKG}/msg_config/{f.name}' in names, f
    for f in sorted((ROOT / 'bags').glob('*.mcap')):
        assert f'{data}{PKG}/bags/{f.name}' in names, f
    for f in sorted((ROOT / 'msg_config' / 'hydro').glob('*.npz')):
        assert f'{data}{PKG}/msg_config/hydro/{f.name}' in names, f
    assert f'{data}ament_index/resource_index/packages/{PKG}' in names
    assert f'{data}{PKG}/package.xml' in names
    assert f'{PKG}/core/config.py' in names and f'{PKG}/ros/node.py' in names
    assert not any(n.startswith('test/') for n in names)
    for exe in ('floating-bridge-twin', 'twin', 'play', 'replay', 'plot'):
        assert re.search(rf'^{re.escape(exe)} = ', scripts, re.M), exe


# ============================================================================ installed
def test_installed_package_finds_its_data(venv, tmp_path):
    """In the venv, from outside the tree: the package imported is the installed copy,
    config_dir() is the venv's share/floating_bridge_twin/msg_config and the demo's
    default bag is the bundled one."""
    code = ('import floating_bridge_twin as f; '
            'from floating_bridge_twin.core.config import config_dir; '
            'from floating_bridge_twin.cli.demo import _default_bag; '
            'print(f.__file__); print(config_dir()); print(_default_bag())')
    assert not tmp_path.resolve().is_relative_to(ROOT)
    out = _finish(_start(venv, tmp_path, 'python', '-c', code, merge=False), 'python')
    mod, cfg, bag = out.split()
    assert Path(mod).is_relative_to(venv / 'lib') and not Path(mod).is_symlink(), mod
    assert Path(cfg) == _share(venv) / 'msg_config'
    assert Path(bag) == _share(venv) / 'bags' / 'realistic_crossing_50t.mcap'
    assert Path(bag).is_file() and (Path(cfg) / 'reference_50t.yaml').is_file()


def test_installed_console_scripts(venv, tmp_path):
    """The five console scripts of the venv, from outside the tree (concurrently, to
    save time):

    - ``twin`` with input_bag (a bundled bag) and record_path set (and the advice in
      the tick: no child process to start) starts on its bundled default config
      (logged: the venv's reference_50t.yaml, 15 pontoons), runs 1.5 s and SIGINT
      stops it with status 0 and a finished recording;
    - ``play`` of a bundled bag at 40x (another domain) runs to its end, status 0;
    - ``floating-bridge-twin simulate <installed reference_50t.yaml> --duration 0.05
      --csv`` prints the JSON summary of 50 steps of the 15-pontoon bridge, and
      ``plot`` of that CSV history writes its PNGs;
    - ``replay`` of the twin's recording writes an .rrd.
    """
    share = _share(venv)
    bag = share / 'bags' / 'crossing_50t_15ms.mcap'
    rec, csv, rrd, fig = (tmp_path / n for n in ('twin.mcap', 'sim.csv', 'twin.rrd', 'fig'))
    twin = _start(venv, tmp_path, 'twin', '--ros-args', '-p', f'input_bag:={bag}',
                  '-p', f'record_path:={rec}', '-p', 'advice_process:=false')
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(twin.stdout), daemon=True)
    reader.start()
    play = _start(venv, tmp_path, 'play', str(bag), '--rate', '40',
                  ROS_DOMAIN_ID=str(ros_domain()))
    procs = [twin, play]
    try:
        sim = _start(venv, tmp_path, 'floating-bridge-twin', 'simulate',
                     str(share / 'msg_config' / 'reference_50t.yaml'), '--duration', '0.05',
                     '--csv', str(csv), merge=False)
        procs.append(sim)
        run = json.loads(_finish(sim, 'simulate'))['run']
        assert (run['pontoons'], run['steps']) == (15, 50), run
        plot = _start(venv, tmp_path, 'plot', str(csv), '--out', str(fig), '--dpi', '40',
                      '--nodes', '3',
                      '--config', str(share / 'msg_config' / 'reference_50t.yaml'))
        procs.append(plot)
        t_end = time.monotonic() + (300.0 if FULL else 90.0)    # FULL: numba compiles
        while not any('config ' in ln for ln in lines):
            assert twin.poll() is None and time.monotonic() < t_end, ''.join(lines)
            time.sleep(0.1)
        time.sleep(1.5)
        assert twin.poll() is None, ''.join(lines)
        twin.send_signal(signal.SIGINT)
        twin.wait(timeout=30)
        replay = _start(venv, tmp_path, 'replay', str(rec), '--rrd', str(rrd),
                        '--progress', 'off')
        procs.append(replay)
        _finish(play, 'play')
        _finish(plot, 'plot')
        _finish(replay, 'replay')
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    reader.join(timeout=5)
    out = ''.join(lines)
    assert twin.returncode == 0, out
    assert 'Traceback' not in out, out
    (start,) = [ln for ln in lines if 'config ' in ln]
    assert f"config {share / 'msg_config' / 'reference_50t.yaml'}" in start, start
    assert '15 pontoons' in start, start
    assert 'recording finished' in out, out
    assert rrd.stat().st_size > 0
    assert list(fig.glob('*.png'))
