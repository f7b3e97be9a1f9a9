"""Copy of the package's source files for the tests that build it (wheel, colcon)."""

import shutil
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def copy_sources(names, dest: Path) -> None:
    """Copy ROOT/name for each name into dest (directories without caches or egg-info)."""
    ignore = shutil.ignore_patterns('__pycache__', '*.pyc', '*.egg-info')
    for name in names:
        p = ROOT / name
        if p.is_dir():
            shutil.copytree(p, dest / name, ignore=ignore)
        else:
            shutil.copy2(p, dest / name)
