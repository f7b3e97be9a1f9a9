"""Tests of floating_bridge_twin.io.recorder (McapRecorder), with recover and read_messages.

Messages are real: rclpy messages serialised with serialize_message, or the numpy
encoders of io.cdr (the recorder takes CDR bytes only).  Files written by McapRecorder
are read back by independent readers (rosbags' AnyReader and mcap_ros2's
read_ros2_messages), and the failure paths (existing file, path traversal, unwritable
directory, disk full, SIGKILL) are exercised for real: subprocesses are SIGKILLed or run
with a file-size limit.  Bad and damaged files are in test_mcap_read.py.
"""

from __future__ import annotations

import importlib.util
import json
import os
import signal
import struct
import subprocess
import sys
import threading
import time
import tracemalloc
import warnings
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer as RawMcapWriter
from rosbags.highlevel import AnyReader

from floating_bridge_twin.core.errors import BagError, InputError, RecordingError
from floating_bridge_twin.io.msgdefs import MSGDEFS
from floating_bridge_twin.io.cdr import float64_multiarray_cdr, pose_array_cdr
from floating_bridge_twin.io.mcap_read import read_messages, read_metadata
from floating_bridge_twin.io.recorder import DEFAULT_CHUNK_SIZE, McapRecorder
from floating_bridge_twin.io.recover import recover

serialization = pytest.importorskip('rclpy.serialization')
from rosgraph_msgs.msg import Clock  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
MAGIC = b'\x89MCAP0\r\n'
T0 = 1_700_000_000_000_000_000          # a plausible wall-clock epoch, ns
MS = 1_000_000


def _load_helpers():
    """The sample-message helpers of test_msgdefs.py, loaded by path (no package needed)."""
    spec = importlib.util.spec_from_file_location(
        '_fbt_msgdefs_helpers', Path(__file__).with_name('test_msgdefs.py'))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


H = _load_helpers()


def read_ros2_messages(path):
    """mcap_ros2's high-level reader (its module warns on import that it is deprecated)."""
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', DeprecationWarning)
        from mcap_ros2.reader import read_ros2_messages as reader
    return list(reader(str(path)))


def rosbags_read(path):
    """[(topic, msgtype, log_time_ns, plain message)] via rosbags' AnyReader."""
    out = []
    with AnyReader([Path(path)]) as reader:
        for conn, timestamp, raw in reader.messages():
            out.append((conn.topic, conn.msgtype, timestamp,
                        H.to_plain(reader.deserialize(raw, conn.msgtype))))
    return out


def f64(value) -> bytes:
    """CDR of a std_msgs/Float64 from rclpy."""
    return serialization.serialize_message(Float64(data=float(value)))


def f64_array(values) -> bytes:
    """CDR of a std_msgs/Float64MultiArray from the numpy encoder."""
    return float64_multiarray_cdr(np.asarray(values, dtype=float))


def child_env():
    env = dict(os.environ)
    env['PYTHONPATH'] = str(REPO) + os.pathsep + env.get('PYTHONPATH', '')
    env['PYTHONDONTWRITEBYTECODE'] = '1'
    return env


def write_simple(path, n=50, topics=('a', 'b'), **kwargs):
    """Record n Float64 messages per topic at 100 Hz log time; return the recorder."""
    with McapRecorder(path, **kwargs) as rec:
        for topic in topics:
            rec.register(topic, 'std_msgs/msg/Float64')
        for i in range(n):
            for topic in topics:
                assert rec.write(topic, f64(i), T0 + i * 10 * MS)
    return rec


