"""Tests of floating_bridge_twin.io.mcap_read: the one MCAP reading path and its damage policy.

Bag input (read_vehicle_bag), recovery (recover) and replay (read_messages) share one
scan, so one damaged file is put through all three and each must do what the policy in
mcap_read's docstring says: a corrupt or oversized chunk is skipped and counted, and is
a BagError naming the file for the readers that hand data on; a cut tail keeps what came
before; damage outside the chunks (data-section CRC) stops the scan.  Files are written
by McapRecorder from rclpy-serialised messages, damaged at offsets found with mcap's own
reader, and what survives is checked with rosbags.  Garbage, truncated and foreign-schema
files (moved here from test_recording.py) give BagError with bounded memory.
"""

from __future__ import annotations

import struct
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer as RawMcapWriter
from rosbags.highlevel import AnyReader

from floating_bridge_twin.core.errors import BagError
from floating_bridge_twin.io.bag_input import read_vehicle_bag
from floating_bridge_twin.io.mcap_read import (MAX_CHUNK_BYTES, McapScan, ReadStatus,
                                               read_messages, read_metadata)
from floating_bridge_twin.io.recorder import McapRecorder
from floating_bridge_twin.io.recover import recover

serialization = pytest.importorskip('rclpy.serialization')
from geometry_msgs.msg import PointStamped  # noqa: E402
from record_helpers import MS, T0, f64, write_simple  # noqa: E402

MAGIC = b'\x89MCAP0\r\n'


def position(stamp_ns: int, x_m: float, frame: str = 'bridge') -> bytes:
    """CDR of a geometry_msgs/PointStamped from rclpy."""
    msg = PointStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 10**9)
    msg.header.frame_id = frame
    msg.point.x = float(x_m)
    return serialization.serialize_message(msg)


def vehicle_recording(path, n=300):
    """A finished recording of the vehicle contract topics (speed 2 m/s at 100 Hz, a
    position fix every 5th tick) in small uncompressed chunks."""
    with McapRecorder(path, chunk_size=1024, compression='none') as rec:
        rec.register('/vehicle/speed', 'std_msgs/msg/Float64')
        rec.register('/vehicle/position', 'geometry_msgs/msg/PointStamped')
        for i in range(n):
            t = T0 + i * 10 * MS
            rec.write('/vehicle/speed', f64(2.0), t)
            if i % 5 == 0:
                rec.write('/vehicle/position', position(t, 0.02 * i), t)
    return path


def chunk_indexes(path):
    """The chunk index of a finished file, read with mcap's own reader."""
    with open(path, 'rb') as f:
        return sorted(make_reader(f).get_summary().chunk_indexes,
                      key=lambda c: c.chunk_start_offset)


def rosbags_count(path) -> int:
    with AnyReader([Path(path)]) as reader:
        return sum(1 for _ in reader.messages())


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


# ============================================================================ the policy
def test_status_of_a_clean_file():
    """A finished, intact file: complete, nothing skipped, every byte read, no
    diagnostic, and the message count rosbags sees; read_metadata and the scan agree."""
    path = Path(__file__).resolve().parent.parent / 'bags' / 'crossing_50t_15ms.mcap'
    with McapScan(path) as scan:
        n = sum(1 for _ in scan.messages())
    st = scan.status
    assert isinstance(st, ReadStatus)
    assert st.complete and not st.truncated and not st.damaged and not st.unreadable
    assert st.diagnostic is None and st.corrupt_chunks == 0 and st.lost_messages == 0
    assert st.bytes_read == st.size_bytes == path.stat().st_size
    assert n == st.messages == rosbags_count(path)
    assert read_metadata(path) == scan.metadata_dict
    st.raise_if_damaged(allow_truncated=False)


