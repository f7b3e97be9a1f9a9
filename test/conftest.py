"""Shared pytest setup.

- Makes the package importable when pytest is run from elsewhere than the repository
  root (``python -m pytest`` from the root already has it on sys.path).
- ``serial`` marks the tests that assert wall-clock rates or timings (a twin's 100 Hz,
  stall catch-up, kills at random instants). ``make test`` runs every other test on two
  pytest-xdist workers, then the ``serial`` ones alone, so that no rate is measured while
  another test holds the second core.
- Under xdist each worker gets its own slice of ROS domain ids (``proc_helpers.ros_domain``)
  and localhost-only discovery, so twins started by two workers never see each other.
- Under ``--dist loadgroup`` (``make test``) every test that uses a module-scoped fixture
  of its own module (a recording made by a twin, a built wheel, a colcon workspace) is
  grouped with the other tests of that module (``xdist_group`` named after the file), so
  the fixture is built once on one worker instead of once on each; xdist sends the groups
  first (largest first) and the single tests after them, which fill in the end.
"""

import os
import sys
from pathlib import Path

_ROOT = str(Path(__file__).resolve().parent.parent)
if _ROOT not in sys.path:
    sys.path.insert(0, _ROOT)
_TEST = str(Path(__file__).resolve().parent)
if _TEST not in sys.path:
    sys.path.insert(0, _TEST)

if os.environ.get('PYTEST_XDIST_WORKER'):
    from proc_helpers import ros_domain
    os.environ['ROS_DOMAIN_ID'] = str(ros_domain())
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'


def _uses_own_module_fixture(item) -> bool:
    """Whether ``item`` asks (directly or through other fixtures) for a fixture that is
    module-scoped, not autouse, and defined in the item's own test file."""
    info = getattr(item, '_fixtureinfo', None)
    if info is None:
        return False
    path = str(item.path)
    for name in info.names_closure:
        for fd in info.name2fixturedefs.get(name, ()):
            func = getattr(fd, 'func', None)
            code = getattr(func, '__code__', None)
            if (fd.scope == 'module' and not getattr(fd, '_autouse', False)
                    and code is not None and code.co_filename == path):
                return True
    return False


def pytest_collection_modifyitems(config, items):
    import pytest
    for item in items:
        if _uses_own_module_fixture(item):
            item.add_marker(pytest.mark.xdist_group(item.path.stem))


def pytest_configure(config):
    config.addinivalue_line(
        'markers', 'serial: asserts wall-clock rates or timings; `make test` runs it alone, '
                   'after the parallel phase')
