"""Tests of floating_bridge_twin.io.recorder (McapRecorder), with recover and read_messages.

Messages are real: rclpy messages serialised with serialize_message, or the numpy
encoders of io.cdr (the recorder takes CDR bytes only).  Files written by McapRecorder
are read back by independent readers (rosbags' AnyReader and mcap_ros2's
read_ros2_messages), and the failure paths (existing file, path traversal, unwritable
directory, disk full at open) are exercised for real.  A full disk mid-run and SIGKILL
are in test_recording_crash.py, bad and damaged files in test_mcap_read.py.
"""

from __future__ import annotations

import importlib.util
import os
import threading
import warnings
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader

from floating_bridge_twin.core.errors import InputError, RecordingError
from floating_bridge_twin.io.msgdefs import MSGDEFS
from floating_bridge_twin.io.cdr import float64_multiarray_cdr, pose_array_cdr
from floating_bridge_twin.io.mcap_read import read_messages, read_metadata
from floating_bridge_twin.io.recorder import McapRecorder
from floating_bridge_twin.io.recover import recover

serialization = pytest.importorskip('rclpy.serialization')
from rosgraph_msgs.msg import Clock  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402
from record_helpers import MS, T0, f64, write_simple  # noqa: E402

REPO = Path(__file__).resolve().parent.parent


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


def f64_array(values) -> bytes:
    """CDR of a std_msgs/Float64MultiArray from the numpy encoder."""
    return float64_multiarray_cdr(np.asarray(values, dtype=float))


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