def _damage(src: Path, dst: Path, kind: str) -> int:
    """Damage chunk 2 of ``src`` into ``dst``: 'crc' flips a byte inside the chunk's
    records, 'size' makes it claim MAX_CHUNK_BYTES + 1 uncompressed bytes.  Returns how
    many messages the chunk held (from its message index, via mcap's reader)."""
    index = chunk_indexes(src)[2]
    data = bytearray(src.read_bytes())
    if kind == 'crc':
        data[index.chunk_start_offset + index.chunk_length // 2] ^= 0xFF
    else:       # opcode, record length, message start and end time, then uncompressed size
        struct.pack_into('<Q', data, index.chunk_start_offset + 1 + 8 + 16,
                         MAX_CHUNK_BYTES + 1)
    dst.write_bytes(bytes(data))
    with open(src, 'rb') as f:
        reader = make_reader(f)
        held = 0
        for offset in index.message_index_offsets.values():
            f.seek(offset)
            raw = f.read(1 + 8 + 2 + 4)
            held += struct.unpack_from('<I', raw, 11)[0] // 16      # (log time, offset)
        del reader
    return held


@pytest.mark.parametrize('kind,says', [('crc', 'is corrupt'), ('size', 'byte limit')])
def test_one_corrupt_chunk_policy_for_bag_input_recover_and_replay(tmp_path, kind, says):
    """One damaged chunk (a flipped byte failing its CRC, or a claimed size over the cap)
    in a vehicle recording: the scan skips exactly that chunk and counts it; recover
    salvages every other message (rosbags reads its rewrite, same count) and reports the
    chunk; read_messages yields the same messages, then raises BagError naming the file
    and the skipped chunk; read_vehicle_bag raises BagError naming the file: nobody gets
    silently incomplete data."""
    good = vehicle_recording(tmp_path / 'good.mcap')
    total = rosbags_count(good)
    bad = tmp_path / f'bad_{kind}.mcap'
    held = _damage(good, bad, kind)
    assert held > 0

    with McapScan(bad) as scan:
        got = sum(1 for _ in scan.messages())
    st = scan.status
    assert st.corrupt_chunks == 1 and st.damaged and not st.unreadable
    assert got == st.messages == total - held
    assert says in st.diagnostic and 'chunk' in st.diagnostic

    summary = recover(bad, tmp_path / 'salvaged.mcap')
    assert summary.skipped_chunks == 1 and summary.message_count == total - held
    assert summary.status.corrupt_chunks == 1 and says in summary.error
    assert rosbags_count(tmp_path / 'salvaged.mcap') == total - held

    seen = []
    with pytest.raises(BagError, match=rf"bad_{kind}\.mcap.*corrupt.*1 chunk\(s\) skipped"):
        for m in read_messages(bad):
            seen.append(m)
    assert len(seen) == total - held

    with pytest.raises(BagError, match=rf"bad_{kind}\.mcap.*corrupt.*chunk"):
        read_vehicle_bag(bad)



def test_channels_of_a_skipped_chunk_come_from_the_summary(tmp_path):
    """The recorder defines its channels in the first chunk.  With that chunk corrupt, a
    finished file still gives every other message (its channels come from the summary,
    which repeats them; rosbags reads recover's rewrite with the same count); cut short
    (no summary), those messages are counted as lost, not silently dropped."""
    good = vehicle_recording(tmp_path / 'good.mcap')
    total = rosbags_count(good)
    index = chunk_indexes(good)[0]
    data = bytearray(good.read_bytes())
    data[index.chunk_start_offset + index.chunk_length // 2] ^= 0xFF
    bad = tmp_path / 'first_chunk.mcap'
    bad.write_bytes(bytes(data))
    s = recover(bad, tmp_path / 'out.mcap')
    assert s.skipped_chunks == 1 and s.status.lost_messages == 0
    assert 0 < s.message_count < total
    assert rosbags_count(tmp_path / 'out.mcap') == s.message_count
    assert set(s.topics) == {'/vehicle/speed', '/vehicle/position'}
    cut = tmp_path / 'first_chunk_cut.mcap'
    cut.write_bytes(bytes(data[:len(data) // 2]))
    s = recover(cut)
    assert s.skipped_chunks == 1 and s.message_count == 0 and s.status.lost_messages > 0
    assert 'skipped' in s.error and not s.complete
    with pytest.raises(BagError, match='first_chunk_cut.*corrupt'):
        list(read_messages(cut))


def test_truncated_file_policy_for_bag_input_recover_and_replay(tmp_path):
    """The same recording cut at 60 %: read_messages yields a prefix of the full file's
    messages (and refuses with allow_truncated=False, naming the file); recover reports
    it unfinished with the same count; read_vehicle_bag returns truncated=True and a
    prefix of the speeds."""
    good = vehicle_recording(tmp_path / 'good.mcap')
    full = [(m.topic, m.log_time_ns) for m in read_messages(good)]
    raw = good.read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(raw[:len(raw) * 6 // 10])

    part = [(m.topic, m.log_time_ns) for m in read_messages(cut)]
    assert 0 < len(part) < len(full) and part == full[:len(part)]
    with pytest.raises(BagError, match=r"cut\.mcap.*not a finished MCAP"):
        list(read_messages(cut, allow_truncated=False))
    summary = recover(cut)
    assert not summary.complete and summary.status.truncated and not summary.status.damaged
    assert summary.message_count == len(part) and 'SIGKILL' in summary.error
    vi = read_vehicle_bag(cut)
    whole = read_vehicle_bag(good)
    assert vi.truncated and not whole.truncated
    assert 0 < len(vi.speed) < len(whole.speed)
    assert np.array_equal(vi.speed.t_ns, whole.speed.t_ns[:len(vi.speed)])


def test_damage_outside_the_chunks_stops_the_scan(tmp_path):
    """A flipped byte in a message index (outside every chunk, so no chunk CRC sees it)
    fails the data-section CRC: recover still returns every message but reports the
    damage; read_messages and read_vehicle_bag raise BagError saying so."""
    good = vehicle_recording(tmp_path / 'good.mcap')
    total = rosbags_count(good)
    index = chunk_indexes(good)[1]
    offset = min(index.message_index_offsets.values())
    data = bytearray(good.read_bytes())
    data[offset + 1 + 8 + 2 + 4 + 3] ^= 0x10          # inside the first entry's log time
    bad = tmp_path / 'index.mcap'
    bad.write_bytes(bytes(data))
    summary = recover(bad)
    assert summary.message_count == total
    assert summary.status.unreadable and 'data section CRC' in summary.error
    with pytest.raises(BagError, match=r"index\.mcap.*data section CRC"):
        list(read_messages(bad))
    with pytest.raises(BagError, match=r"index\.mcap.*data section CRC"):
        read_vehicle_bag(bad)


def test_finished_files_read_in_log_time_order_in_one_pass(tmp_path):
    """Messages written out of log-time order (every 7th one 0.5 s late, across small
    chunks) come out of read_messages of the finished file in log-time order, the same
    sequence as mcap's own reader with log_time_order=True; a truncated copy comes out in
    file order (no index to order by)."""
    path = tmp_path / 'disorder.mcap'
    times = [T0 + i * 10 * MS - (500 * MS if i % 7 == 0 else 0) for i in range(400)]
    with McapRecorder(path, chunk_size=512, compression='none') as rec:
        rec.register('x', 'std_msgs/msg/Float64')
        for i, t in enumerate(times):
            rec.write('x', f64(i), t)
    ours = [(m.log_time_ns, m.message.data) for m in read_messages(path)]
    with open(path, 'rb') as f:
        theirs = [(m.log_time, i) for i, (_, _, m) in enumerate(
            make_reader(f).iter_messages(log_time_order=True))]
    assert [t for t, _ in ours] == sorted(times) == [t for t, _ in theirs]
    assert sorted(ours) == sorted((t, float(i)) for i, t in enumerate(times))
    raw = path.read_bytes()
    cut = tmp_path / 'disorder_cut.mcap'
    cut.write_bytes(raw[:len(raw) // 2])
    part = [m.message.data for m in read_messages(cut)]
    assert part == [float(i) for i in range(len(part))]


def test_bag_without_vehicle_topics_and_wrong_payload(tmp_path):
    """A twin recording (no vehicle topics) as a vehicle bag: BagError naming the file,
    the missing topics and the topics it holds.  A position topic whose payload is a
    Float64: BagError naming the file, the topic and the type it does not decode as."""
    twin = tmp_path / 'twin_output.mcap'
    with McapRecorder(twin) as rec:
        rec.register('/bridge/advised_speed', 'std_msgs/msg/Float64')
        rec.write('/bridge/advised_speed', f64(3.0), T0)
    with pytest.raises(BagError, match=r"twin_output\.mcap.*missing required.*"
                                       r"vehicle/position.*/bridge/advised_speed"):
        read_vehicle_bag(twin)
    wrong = tmp_path / 'wrong_payload.mcap'
    with McapRecorder(wrong) as rec:
        rec.register('/vehicle/speed', 'std_msgs/msg/Float64')
        rec.register('/vehicle/position', 'geometry_msgs/msg/PointStamped')
        rec.write('/vehicle/speed', f64(1.0), T0)
        rec.write('/vehicle/position', f64(1.0), T0)
    with pytest.raises(BagError, match=r"wrong_payload\.mcap.*'/vehicle/position'.*"
                                       r"does not decode as geometry_msgs/msg/PointStamped"):
        read_vehicle_bag(wrong)
    with pytest.raises(BagError, match='does not decode'):
        recover(wrong)