# ============================================================================ round trips
def test_every_type_round_trips_through_independent_readers(tmp_path):
    """Each bundled type, written as rclpy-serialised messages, reads back equal via
    rosbags and mcap_ros2.

    Counts per topic, decoded values, message types and monotonic log times all
    agree; the file carries the ros2 profile and ros2msg / cdr encodings.
    """
    path = tmp_path / 'all.mcap'
    expected: dict[str, list[dict]] = {}
    types = {f'/twin/t{k:02d}': t for k, t in enumerate(sorted(MSGDEFS))}
    with McapRecorder(path, metadata={'params': {'rate_hz': '100.0'}}) as rec:
        for k, msg_type in enumerate(sorted(MSGDEFS)):
            topic = f'/twin/t{k:02d}'
            rec.register(topic, msg_type)
            expected[topic] = [H.sample_message(msg_type, seed) for seed in range(1, 5)]
        step = 0
        for i in range(4):
            for topic, samples in expected.items():
                assert rec.write(topic, H.rclpy_cdr(types[topic], samples[i]), T0 + step * MS)
                step += 1
    assert rec.counts == {t: 4 for t in expected}
    assert rec.paths == [path]

    got = rosbags_read(path)
    assert len(got) == 4 * len(expected)
    stamps = [ts for _, _, ts, _ in got]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    for topic, samples in expected.items():
        mine = [(typ, msg) for t, typ, _, msg in got if t == topic]
        assert [typ for typ, _ in mine] == [types[topic]] * 4
        assert [msg for _, msg in mine] == samples, topic

    msgs = read_ros2_messages(path)
    assert len(msgs) == 4 * len(expected)
    assert [m.log_time_ns for m in msgs] == stamps
    for topic, samples in expected.items():
        mine = [m for m in msgs if m.channel.topic == topic]
        assert [m.schema.name for m in mine] == [types[topic]] * 4
        assert {m.schema.encoding for m in mine} == {'ros2msg'}
        assert {m.channel.message_encoding for m in mine} == {'cdr'}
        assert [H.to_plain(m.ros_msg) for m in mine] == samples, topic

    ours = list(read_messages(path))
    assert [(m.topic, m.log_time_ns) for m in ours] == [(t, s) for t, _, s, _ in got]
    with open(path, 'rb') as f:
        reader = make_reader(f)
        assert reader.get_header().profile == 'ros2'
        assert {m.name: m.metadata for m in reader.iter_metadata()} == {
            'params': {'rate_hz': '100.0'}}


def test_raw_cdr_bytes_are_written_unchanged(tmp_path):
    """CDR bytes from rosbags' serializer are stored byte for byte and decode correctly."""
    msg_type = 'geometry_msgs/msg/PoseArray'
    store = H.rosbags_typestore(msg_type)
    plains = [H.sample_message(msg_type, seed) for seed in range(1, 6)]
    payloads = [bytes(store.serialize_cdr(H.to_rosbags(store, msg_type, p), msg_type))
                for p in plains]
    path = tmp_path / 'raw.mcap'
    with McapRecorder(path) as rec:
        rec.register('poses', msg_type)
        for i, payload in enumerate(payloads):
            assert rec.write('poses', payload, T0 + i * 10 * MS, publish_time_ns=T0 + i)
            assert rec.write('poses', bytearray(payload), T0 + i * 10 * MS + 1)
    with open(path, 'rb') as f:
        stored = [(m.data, m.publish_time) for _, _, m in make_reader(f).iter_messages()]
    assert [d for d, _ in stored[::2]] == payloads
    assert [pt for _, pt in stored[::2]] == [T0 + i for i in range(5)]
    assert [msg for _, _, _, msg in rosbags_read(path)][::2] == plains
    assert [H.to_plain(m.message) for m in read_messages(path)][1::2] == plains


def test_rclpy_serialized_messages_are_recorded(tmp_path):
    """Bytes from rclpy.serialization.serialize_message record and read back via rosbags."""
    serialization = pytest.importorskip('rclpy.serialization')
    geometry_msgs = pytest.importorskip('geometry_msgs.msg')
    std_msgs = pytest.importorskip('std_msgs.msg')
    poses = geometry_msgs.PoseArray()
    poses.header.frame_id = 'world'
    poses.header.stamp.sec = 12
    for k in range(3):
        pose = geometry_msgs.Pose()
        pose.position.x = 1.5 * k
        pose.orientation.z = 0.25
        poses.poses.append(pose)
    path = tmp_path / 'rclpy.mcap'
    with McapRecorder(path) as rec:
        rec.register('poses', 'geometry_msgs/msg/PoseArray')
        rec.register('speed', 'std_msgs/msg/Float64')
        assert rec.write('poses', serialization.serialize_message(poses), T0)
        assert rec.write('speed', serialization.serialize_message(std_msgs.Float64(data=3.25)),
                         T0 + 1)
    got = rosbags_read(path)
    assert got[0][3]['header'] == {'stamp': {'sec': 12, 'nanosec': 0}, 'frame_id': 'world'}
    assert [p['position']['x'] for p in got[0][3]['poses']] == [0.0, 1.5, 3.0]
    assert [p['orientation']['w'] for p in got[0][3]['poses']] == [1.0] * 3
    assert got[1][3] == {'data': 3.25}


