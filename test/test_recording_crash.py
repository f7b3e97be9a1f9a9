"""Real failures of the recorder in child processes: a full disk mid-run, and SIGKILL.

A child records with a file-size rlimit (EFBIG mid-run) or is SIGKILLed while recording
at 100 Hz; the partial files must come back with recover / read_messages up to the last
chunk that reached the disk, and recover's rewrite must be a finished file that rosbags
reads.  Messages are CDR from the numpy encoder (io.cdr) and rclpy.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader

from floating_bridge_twin.core.errors import BagError, RecordingError
from floating_bridge_twin.io.mcap_read import read_messages, read_metadata
from floating_bridge_twin.io.recorder import DEFAULT_CHUNK_SIZE, McapRecorder
from floating_bridge_twin.io.recover import recover

serialization = pytest.importorskip('rclpy.serialization')
from record_helpers import MS, T0, f64  # noqa: E402

REPO = Path(__file__).resolve().parent.parent


def rosbags_read(path):
    """[(topic, log_time_ns)] via rosbags' AnyReader."""
    with AnyReader([Path(path)]) as reader:
        return [(conn.topic, timestamp) for conn, timestamp, _ in reader.messages()]


def child_env():
    env = dict(os.environ)
    env['PYTHONPATH'] = str(REPO) + os.pathsep + env.get('PYTHONPATH', '')
    env['PYTHONDONTWRITEBYTECODE'] = '1'
    return env


# ============================================================================ disk full
_RLIMIT_CHILD = r'''
import json, resource, signal, sys
from floating_bridge_twin.core.errors import RecordingError
import numpy as np
from floating_bridge_twin.io.cdr import float64_multiarray_cdr
from floating_bridge_twin.io.recorder import McapRecorder
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)          # get EFBIG instead of a signal
soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
resource.setrlimit(resource.RLIMIT_FSIZE, (int(sys.argv[2]), hard))
rec = McapRecorder(sys.argv[1], chunk_size=4096, compression='none').open()
rec.register('nodes', 'std_msgs/msg/Float64MultiArray')
written, error = 0, None
for i in range(100000):
    try:
        assert rec.write('nodes', float64_multiarray_cdr(np.full(32, float(i))), 10**18 + i * 10**7)
    except RecordingError as err:
        error = f'{type(err.__cause__).__name__}: {err}'
        break
    written += 1
after = [rec.write('nodes', float64_multiarray_cdr(np.zeros(1)), 2 * 10**18) for _ in range(3)]
rec.close()
print(json.dumps({'written': written, 'error': error, 'after': after,
                  'failed': rec.failed, 'count': rec.counts['nodes']}))
'''


def test_write_error_mid_recording_marks_failed_and_file_stays_recoverable(tmp_path):
    """A real EFBIG mid-run (file-size rlimit in a child) raises RecordingError once.

    Later writes return False and the process carries on; the messages in the
    chunks that reached the disk are recovered from the partial file.
    """
    path = tmp_path / 'limited.mcap'
    limit = 150_000
    proc = subprocess.run([sys.executable, '-c', _RLIMIT_CHILD, str(path), str(limit)],
                          capture_output=True, text=True, timeout=60, env=child_env())
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result['error'] and 'limited.mcap' in result['error']
    assert 'OSError' in result['error'] or 'Error' in result['error']
    assert result['after'] == [False, False, False]
    assert result['failed'] and result['count'] == result['written']
    assert path.stat().st_size <= limit
    summary = recover(path)
    assert not summary.complete
    per_chunk = 4096 // 300 + 2
    assert result['written'] - 2 * per_chunk <= summary.message_count <= result['written']
    values = [int(m.message.data[0]) for m in read_messages(path)]
    assert values == list(range(summary.message_count))


# ============================================================================ crash safety
def test_chunks_reach_the_disk_while_recording(tmp_path):
    """While still open, the file already holds everything but the chunk in progress.

    With the default 0.5 s flush interval (log time), messages older than ~0.5 s
    are on disk; with a size-only policy a 4 KiB chunk is flushed once full.
    """
    path = tmp_path / 'open.mcap'
    rec = McapRecorder(path).open()
    rec.register('speed', 'std_msgs/msg/Float64')
    for i in range(120):                                       # 1.2 s of 100 Hz log time
        rec.write('speed', f64(i), T0 + i * 10 * MS)
    seen = recover(path)
    assert not seen.complete
    assert 100 <= seen.message_count <= 120
    rec.close()
    assert recover(path).message_count == 120

    path2 = tmp_path / 'size.mcap'
    rec2 = McapRecorder(path2, chunk_size=4096, flush_interval_ns=None,
                        compression='none').open()
    rec2.register('speed', 'std_msgs/msg/Float64')
    for i in range(400):                                       # ~16 kB of records
        rec2.write('speed', f64(i), T0 + i)
    seen2 = recover(path2).message_count
    assert 400 - 4096 // 30 <= seen2 < 400
    rec2.close()
    assert DEFAULT_CHUNK_SIZE == 64 * 1024


_SIGKILL_CHILD = r'''
import sys, time
import numpy as np
from floating_bridge_twin.io.cdr import float64_multiarray_cdr
from floating_bridge_twin.io.recorder import McapRecorder
rec = McapRecorder(sys.argv[1], metadata={'params': {'rate_hz': '100.0'}}).open()
topics = ['t%02d' % k for k in range(12)]
for t in topics:
    rec.register(t, 'std_msgs/msg/Float64MultiArray')
start = time.monotonic()
i = 0
while True:
    log_time = 10**18 + i * 10**7                              # synthetic 100 Hz log time
    for t in topics:
        rec.write(t, float64_multiarray_cdr(np.full(8, float(i))), log_time)
    i += 1
    print(i * len(topics), flush=True)
    delay = start + i * 0.01 - time.monotonic()                # real 100 Hz pacing
    if delay > 0:
        time.sleep(delay)
'''


