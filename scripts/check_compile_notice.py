#!/usr/bin/env python3
"""Check the fast engine's first-use compile notice on a fresh copy of the package.

Too slow for `make test` (a fresh copy compiles every numba kernel: 10-35 s alone, a
minute on a loaded machine), so it is a script:

    .venv/bin/python scripts/check_compile_notice.py

Copies ``floating_bridge_twin/`` without its ``__pycache__`` into a temporary directory
and takes one fast step there twice, in two processes: the first must print exactly one
stderr line, the notice (``floating_bridge_twin.core.engines.COMPILE_NOTICE``) ending
``done in X s``; the second (the cache now filled) none. Exit 0 when both hold.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CODE = ('from floating_bridge_twin.core.model import BridgeModel\n'
        'from floating_bridge_twin.core.state import equilibrium_state\n'
        'from floating_bridge_twin.core.engines import step\n'
        'm = BridgeModel(pontoons=3)\n'
        'step(m, equilibrium_state(m, vehicle_x=1.0, vehicle_speed=2.0))\n')


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        shutil.copytree(ROOT / 'floating_bridge_twin', Path(tmp) / 'floating_bridge_twin',
                        ignore=shutil.ignore_patterns('__pycache__'))
        env = dict(os.environ, PYTHONPATH=tmp)
        env.pop('NUMBA_CACHE_DIR', None)
        runs = [subprocess.run([sys.executable, '-c', CODE], cwd=tmp, env=env,
                               capture_output=True, text=True, timeout=900) for _ in range(2)]
    first = [ln for ln in runs[0].stderr.splitlines() if ln.strip()]
    ok = (all(r.returncode == 0 for r in runs) and len(first) == 1
          and first[0].startswith('floating_bridge_twin: compiling the fast engine')
          and ' done in ' in first[0] and not runs[1].stderr.strip())
    print('first run :', ' | '.join(first) or '(nothing)')
    print('second run:', runs[1].stderr.strip() or '(nothing)')
    print('OK' if ok else 'FAILED')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