# ============================================================================ paths
def test_refuses_to_overwrite_existing_file(tmp_path):
    """An existing file is never replaced unless overwrite=True; the error names the path."""
    path = tmp_path / 'run.mcap'
    path.write_bytes(b'precious')
    with pytest.raises(RecordingError, match='run.mcap.*already exists'):
        McapRecorder(path)
    assert path.read_bytes() == b'precious'
    rec = write_simple(path, n=3, overwrite=True)
    assert rec.counts == {'a': 3, 'b': 3}
    assert len(rosbags_read(path)) == 6


def test_file_created_between_construction_and_open_is_not_clobbered(tmp_path):
    """open() uses exclusive creation, so a file appearing after the check is still safe."""
    path = tmp_path / 'race.mcap'
    rec = McapRecorder(path)
    path.write_bytes(b'other writer')
    with pytest.raises(RecordingError, match='already exists'):
        rec.open()
    assert path.read_bytes() == b'other writer'
    assert rec.failed is not None


def test_path_traversal_outside_root_dir_is_refused(tmp_path):
    """With root_dir, '..', absolute paths and symlinks leading outside are refused."""
    root = tmp_path / 'recordings'
    root.mkdir()
    outside = tmp_path / 'elsewhere'
    outside.mkdir()
    (root / 'link').symlink_to(outside, target_is_directory=True)
    for bad in ('../escape.mcap', 'sub/../../escape.mcap', str(outside / 'x.mcap'),
                'link/x.mcap', '.'):
        with pytest.raises(RecordingError, match='outside root_dir'):
            McapRecorder(bad, root_dir=root)
    rec = write_simple('day1/run.mcap', n=2, root_dir=root)
    assert rec.path == (root / 'day1' / 'run.mcap').resolve()
    assert rec.path.is_file()
    assert not list(outside.iterdir())


def test_parent_directories_are_created(tmp_path):
    """Missing parent directories of the recording path are created."""
    rec = write_simple(tmp_path / 'a' / 'b' / 'c' / 'run.mcap', n=1)
    assert rec.path.is_file()


# ============================================================================ rotation
def test_rotation_by_size(tmp_path):
    """max_bytes splits the recording into run.mcap, run_001.mcap, ...; nothing is lost.

    Every file is finished (rosbags reads it), stays near the limit, repeats the
    metadata and carries every registered channel, even one with no messages.
    """
    path = tmp_path / 'run.mcap'
    limit = 24_000
    with McapRecorder(path, max_bytes=limit, chunk_size=4096, compression='none',
                      metadata={'model': {'pontoons': '12'}}) as rec:
        rec.register('nodes', 'std_msgs/msg/Float64MultiArray')
        rec.register('quiet', 'std_msgs/msg/Float64')
        rec.add_metadata('params', {'rate_hz': '100.0'})
        for i in range(600):
            assert rec.write('nodes', f64_array([float(i)] * 16), T0 + i * 10 * MS)
    paths = rec.paths
    assert len(paths) >= 4
    assert paths[0] == path
    assert [p.name for p in paths[1:3]] == ['run_001.mcap', 'run_002.mcap']
    total = 0
    values = []
    for p in paths:
        assert limit - 4096 - 1024 <= p.stat().st_size <= limit or p == paths[-1]
        got = rosbags_read(p)
        total += len(got)
        values += [int(msg['data'][0]) for _, _, _, msg in got]
        assert read_metadata(p) == {'model': {'pontoons': '12'}, 'params': {'rate_hz': '100.0'}}
        with AnyReader([p]) as reader:
            assert {c.topic for c in reader.connections} == {'nodes', 'quiet'}
    assert total == 600 == rec.counts['nodes']
    assert values == list(range(600))
    assert [int(m.message.data[0]) for m in read_messages(paths)] == list(range(600))


def test_rotation_by_duration(tmp_path):
    """max_duration_ns starts a new file when a file's log-time span would reach it."""
    path = tmp_path / 'run.mcap'
    with McapRecorder(path, max_duration_ns=1_000 * MS) as rec:
        rec.register('speed', 'std_msgs/msg/Float64')
        rec.register('clock', 'rosgraph_msgs/msg/Clock')
        for i in range(350):                                  # 3.5 s at 100 Hz
            t = T0 + i * 10 * MS
            rec.write('speed', f64(i * 0.5), t)
            clock = Clock()
            clock.clock.sec, clock.clock.nanosec = divmod(t, 10**9)
            rec.write('clock', serialization.serialize_message(clock), t)
    assert len(rec.paths) == 4
    counts = {'speed': 0, 'clock': 0}
    for p in rec.paths:
        msgs = read_ros2_messages(p)
        stamps = [m.log_time_ns for m in msgs]
        assert max(stamps) - min(stamps) < 1_000 * MS
        for m in msgs:
            counts[m.channel.topic] += 1
    assert counts == {'speed': 350, 'clock': 350} == rec.counts


