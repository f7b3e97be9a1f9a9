"""Shared pytest setup for the core cross-check tests.

Only makes the package importable when pytest is run from elsewhere than the
repository root (``python -m pytest`` from the root already has it on sys.path).
"""

import sys
from pathlib import Path

_ROOT = str(Path(__file__).resolve().parent.parent)
if _ROOT not in sys.path:
    sys.path.insert(0, _ROOT)