def test_sigkill_loses_at_most_the_last_chunk(tmp_path, capsys):
    """A recorder SIGKILLed after ~1.5 s at 100 Hz x 12 topics keeps all but < 1 s of data.

    Summary-based readers fail on the truncated file; recover() and read_messages()
    stream it, and recover(out_path=...) rewrites a finished file that rosbags opens.
    """
    path = tmp_path / 'killed.mcap'
    proc = subprocess.Popen([sys.executable, '-c', _SIGKILL_CHILD, str(path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=child_env())
    written = 0
    deadline = time.monotonic() + 30
    try:
        for line in proc.stdout:
            written = int(line)
            if written >= 12 * 150 or time.monotonic() > deadline:
                break
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait(timeout=10)
        proc.stdout.close()
        stderr = proc.stderr.read()
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL, stderr
    assert written >= 12 * 150, stderr

    with pytest.raises(Exception):
        with AnyReader([path]) as reader:
            list(reader.messages())

    summary = recover(path)
    one_second = 12 * 100
    lost = written - summary.message_count
    with capsys.disabled():
        print(f'\n[sigkill] written before kill: {written}, recovered: '
              f'{summary.message_count}, lost: {lost} messages = {lost / 12 / 100:.2f} s')
    assert not summary.complete
    assert summary.message_count >= written - one_second
    assert summary.message_count <= written + 2 * 12          # the child ran on for a tick
    assert summary.metadata == {'params': {'rate_hz': '100.0'}}
    assert set(summary.counts) == {f't{k:02d}' for k in range(12)}
    assert summary.topics['t00'] == 'std_msgs/msg/Float64MultiArray'
    ticks = -(-summary.message_count // 12)            # a chunk may end inside a tick
    assert summary.last_log_time_ns == 10**18 + (ticks - 1) * 10**7

    msgs = list(read_messages(path))
    assert len(msgs) == summary.message_count
    assert [m.log_time_ns for m in msgs] == sorted(m.log_time_ns for m in msgs)
    assert all(m.message.data[0] == (m.log_time_ns - 10**18) // 10**7 for m in msgs)
    with pytest.raises(BagError, match='not a finished MCAP'):
        list(read_messages(path, allow_truncated=False))

    clean = tmp_path / 'clean.mcap'
    again = recover(path, clean)
    assert again.out_path == clean.resolve()
    assert recover(clean).complete
    got = rosbags_read(clean)
    assert len(got) == summary.message_count
    assert read_metadata(clean) == {'params': {'rate_hz': '100.0'}}
    with pytest.raises(RecordingError, match='already exists'):
        recover(path, clean)


_CUT_CHILD = r'''
import json, resource, signal, sys
import numpy as np
from floating_bridge_twin.core.errors import RecordingError
from floating_bridge_twin.io.cdr import float64_multiarray_cdr
from floating_bridge_twin.io.recorder import McapRecorder
path, limit = sys.argv[1], int(sys.argv[2])
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)          # get EFBIG instead of a signal
if limit:
    resource.setrlimit(resource.RLIMIT_FSIZE,
                       (limit, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))
rec = McapRecorder(path, chunk_size=4096, compression='none', flush_interval_ns=None).open()
rec.register('nodes', 'std_msgs/msg/Float64MultiArray')
written = 0
for i in range(400):
    try:
        if not rec.write('nodes', float64_multiarray_cdr(np.full(32, float(i))),
                         10**18 + i * 10**7):
            break
    except RecordingError:
        break
    written += 1
rec.close()
print(json.dumps({'written': written, 'count': rec.counts['nodes']}))
'''


def test_failed_write_leaves_only_messages_counted_as_written(tmp_path):
    """A size limit just past the end of chunk 3 (inside the message index written with
    it): the write that closes chunk 3 fails although the whole chunk, with the message
    whose write raised, reached the disk.  The recorder cuts the file back to the end of
    chunk 2, so recover finds exactly the messages of chunks 0-2, never more than the
    recorder counted as written.  (Chunks close on size only, so the layout is the same
    as in an unlimited reference run.)"""
    from mcap.reader import make_reader
    ref = tmp_path / 'ref.mcap'
    proc = subprocess.run([sys.executable, '-c', _CUT_CHILD, str(ref), '0'],
                          capture_output=True, text=True, timeout=60, env=child_env())
    assert proc.returncode == 0, proc.stderr
    with open(ref, 'rb') as f:
        reader = make_reader(f)
        chunks = sorted(reader.get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
        times = [m.log_time for _, _, m in reader.iter_messages()]
    per_chunk = [sum(1 for t in times if c.message_start_time <= t <= c.message_end_time)
                 for c in chunks[:4]]
    limit = chunks[3].chunk_start_offset + chunks[3].chunk_length + 5
    path = tmp_path / 'cut.mcap'
    proc = subprocess.run([sys.executable, '-c', _CUT_CHILD, str(path), str(limit)],
                          capture_output=True, text=True, timeout=60, env=child_env())
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result['written'] == result['count'] == sum(per_chunk) - 1
    assert path.stat().st_size == chunks[3].chunk_start_offset
    summary = recover(path)
    assert summary.message_count == sum(per_chunk[:3]) <= result['written']
    assert summary.status.truncated and not summary.status.damaged
