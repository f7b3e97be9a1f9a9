"""Start-up of the bem memory realisation (``core/radiation.build_radiation``) under load.

Each sample is a fresh process that loads the shipped database of
``msg_config/reference_50t.yaml`` and times :func:`radiation.build_radiation` alone (the
ERA fit, the frequency-domain residues and the passivity check; the database load is
apart). ``--procs 2`` starts two such processes at the same moment, the case of two
twins (or a twin and its assimilation child) starting together on this two-core
machine; OpenBLAS keeps its default thread count (one per core) unless the environment
sets ``OPENBLAS_NUM_THREADS``. Printed: each process's seconds and, per round, the
slowest; the median over ``--rounds`` rounds. Run it beside the numbers of the same run
only (a shared machine): before and after a change, idle and two at once.

``--trees A B`` alternates the checkouts A and B round by round (before and after a change
in one run).

Usage: python benchmarks/bench_bem_startup.py [--procs 1|2] [--rounds 5] [--trees DIR ...]
"""

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def child() -> None:
    """One sample: load the database (untimed), time build_radiation; print JSON."""
    import time

    import yaml

    from floating_bridge_twin.core.hydro_db import load_database
    from floating_bridge_twin.core.radiation import build_radiation
    cfg = ROOT / 'msg_config' / 'reference_50t.yaml'
    hydro = yaml.safe_load(cfg.read_text())['hydro']
    db = load_database(cfg.parent / hydro['database'])
    t0 = time.perf_counter()
    rad = build_radiation(db, db.n_pontoons)
    dt = time.perf_counter() - t0
    print(json.dumps({'build_s': dt, 'states': int(rad.n_states)}))


def round_(procs: int, tree: Path) -> list[float]:
    """``procs`` samples started at once, with the package of the checkout ``tree``."""
    env = {**os.environ, 'PYTHONPATH': str(tree)}
    ps = [subprocess.Popen([sys.executable, str(tree / 'benchmarks' / Path(__file__).name),
                            '--child'], stdout=subprocess.PIPE, env=env, text=True)
          for _ in range(procs)]
    out = []
    for p in ps:
        text, _ = p.communicate()
        if p.returncode:
            raise SystemExit(f'child failed ({p.returncode})')
        out.append(json.loads(text.strip().splitlines()[-1])['build_s'])
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--procs', type=int, default=1, choices=(1, 2))
    ap.add_argument('--rounds', type=int, default=5)
    ap.add_argument('--trees', nargs='+', type=Path, default=[ROOT],
                    help='checkouts to compare, round by round (default: this one); each '
                         'must hold this script')
    ap.add_argument('--child', action='store_true', help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        child()
        return
    print(f'{platform.node()} {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}, '
          f'OPENBLAS_NUM_THREADS={os.environ.get("OPENBLAS_NUM_THREADS", "(default)")}, '
          f'{a.procs} process(es) at once')
    worst = {t: [] for t in a.trees}
    for i in range(a.rounds):
        for t in a.trees:
            s = round_(a.procs, t.resolve())
            worst[t].append(max(s))
            print(f'round {i} {t}: ' + ', '.join(f'{x:.2f} s' for x in s))
    for t, w in worst.items():
        print(f'{t}: median of the slowest per round {statistics.median(w):.2f} s '
              f'(min {min(w):.2f}, max {max(w):.2f})')
    print(f'load now {os.getloadavg()[0]:.1f}')


if __name__ == '__main__':
    main()
