"""Shared pytest setup.

- Makes the package importable when pytest is run from elsewhere than the repository
  root (``python -m pytest`` from the root already has it on sys.path).
- ``serial`` marks the tests that assert wall-clock rates or timings (a twin's 100 Hz,
  stall catch-up, kills at random instants). ``make test`` runs every other test on two
  pytest-xdist workers, then the ``serial`` ones alone, so that no rate is measured while
  another test holds the second core.
- Under xdist each worker gets its own slice of ROS domain ids (``proc_helpers.ros_domain``)
  and localhost-only discovery, so twins started by two workers never see each other.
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


def pytest_configure(config):
    config.addinivalue_line(
        'markers', 'serial: asserts wall-clock rates or timings; `make test` runs it alone, '
                   'after the parallel phase')