# ============================================================================ failures
def test_unwritable_directory_raises_once_then_writes_return_false(tmp_path):
    """A path that cannot be created gives RecordingError; then writes are no-ops (False)."""
    blocker = tmp_path / 'not_a_dir'
    blocker.write_text('a file where a directory should be')
    rec = McapRecorder(blocker / 'run.mcap')
    rec.register('speed', 'std_msgs/msg/Float64')
    with pytest.raises(RecordingError, match='not_a_dir') as info:
        rec.open()
    assert isinstance(info.value.__cause__, OSError)
    assert rec.failed and 'not_a_dir' in rec.failed
    assert rec.write('speed', f64(1.0), T0) is False
    assert rec.add_metadata('params', {'a': 'b'}) is False
    assert rec.counts == {'speed': 0}
    rec.close()
    rec.close()


@pytest.mark.skipif(os.geteuid() == 0, reason='root ignores directory permissions')
def test_read_only_directory(tmp_path):  # pragma: no cover - CI runs as root here
    """A directory without write permission gives RecordingError and a failed recorder."""
    ro = tmp_path / 'ro'
    ro.mkdir()
    ro.chmod(0o500)
    try:
        rec = McapRecorder(ro / 'run.mcap')
        rec.register('speed', 'std_msgs/msg/Float64')
        with pytest.raises(RecordingError, match='run.mcap'):
            rec.open()
        assert rec.failed
        assert rec.write('speed', f64(1.0), T0) is False
    finally:
        ro.chmod(0o700)


@pytest.mark.skipif(not Path('/dev/full').exists(), reason='no /dev/full')
def test_disk_full_at_open():
    """/dev/full (ENOSPC on every write) makes open() raise RecordingError naming it."""
    rec = McapRecorder('/dev/full', overwrite=True)
    rec.register('speed', 'std_msgs/msg/Float64')
    with pytest.raises(RecordingError, match='/dev/full'):
        rec.open()
    assert rec.write('speed', f64(1.0), T0) is False
    rec.close()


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


def test_bad_inputs_raise_input_error_naming_the_problem(tmp_path):
    """Timestamps must be non-negative int ns; topics registered; payloads CDR bytes (a
    dict or an unserialised rclpy message is refused, naming the topic and its type)."""
    geometry_msgs = pytest.importorskip('geometry_msgs.msg')
    with McapRecorder(tmp_path / 'x.mcap') as rec:
        rec.register('speed', 'std_msgs/msg/Float64')
        for bad in (1.5, -1, True, '10', None, 2**64, np.float64(3.0)):
            with pytest.raises(InputError, match='log_time_ns'):
                rec.write('speed', f64(1.0), bad)
        with pytest.raises(InputError, match='publish_time_ns'):
            rec.write('speed', f64(1.0), T0, publish_time_ns=0.5)
        assert rec.write('speed', f64(1.0), np.int64(T0))          # numpy ints are fine
        with pytest.raises(InputError, match="'nope' is not registered"):
            rec.write('nope', f64(1.0), T0)
        with pytest.raises(InputError, match="'speed'.*std_msgs/msg/Float64"):
            rec.write('speed', {'data': 'fast'}, T0)
        rec.register('poses', 'geometry_msgs/msg/PoseArray')
        with pytest.raises(InputError, match=r"'poses'.*PoseArray.*must be CDR bytes.*dict"):
            rec.write('poses', {'poses': [{}, {'position': {'x': 1.0, 'yy': 2.0}}]}, T0)
        with pytest.raises(InputError, match=r"'poses'.*must be CDR bytes.*got PoseArray"):
            rec.write('poses', geometry_msgs.PoseArray(), T0)
        with pytest.raises(InputError, match=r"speed.*must be CDR bytes.*got Float64"):
            rec.write('speed', Float64(data=1.0), T0)
        with pytest.raises(InputError, match='CDR encapsulation'):
            rec.write('speed', b'\xff\xff\x00\x00abcdefgh', T0)
        with pytest.raises(InputError, match='nav_msgs/msg/Odometry'):
            rec.register('odom', 'nav_msgs/msg/Odometry')
        with pytest.raises(InputError, match='already registered'):
            rec.register('speed', 'std_msgs/msg/String')
        rec.register('speed', 'std_msgs/Float64')               # same type, short name: no-op
        with pytest.raises(InputError, match='str -> str'):
            rec.add_metadata('params', {'rate': 100.0})
        assert rec.failed is None
    assert rec.counts == {'speed': 1, 'poses': 0}


