"""SIGKILL at 20 random (seeded) instants: every recording comes back up to its last chunk.

Each run starts the twin in a separate process (``floating-bridge-twin twin``, wall
clock, inputs read straight from ``bags/realistic_crossing_50t.mcap`` with
``input_bag`` so no discovery is needed, ``record_path`` set; the reference bridge of
``reference_50t_coefficients.yaml``: the test is about the recording, and its rates hold
on a loaded machine with the coefficient step, a third of the default bem one) on a random
``ROS_DOMAIN_ID`` with localhost discovery, and SIGKILLs it at a random instant
between 0.05 s and 2 s after its recording file appears (two runs at a time, so the
whole test stays well under a minute).  The recorder closes a chunk every 0.5 s, so
each file must give back, with ``floating-bridge-twin recover --out``, everything up to
about half a second before the kill.  What comes back is checked against things that
do not depend on the recorder: the kill time, the source bag (read with rosbags), the
configured rates (100 Hz poses, 10 Hz markers, 1 Hz diagnostics), and rosbags reading
the rewritten file.
"""

import json
import os
import random
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from proc_helpers import sigkill, ros_domain

pytestmark = pytest.mark.serial   # rates and kill instants in wall-clock time

ROOT = Path(__file__).resolve().parent.parent
BAG = ROOT / 'bags' / 'realistic_crossing_50t.mcap'
SEED = 20261212
RUNS = 20
INPUTS = ('/vehicle/speed', '/vehicle/position', '/vehicle/mass')
#: Largest loss allowed, s: the 0.5 s chunk interval plus scheduling slack on a loaded
#: machine (the tick that closes a chunk may come late).
MAX_LOSS_S = 1.2


