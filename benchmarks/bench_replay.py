"""Replay throughput (messages/s) and peak memory for long twin recordings.

    .venv/bin/python benchmarks/bench_replay.py [--hours 1.0] [--keep]

Writes synthetic recordings at 100 Hz with ``scripts/make_long_recording.py`` into
/tmp (reused if present): a short one (hours / 10) and a long one (``--hours``),
then replays each into a ``.rrd`` in a fresh process and reports, from that one run:
messages per second (wall), the peak resident memory of the replaying process
(``ru_maxrss`` of the child), the ``.rrd`` size, and the ratios long / short
(memory stays bounded if the peak-memory ratio is near 1 while the data grew 10x).
Decoding alone (the io layer's ``read_messages`` over every message) is timed in the same
kind of child process, so the share of decoding in the replay is a ratio of one run.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

_CHILD_REPLAY = r'''
import json, resource, sys, time
from floating_bridge_twin.viz.replay import replay
t = time.perf_counter()
s = replay(sys.argv[1], rrd=sys.argv[2])
wall = time.perf_counter() - t
print(json.dumps({'messages': s.messages, 'frames': s.frames, 'wall_s': wall,
                  'peak_rss_mb': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
'''

_CHILD_READ = r'''
import json, resource, sys, time
from floating_bridge_twin.io.mcap_read import read_messages
t = time.perf_counter()
n = sum(1 for m in read_messages(sys.argv[1]) if not m.topic.endswith('bridge/markers'))
wall = time.perf_counter() - t
print(json.dumps({'messages': n, 'wall_s': wall,
                  'peak_rss_mb': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
'''

_CHILD_BASE = r'''
import json, resource
import floating_bridge_twin.viz.replay
print(json.dumps({'peak_rss_mb': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
'''


def _child(code: str, *args: str) -> dict:
    r = subprocess.run([sys.executable, '-c', code, *args], capture_output=True, text=True,
                       cwd=ROOT, check=False)
    if r.returncode != 0:
        raise SystemExit(f'child failed ({r.returncode}):\n{r.stderr}')
    return json.loads(r.stdout.strip().splitlines()[-1])


def _recording(hours: float, tmp: Path) -> Path:
    path = tmp / f'fbt_bench_{hours:g}h_100hz.mcap'
    if not path.exists():
        t = time.perf_counter()
        subprocess.run([sys.executable, str(ROOT / 'scripts' / 'make_long_recording.py'),
                        str(path), '--hours', str(hours), '--rate', '100'], check=True)
        print(f'generated {path} in {time.perf_counter() - t:.0f} s')
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--hours', type=float, default=1.0, help='long recording, h (default 1)')
    ap.add_argument('--keep', action='store_true', help='keep the .rrd files')
    a = ap.parse_args(argv)
    tmp = Path(tempfile.gettempdir())
    base = _child(_CHILD_BASE)
    rows = {}
    for label, hours in (('short', a.hours / 10.0), ('long', a.hours)):
        mcap = _recording(hours, tmp)
        rrd = tmp / f'fbt_bench_{hours:g}h.rrd'
        rep = _child(_CHILD_REPLAY, str(mcap), str(rrd))
        rd = _child(_CHILD_READ, str(mcap))
        rows[label] = dict(hours=hours, mcap_mb=mcap.stat().st_size / 1e6,
                           rrd_mb=rrd.stat().st_size / 1e6, replay=rep, read=rd)
        if not a.keep:
            rrd.unlink()
    print(f'import baseline (python + rerun + package): {base["peak_rss_mb"]:.0f} MB peak RSS')
    print('| recording | MCAP | messages | replay msg/s | decode-only msg/s | decode share '
          '| replay peak RSS | .rrd |')
    print('|---|---|---|---|---|---|---|---|')
    for label, r in rows.items():
        rep, rd = r['replay'], r['read']
        print(f"| {r['hours'] * 60:g} min at 100 Hz | {r['mcap_mb']:.0f} MB | {rep['messages']} "
              f"| {rep['messages'] / rep['wall_s']:,.0f} | {rd['messages'] / rd['wall_s']:,.0f} "
              f"| {rd['wall_s'] / rep['wall_s']:.2f} | {rep['peak_rss_mb']:.0f} MB "
              f"| {r['rrd_mb']:.0f} MB |")
    s, l_ = rows['short']['replay'], rows['long']['replay']
    b = base['peak_rss_mb']
    above = (l_['peak_rss_mb'] - b) / max(s['peak_rss_mb'] - b, 1.0)
    print(f"long / short: messages {l_['messages'] / s['messages']:.1f}x, replay wall "
          f"{l_['wall_s'] / s['wall_s']:.1f}x, peak RSS "
          f"{l_['peak_rss_mb'] / s['peak_rss_mb']:.2f}x (above the import baseline: "
          f"{above:.2f}x)")
    print(f"replay of the long recording: {l_['wall_s']:.0f} s for "
          f"{rows['long']['hours'] * 3600:.0f} s of data "
          f"({rows['long']['hours'] * 3600 / l_['wall_s']:.1f}x faster than real time)")
    return 0


if __name__ == '__main__':
    sys.exit(main())