def test_numpy_encoded_messages_read_back_as_their_values(tmp_path):
    """Messages from the numpy encoders (io.cdr: float64_multiarray_cdr, pose_array_cdr)
    record as they are and read back through rosbags as the arrays they were built from."""
    path = tmp_path / 'np.mcap'
    values = np.linspace(0.0, 1.0, 7)
    with McapRecorder(path) as rec:
        rec.register('nodes', 'std_msgs/msg/Float64MultiArray')
        rec.register('poses', 'geometry_msgs/msg/PoseArray')
        assert rec.write('nodes', float64_multiarray_cdr(values, 'node'), T0)
        xyz = np.stack([values[:3], np.full(3, np.float32(0.5)), np.zeros(3)], axis=1)
        quat = np.tile([0.0, 0.0, 0.0, 1.0], (3, 1))
        assert rec.write('poses', pose_array_cdr(T0, 'bridge', xyz, quat), T0 + 1)
    got = rosbags_read(path)
    assert got[0][3]['data'] == values.tolist()
    assert got[0][3]['layout']['dim'][0]['label'] == 'node'
    assert got[0][3]['layout']['dim'][0]['size'] == 7
    assert [p['position']['x'] for p in got[1][3]['poses']] == values[:3].tolist()
    assert got[1][3]['poses'][0]['position']['y'] == 0.5
    assert got[1][3]['header']['frame_id'] == 'bridge'


def test_lifecycle_open_close_idempotent(tmp_path):
    """open/finish/close are idempotent, writes need an open recorder, and a with-block
    that raises still leaves a finished, readable file."""
    path = tmp_path / 'life.mcap'
    rec = McapRecorder(path)
    rec.register('speed', 'std_msgs/msg/Float64')
    with pytest.raises(RecordingError, match='not open'):
        rec.write('speed', f64(1.0), T0)
    assert rec.open() is rec.open()
    assert rec.write('speed', f64(1.0), T0)
    rec.finish()
    rec.finish()
    rec.close()
    assert rec.closed and not rec.is_open
    with pytest.raises(RecordingError, match='closed'):
        rec.write('speed', f64(1.0), T0)
    with pytest.raises(RecordingError, match='closed'):
        rec.open()
    path2 = tmp_path / 'raised.mcap'
    with pytest.raises(ZeroDivisionError):
        with McapRecorder(path2) as rec2:
            rec2.register('speed', 'std_msgs/msg/Float64')
            rec2.write('speed', f64(2.0), T0)
            1 / 0
    assert recover(path2).complete
    assert [m.message.data for m in read_messages(path2, allow_truncated=False)] == [2.0]


def test_bad_options_raise_config_error(tmp_path):
    """Nonsensical recorder options are rejected up front, naming the option."""
    from floating_bridge_twin.core.errors import ConfigError
    for kwargs, name in (({'chunk_size': 0}, 'chunk_size'), ({'max_bytes': -5}, 'max_bytes'),
                         ({'max_duration_ns': 1.5}, 'max_duration_ns'),
                         ({'compression': 'gzip'}, 'compression')):
        with pytest.raises(ConfigError, match=name):
            McapRecorder(tmp_path / 'x.mcap', **kwargs)


def test_concurrent_writers_are_serialised(tmp_path):
    """Writes from several threads (a multi-threaded executor) all land in a valid file."""
    path = tmp_path / 'threads.mcap'
    with McapRecorder(path) as rec:
        for k in range(4):
            rec.register(f't{k}', 'std_msgs/msg/Float64')

        def work(k):
            for i in range(250):
                rec.write(f't{k}', f64(i), T0 + i * MS)

        threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    assert rec.counts == {f't{k}': 250 for k in range(4)}
    assert len(rosbags_read(path)) == 1000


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