def _env():
    return dict(os.environ, PYTHONPATH=str(ROOT), ROS_DOMAIN_ID=str(ros_domain()),
                ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')


def _kill_once(tmp: Path, delay_s: float) -> dict:
    """Start the twin recording to tmp/run.mcap, SIGKILL it delay_s after the file
    appears, recover it with the CLI; returns what the test checks."""
    tmp.mkdir()
    rec = tmp / 'run.mcap'
    proc = subprocess.Popen(
        [sys.executable, '-m', 'floating_bridge_twin.cli', 'twin', '--ros-args',
         '--params-file', str(ROOT / 'msg_config' / 'twin_params.yaml'),
         '-p', f'input_bag:={BAG}', '-p', f'record_path:={rec}',
         '-p', f"config:={ROOT / 'msg_config' / 'reference_50t_coefficients.yaml'}"],
        env=_env(), cwd=tmp, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        end = time.monotonic() + 60.0
        while not (rec.exists() and rec.stat().st_size > 0):
            assert proc.poll() is None, 'twin exited early'
            assert time.monotonic() < end, 'no recording file after 60 s'
            time.sleep(0.01)
        appeared_ns = time.time_ns()
        time.sleep(delay_s)
        assert proc.poll() is None, 'twin exited early'
        kill_ns = time.time_ns()
    finally:
        sigkill(proc, timeout_s=30.0)
    assert proc.returncode == -signal.SIGKILL
    out = tmp / 'fixed.mcap'
    res = subprocess.run([sys.executable, '-m', 'floating_bridge_twin.cli', 'recover',
                          str(rec), '--out', str(out)], env=_env(), cwd=tmp,
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    return {'rec': rec, 'out': out, 'summary': json.loads(res.stdout),
            'appeared_ns': appeared_ns, 'kill_ns': kill_ns, 'delay_s': delay_s}


def _bag_log_times():
    from rosbags.highlevel import AnyReader
    times = {t: [] for t in INPUTS}
    with AnyReader([BAG]) as reader:
        for c, t, _ in reader.messages():
            if c.topic in times:
                times[c.topic].append(t)
    return {k: sorted(v) for k, v in times.items()}


@pytest.fixture(scope='module')
def killed_runs(tmp_path_factory):
    rng = random.Random(SEED)
    delays = [rng.uniform(0.05, 2.0) for _ in range(RUNS)]
    base = tmp_path_factory.mktemp('sigkill')
    # one run at a time: a second twin starting up (or recovering) beside a running one
    # takes its CPU for the whole of a short run, which is not what the rates check
    with ThreadPoolExecutor(max_workers=1) as pool:
        futures = [pool.submit(_kill_once, base / f'run{i:02d}', d)
                   for i, d in enumerate(delays)]
        return [f.result() for f in futures]


def test_twenty_random_sigkills_recover_up_to_the_last_chunk(killed_runs):
    """For each of the 20 kills: the file is unfinished; recover gets back data up to
    at most MAX_LOSS_S before the kill (or, killed before the first chunk closed, no
    message at all, which only happens within MAX_LOSS_S of the file appearing); the
    rewritten file is read by rosbags with the same per-topic counts as recover
    reported and log times that never go back within a topic."""
    from rosbags.highlevel import AnyReader
    losses = []
    for run in killed_runs:
        s = run['summary']
        assert s['complete'] is False, s
        assert s['skipped_chunks'] == 0, s
        assert 'floating_bridge_twin.parameters' in s['metadata_records']
        if s['message_count'] == 0:
            assert (run['kill_ns'] - run['appeared_ns']) * 1e-9 < MAX_LOSS_S, run
            continue
        loss_s = (run['kill_ns'] - s['last_log_time_ns']) * 1e-9
        losses.append(loss_s)
        assert -0.05 < loss_s < MAX_LOSS_S, (run['delay_s'], loss_s)
        counts, last = {}, {}
        with AnyReader([run['out']]) as reader:
            for c, t, _ in reader.messages():
                counts[c.topic] = counts.get(c.topic, 0) + 1
                assert t >= last.get(c.topic, 0), f'{c.topic}: log time goes back'
                last[c.topic] = t
        assert counts == s['counts'], (counts, s['counts'])
    print(f'{len(losses)} runs with data; loss before the kill: min {min(losses):.3f} s, '
          f'max {max(losses):.3f} s')
    assert len(losses) >= RUNS // 2, 'most kills should come after the first chunk'


def test_recovered_counts_agree_with_the_rates_and_the_bag(killed_runs):
    """In every recovered file with >= 0.5 s of poses: one displacement per pose (+-1,
    the cut), poses at 100 Hz (median interval within 20 %, and at least half the ticks
    over the span even with a stall of the killed process on a shared machine), markers
    at 10 Hz (at most 20 % over, at least half), diagnostics at 1 Hz (within rounding),
    and each input topic a prefix
    of the bag's messages shifted by one common offset (the node feeds the bag by node
    time), read with the project's reader from the truncated original."""
    from floating_bridge_twin.io.mcap_read import read_messages
    bag = _bag_log_times()
    checked = 0
    for run in killed_runs:
        got = {}
        for m in read_messages(run['rec']):
            got.setdefault(m.topic, []).append(m.log_time_ns)
        assert {k: len(v) for k, v in got.items()} == run['summary']['counts']
        poses = got.get('/bridge/pontoon_poses', [])
        if len(poses) < 2 or (poses[-1] - poses[0]) * 1e-9 < 0.5:
            continue
        checked += 1
        span = (poses[-1] - poses[0]) * 1e-9
        assert abs(len(poses) - len(got['/bridge/node_displacements'])) <= 1
        # the tick period from the median interval: a single stall of the killed process
        # (start-up, a shared machine) removes ticks from a short span but not the period
        period = float(np.median(np.diff(np.array(poses)))) * 1e-9
        assert 1 / 120.0 <= period <= 1 / 80.0, (period, span)
        rate = (len(poses) - 1) / span
        assert rate >= 50.0, (rate, span)
        n_mk = len(got.get('/bridge/markers', []))
        # markers: at most markers_hz, at least half of it (a stall swallows ticks)
        assert 0.5 * 10.0 * span - 1.5 <= n_mk <= 1.2 * 10.0 * span + 1.5, (n_mk, span)
        assert abs(len(got.get('/diagnostics', [])) - span) <= 1.5
        offset = None
        for topic in INPUTS:
            rec_t = got.get(topic, [])
            if not rec_t:
                continue
            if offset is None:
                offset = rec_t[0] - bag[topic][0]
            assert [t - offset for t in rec_t] == bag[topic][:len(rec_t)], topic
    assert checked >= RUNS // 3, checked