# ============================================================================ bad files
def test_truncated_files_recover_up_to_the_cut(tmp_path):
    """Cutting a finished file anywhere after the header recovers a prefix of its messages;
    cutting inside the magic or header is a BagError."""
    src = tmp_path / 'full.mcap'
    write_simple(src, n=200, topics=('a',), chunk_size=1024, compression='none')
    data = src.read_bytes()
    header_end = 8 + 9 + struct.unpack('<Q', data[9:17])[0]     # magic + Header record
    previous = 0
    for cut in range(header_end, len(data), max(1, len(data) // 40)):
        part = tmp_path / f'cut_{cut}.mcap'
        part.write_bytes(data[:cut])
        summary = recover(part)
        assert summary.message_count >= previous       # more bytes never give fewer messages
        previous = summary.message_count
        values = [m.message.data for m in read_messages(part)]
        assert values == [float(i) for i in range(len(values))]
    assert previous >= 190
    for cut in (0, 3, 8, 12, header_end - 1):
        part = tmp_path / f'head_{cut}.mcap'
        part.write_bytes(data[:cut])
        with pytest.raises(BagError, match='head_'):
            recover(part)
        with pytest.raises(BagError):
            list(read_messages(part))


@pytest.mark.parametrize('content,match', [
    (b'', 'empty'),
    (b'hello, this is not a bag at all\n' * 10, 'not an MCAP file'),
    (bytes(range(256)) * 8, 'not an MCAP file'),
    (MAGIC + b'\x01' + struct.pack('<Q', 2**62) + b'junk', 'truncated before its MCAP header'),
    (MAGIC + b'\x0f' + struct.pack('<Q', 4) + bytes(4), 'does not start with an MCAP header'),
    (MAGIC + bytes(np.random.default_rng(7).integers(0, 256, 4000, dtype=np.uint8)),
     'MCAP'),
])
def test_garbage_files_raise_bag_error_with_bounded_memory(tmp_path, content, match):
    """Non-MCAP or garbage files give a BagError (no raw traceback, no huge allocation)."""
    path = tmp_path / 'garbage.mcap'
    path.write_bytes(content)
    tracemalloc.start()
    try:
        with pytest.raises(BagError, match=match):
            recover(path)
        with pytest.raises(BagError, match=match):
            list(read_messages(path))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 20 * 2**20


def test_missing_path_and_directory_raise_bag_error(tmp_path):
    """A missing file or a directory is reported as BagError naming it."""
    with pytest.raises(BagError, match='does not exist'):
        recover(tmp_path / 'nope.mcap')
    with pytest.raises(BagError, match='directory'):
        list(read_messages(tmp_path))


def test_corrupt_chunk_is_skipped_by_recover_and_reported_by_read_messages(tmp_path):
    """A flipped byte inside one chunk loses only that chunk in recover(); read_messages
    raises BagError instead of returning silently incomplete data."""
    src = tmp_path / 'flip.mcap'
    write_simple(src, n=300, topics=('a',), chunk_size=1024, compression='none')
    data = bytearray(src.read_bytes())
    data[len(data) // 3] ^= 0xFF
    bad = tmp_path / 'flipped.mcap'
    bad.write_bytes(bytes(data))
    summary = recover(bad)
    assert summary.skipped_chunks == 1
    assert 300 - 1024 // 30 - 5 <= summary.message_count < 300
    with pytest.raises(BagError, match='flipped.mcap'):
        list(read_messages(bad))


def _foreign_mcap(path, schema_encoding, schema_data, message_encoding, payload):
    with open(path, 'wb') as f:
        writer = RawMcapWriter(f)
        writer.start(profile='ros2', library='test')
        schema_id = writer.register_schema('custom/msg/Thing', schema_encoding, schema_data)
        channel_id = writer.register_channel('thing', message_encoding, schema_id)
        writer.add_message(channel_id, T0, payload, T0)
        writer.finish()


@pytest.mark.parametrize('schema_encoding,schema_data,message_encoding,match', [
    ('jsonschema', b'{"type": "object"}', 'json', 'only cdr \\+ ros2msg'),
    ('ros2msg', b'float64 x\nthis is { not a field ]\n', 'cdr', 'could not be parsed'),
    ('ros2msg', b'float64 x\n', 'cdr', 'does not decode'),
])
def test_unknown_or_broken_schema_raises_bag_error(tmp_path, schema_encoding, schema_data,
                                                   message_encoding, match):
    """Files whose schema cannot be decoded (foreign encoding, broken text, short payload)
    give BagError naming the topic, from both read_messages and recover."""
    path = tmp_path / 'foreign.mcap'
    _foreign_mcap(path, schema_encoding, schema_data, message_encoding, b'\x00\x01\x00\x00')
    with pytest.raises(BagError, match=match):
        list(read_messages(path))
    with pytest.raises(BagError, match="'thing'"):
        recover(path)
