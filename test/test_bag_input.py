"""Tests of the bundled vehicle bags, floating_bridge_twin.io.bag_input and VehicleTracker.

The bags in bags/ must read back with two independent readers (rosbags AnyReader
and mcap_ros2) with the contract's topics, types, rates and noise, and be
reproduced byte for byte by scripts/make_bags.py. read_vehicle_bag must turn
good files into sorted arrays and bad ones (missing, garbage, truncated,
missing topics, wrong types) into BagError; the tracker must follow its rule.
"""
from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.reader import read_ros2_messages
from mcap_ros2.writer import Writer as McapRos2Writer
from numpy.testing import assert_allclose
from rosbags.highlevel import AnyReader

from floating_bridge_twin.io.bag_input import (InputEvent, VehicleTracker, read_vehicle_bag)
from floating_bridge_twin.core.errors import BagError, InputError
from floating_bridge_twin.io.msgdefs import msgdef
from floating_bridge_twin.io.contract import TOPIC_MASS, TOPIC_POSITION, TOPIC_SPEED

REPO = Path(__file__).resolve().parent.parent
BAGS = REPO / 'bags'
NAMES = ('crossing_50t_03ms', 'crossing_50t_06ms', 'crossing_50t_09ms', 'crossing_50t_10ms',
         'crossing_50t_15ms', 'crossing_135t_1p87ms', 'realistic_crossing_50t')
TYPES = {'/vehicle/speed': 'std_msgs/msg/Float64',
         '/vehicle/position': 'geometry_msgs/msg/PointStamped',
         '/vehicle/mass': 'std_msgs/msg/Float64'}
RATES = {'/vehicle/speed': 50.0, '/vehicle/position': 10.0, '/vehicle/mass': 1.0}
S = 1_000_000_000
T0_NS = 1_735_689_600 * S      # make_bags.T0_NS: profile t = 0 in bag time


def _load_make_bags():
    if 'make_bags' in sys.modules:
        return sys.modules['make_bags']
    spec = importlib.util.spec_from_file_location('make_bags', REPO / 'scripts' / 'make_bags.py')
    mod = importlib.util.module_from_spec(spec)
    sys.modules['make_bags'] = mod
    spec.loader.exec_module(mod)
    return mod


def _profile(name):
    return _load_make_bags().case_by_name(name).make_profile()


def _anyreader(path):
    """topic -> list of (log_ns, decoded msg), and topic -> msgtype, via rosbags."""
    out, types = {}, {}
    with AnyReader([path]) as reader:
        for conn in reader.connections:
            types[conn.topic] = conn.msgtype
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype)))
    return out, types


def _write(path, msgs, *, chunk_size=1024 * 1024, types=None):
    """Write (topic, log_ns, dict) messages with mcap_ros2 (an independent writer)."""
    types = {**TYPES, **(types or {})}
    with open(path, 'wb') as f:
        w = McapRos2Writer(f, chunk_size=chunk_size)
        schemas = {}
        for topic, log_ns, payload in msgs:
            tp = types[topic]
            if tp not in schemas:
                schemas[tp] = w.register_msgdef(tp, msgdef(tp))
            w.write_message(topic, schemas[tp], payload, log_time=log_ns, publish_time=log_ns)
        w.finish()
    return path


def _pos(stamp_ns, x, frame='bridge'):
    return {'header': {'stamp': {'sec': stamp_ns // S, 'nanosec': stamp_ns % S},
                       'frame_id': frame}, 'point': {'x': x, 'y': 0.0, 'z': 0.0}}


def _simple_msgs(n=50, t0=10 * S):
    """n speed (50 Hz) and n/5 position messages of a vehicle at 2 m/s, plus a mass."""
    msgs = [('/vehicle/mass', t0, {'data': 40_000.0})]
    for k in range(n):
        t = t0 + k * 20_000_000
        msgs.append(('/vehicle/speed', t + 1000, {'data': 2.0}))
        if k % 5 == 0:
            msgs.append(('/vehicle/position', t + 2000, _pos(t, 2.0 * k * 0.02)))
    return msgs


# --------------------------------------------------------------------------- bundled bags

def test_bags_exist_and_are_small():
    """All seven bundled bags exist and together stay under 5 MB."""
    sizes = [(BAGS / f'{n}.mcap').stat().st_size for n in NAMES]
    assert sum(sizes) < 5_000_000
    assert (BAGS / 'README.md').is_file()


@pytest.mark.parametrize('name', NAMES)
def test_bag_reads_with_two_independent_readers(name):
    """Each bag reads with rosbags AnyReader and mcap_ros2 alike: exactly the three
    contract topics with their types (no /clock), message counts equal between readers
    and matching the nominal rates over the profile duration (within 3 %), log times
    non-decreasing, positions in frame 'bridge' with y = z = 0 and equal values in both
    readers, mass constant."""
    path = BAGS / f'{name}.mcap'
    duration = _profile(name).duration_s
    rb, types = _anyreader(path)
    assert types == TYPES
    mc = {}
    for m in read_ros2_messages(str(path)):
        assert m.schema.encoding == 'ros2msg' and m.channel.message_encoding == 'cdr'
        mc.setdefault(m.channel.topic, []).append((m.log_time_ns, m.ros_msg))
    assert set(mc) == set(TYPES)
    for topic, rate in RATES.items():
        assert len(rb[topic]) == len(mc[topic])
        assert len(rb[topic]) == pytest.approx(rate * duration, rel=0.03, abs=1.5)
        log = np.array([t for t, _ in rb[topic]])
        assert np.all(np.diff(log) >= 0)
        assert np.array_equal(log, [t for t, _ in mc[topic]])
    for (t, a), (_, b) in zip(rb['/vehicle/position'], mc['/vehicle/position']):
        assert a.header.frame_id == 'bridge' == b.header.frame_id
        assert a.point.y == 0.0 and a.point.z == 0.0
        assert a.point.x == b.point.x
        stamp = a.header.stamp.sec * S + a.header.stamp.nanosec
        assert 1_000_000 - 1 <= t - stamp <= 5_000_000 + 1     # 1..5 ms latency
    assert {m.data for _, m in rb['/vehicle/mass']} == {_profile(name).mass_kg}
    assert [m.data for _, m in rb['/vehicle/speed']] == [m.data for _, m in mc['/vehicle/speed']]


def test_bag_noise_statistics_match_configuration():
    """Residuals of the bagged measurements against the regenerated true profiles, pooled
    over the constant-speed bags, have the configured std (position 0.05 m within 10 %,
    speed 0.02 m/s within 6 %) and ~zero mean; constant-speed bags start 2 s before
    the bridge (x = -2 v) and end at x = 105.5 m."""
    res_x, res_v = [], []
    for name in NAMES[:-1]:
        prof = _profile(name)
        vi = read_vehicle_bag(BAGS / f'{name}.mcap')
        x_true, _ = prof.state_at((vi.position.t_ns - T0_NS) * 1e-9)
        res_x.append(vi.position.x - x_true)
        res_v.append(vi.speed.value - prof.v_m_s[0])
        assert prof.x_m[0] == pytest.approx(-2.0 * prof.v_m_s[0])
        assert prof.x_m[-1] == pytest.approx(105.5)
    res_x, res_v = np.concatenate(res_x), np.concatenate(res_v)
    assert np.std(res_x) == pytest.approx(0.05, rel=0.10)
    assert abs(np.mean(res_x)) < 0.01
    assert np.std(res_v) == pytest.approx(0.02, rel=0.06)
    assert abs(np.mean(res_v)) < 0.002


def test_bag_metadata_holds_profile_parameters():
    """The rosbag2 metadata record inside each bag carries the profile parameters
    (custom_data JSON) that regenerate the same profile."""
    for name in NAMES:
        vi = read_vehicle_bag(BAGS / f'{name}.mcap')
        info = yaml.safe_load(vi.metadata['rosbag2']['serialized_metadata'])
        prof_meta = json.loads(info['custom_data']['floating_bridge_twin.profile'])
        sensors = json.loads(info['custom_data']['floating_bridge_twin.sensors'])
        prof = _profile(name)
        assert prof_meta['name'] == name
        assert prof_meta['mass_kg'] == prof.mass_kg
        assert prof_meta['duration_s'] == pytest.approx(prof.duration_s)
        assert sensors['speed_rate_hz'] == 50.0 and sensors['position_noise_m'] == 0.05


def test_make_bags_is_deterministic(tmp_path):
    """Regenerating a bag with scripts/make_bags.py gives the committed file byte for
    byte (the bags are up to date and the generator is seeded)."""
    mb = _load_make_bags()
    path, _, _ = mb.write_bag(mb.case_by_name('crossing_50t_15ms'), tmp_path)
    assert path.read_bytes() == (BAGS / 'crossing_50t_15ms.mcap').read_bytes()
    assert [p.name for p in tmp_path.iterdir()] == ['crossing_50t_15ms.mcap']


def test_read_vehicle_bag_on_bundled_bag():
    """read_vehicle_bag on the realistic crossing gives sorted int64 times, counts equal
    to AnyReader's, no drops or disorder, not truncated, and a schedule of all events in
    log-time order with positions carrying their header stamp."""
    path = BAGS / 'realistic_crossing_50t.mcap'
    vi = read_vehicle_bag(path)
    rb, _ = _anyreader(path)
    assert len(vi.speed) == len(rb['/vehicle/speed'])
    assert len(vi.position) == len(rb['/vehicle/position'])
    assert len(vi.mass) == len(rb['/vehicle/mass'])
    for arr in (vi.speed.t_ns, vi.position.t_ns, vi.position.log_t_ns, vi.mass.t_ns):
        assert arr.dtype == np.int64 and np.all(np.diff(arr) >= 0)
    assert not vi.truncated
    assert sum(vi.n_out_of_order.values()) == 0 and sum(vi.n_dropped_nonfinite.values()) == 0
    assert dict(vi.topics) == {TOPIC_SPEED: '/vehicle/speed',
                               TOPIC_POSITION: '/vehicle/position', TOPIC_MASS: '/vehicle/mass'}
    ev = vi.schedule()
    assert len(ev) == len(vi.speed) + len(vi.position) + len(vi.mass)
    assert all(a.t_ns <= b.t_ns for a, b in zip(ev, ev[1:]))
    pos = [e for e in ev if e.topic == TOPIC_POSITION]
    assert [e.stamp_ns for e in pos] == vi.position.t_ns.tolist()
    assert all(e.t_ns > e.stamp_ns for e in pos)
    assert ev[0].topic == TOPIC_MASS
    assert vi.start_ns == ev[0].t_ns and vi.end_ns == ev[-1].t_ns


def test_tracker_follows_the_realistic_crossing():
    """Replaying the realistic bag through VehicleTracker at 100 Hz tracks the true
    position within 0.3 m (rms < 0.08 m: sensor noise, 100 ms between fixes) and finds
    the standstill (speed ~0 while the truth stands at x = 55 m)."""
    vi = read_vehicle_bag(BAGS / 'realistic_crossing_50t.mcap')
    prof = _profile('realistic_crossing_50t')
    t0 = T0_NS
    q = np.arange(t0 + S // 2, t0 + int(prof.duration_s * S), 10_000_000)
    res = VehicleTracker(default_mass_kg=1.0).run(vi.schedule(), q)
    assert np.all(res.has_position)
    x_true, v_true = prof.state_at((q - t0) * 1e-9)
    err = res.x_m - x_true
    assert np.max(np.abs(err)) < 0.3 and np.sqrt(np.mean(err ** 2)) < 0.08
    assert_allclose(res.mass_kg, 50_000.0)
    stopped = v_true == 0.0
    assert np.all(np.abs(res.speed_m_s[stopped]) < 0.1)
    assert_allclose(res.x_m[stopped], 55.0, atol=0.25)


# --------------------------------------------------------------------------- bad files

def test_missing_file_and_garbage_raise_bag_error(tmp_path):
    """A missing path, random bytes, an empty file and a directory without an .mcap
    each raise BagError with a message saying what is wrong."""
    with pytest.raises(BagError, match='does not exist'):
        read_vehicle_bag(tmp_path / 'nope.mcap')
    garbage = tmp_path / 'garbage.mcap'
    garbage.write_bytes(np.random.default_rng(0).bytes(4096))
    with pytest.raises(BagError, match='not an MCAP file'):
        read_vehicle_bag(garbage)
    empty = tmp_path / 'empty.mcap'
    empty.write_bytes(b'')
    with pytest.raises(BagError, match='not an MCAP file'):
        read_vehicle_bag(empty)
    (tmp_path / 'dir').mkdir()
    with pytest.raises(BagError, match='exactly one .mcap'):
        read_vehicle_bag(tmp_path / 'dir')


def test_truncated_files(tmp_path):
    """A bundled bag (one chunk) cut in half has nothing complete: BagError 'truncated'.
    A file of small chunks cut mid-way is recovered up to its last complete chunk:
    truncated=True, a prefix of the messages, still sorted."""
    data = (BAGS / 'crossing_50t_15ms.mcap').read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:len(data) // 2])
    with pytest.raises(BagError, match='truncated'):
        read_vehicle_bag(cut)

    full = _write(tmp_path / 'full.mcap', _simple_msgs(200), chunk_size=2048)
    whole = read_vehicle_bag(full)
    assert not whole.truncated
    raw = full.read_bytes()
    part = tmp_path / 'part.mcap'
    part.write_bytes(raw[:len(raw) * 6 // 10])
    vi = read_vehicle_bag(part)
    assert vi.truncated
    assert 0 < len(vi.speed) < len(whole.speed)
    assert np.array_equal(vi.speed.t_ns, whole.speed.t_ns[:len(vi.speed)])
    assert np.array_equal(vi.position.x, whole.position.x[:len(vi.position)])


def test_corrupt_chunk_and_directory_bag(tmp_path):
    """A complete file whose chunk bytes were damaged fails its CRC: BagError 'corrupt'
    (not silently wrong data). A rosbag2 directory holding one .mcap reads like the file."""
    good = _write(tmp_path / 'good.mcap', _simple_msgs(100), chunk_size=100_000)
    with open(good, 'rb') as f:
        chunk = make_reader(f).get_summary().chunk_indexes[0]
    raw = bytearray(good.read_bytes())
    raw[chunk.chunk_start_offset + chunk.chunk_length // 2] ^= 0xFF
    bad = tmp_path / 'bad.mcap'
    bad.write_bytes(bytes(raw))
    with pytest.raises(BagError, match='corrupt'):
        read_vehicle_bag(bad)
    bag_dir = tmp_path / 'rosbag2_dir'
    bag_dir.mkdir()
    (bag_dir / 'metadata.yaml').write_text('rosbag2_bagfile_information: {}\n')
    (bag_dir / 'rosbag2_dir_0.mcap').write_bytes(good.read_bytes())
    assert len(read_vehicle_bag(bag_dir).speed) == 100


def test_missing_topics_and_wrong_types(tmp_path):
    """No vehicle/position (or speed) raises BagError naming it and listing the bag's
    topics; a contract topic with another type raises BagError naming both types; a
    position in another frame raises; mass is optional; a namespace selects topics."""
    only_speed = _write(tmp_path / 's.mcap', [('/vehicle/speed', S, {'data': 1.0})])
    with pytest.raises(BagError, match=r'vehicle/position.*/vehicle/speed'):
        read_vehicle_bag(only_speed)
    only_pos = _write(tmp_path / 'p.mcap', [('/vehicle/position', S, _pos(S, 1.0))])
    with pytest.raises(BagError, match='vehicle/speed'):
        read_vehicle_bag(only_pos)
    vi = read_vehicle_bag(only_pos, require=(TOPIC_POSITION,))
    assert len(vi.position) == 1 and len(vi.speed) == 0 and len(vi.mass) == 0

    wrong = _write(tmp_path / 'w.mcap', [('/vehicle/speed', S, {'data': 'fast'}),
                                         ('/vehicle/position', S, _pos(S, 1.0))],
                   types={'/vehicle/speed': 'std_msgs/msg/String'})
    with pytest.raises(BagError, match="std_msgs/msg/String.*expected 'std_msgs/msg/Float64'"):
        read_vehicle_bag(wrong)
    frame = _write(tmp_path / 'f.mcap', [('/vehicle/speed', S, {'data': 1.0}),
                                         ('/vehicle/position', S, _pos(S, 1.0, 'map'))])
    with pytest.raises(BagError, match="frame_id 'map'"):
        read_vehicle_bag(frame)

    ns = _write(tmp_path / 'ns.mcap', [('/truck1/vehicle/speed', S, {'data': 1.0}),
                                       ('/truck1/vehicle/position', S, _pos(S, 1.0))],
                types={'/truck1/vehicle/speed': 'std_msgs/msg/Float64',
                       '/truck1/vehicle/position': 'geometry_msgs/msg/PointStamped'})
    with pytest.raises(BagError, match='missing required'):
        read_vehicle_bag(ns)
    assert read_vehicle_bag(ns, namespace='/truck1').topics[TOPIC_SPEED] == '/truck1/vehicle/speed'


def test_nonfinite_dropped_and_out_of_order_sorted(tmp_path):
    """NaN/inf values are dropped and counted per topic, masses <= 0 dropped as invalid;
    messages written out of time order are sorted and counted (speed by log time,
    position by header stamp); a topic with only non-finite values raises BagError."""
    msgs = [
        ('/vehicle/mass', 1 * S, {'data': 50_000.0}),
        ('/vehicle/mass', 2 * S, {'data': 0.0}),
        ('/vehicle/speed', 3 * S, {'data': 1.0}),
        ('/vehicle/speed', 1 * S, {'data': 2.0}),           # out of order
        ('/vehicle/speed', 4 * S, {'data': math.nan}),
        ('/vehicle/speed', 5 * S, {'data': math.inf}),
        ('/vehicle/speed', 6 * S, {'data': 3.0}),
        ('/vehicle/position', 7 * S, _pos(5 * S, 5.0)),
        ('/vehicle/position', 8 * S, _pos(4 * S, 4.0)),     # stamp out of order
        ('/vehicle/position', 9 * S, _pos(6 * S, -math.inf)),
    ]
    vi = read_vehicle_bag(_write(tmp_path / 'x.mcap', msgs))
    assert vi.speed.t_ns.tolist() == [1 * S, 3 * S, 6 * S]
    assert vi.speed.value.tolist() == [2.0, 1.0, 3.0]
    assert vi.position.t_ns.tolist() == [4 * S, 5 * S]
    assert vi.position.log_t_ns.tolist() == [8 * S, 7 * S]
    assert vi.position.x.tolist() == [4.0, 5.0]
    assert vi.mass.value.tolist() == [50_000.0]
    assert dict(vi.n_dropped_nonfinite) == {TOPIC_SPEED: 2, TOPIC_POSITION: 1, TOPIC_MASS: 0}
    assert dict(vi.n_dropped_invalid) == {TOPIC_SPEED: 0, TOPIC_POSITION: 0, TOPIC_MASS: 1}
    assert dict(vi.n_out_of_order) == {TOPIC_SPEED: 1, TOPIC_POSITION: 1, TOPIC_MASS: 0}
    all_nan = [('/vehicle/speed', S, {'data': math.nan}), ('/vehicle/position', S, _pos(S, 1.0))]
    with pytest.raises(BagError, match='none with a finite value'):
        read_vehicle_bag(_write(tmp_path / 'n.mcap', all_nan))


# --------------------------------------------------------------------------- tracker

def test_tracker_extrapolates_with_last_speed():
    """Between fixes the position advances with the last speed; a speed change advances
    the anchor first, so the estimate stays continuous (x = 10 + 2*1 + 4*(t-1))."""
    tr = VehicleTracker(default_mass_kg=30_000.0)
    tr.update_position(0, 10.0)
    tr.update_speed(0, 2.0)
    assert tr.estimate(int(1.5 * S)).x_m == pytest.approx(13.0)
    tr.update_speed(1 * S, 4.0)
    e = tr.estimate(3 * S)
    assert e.x_m == pytest.approx(10.0 + 2.0 + 8.0) and e.speed_m_s == 4.0
    assert e.fix_age_s == pytest.approx(3.0) and e.has_position


def test_tracker_snaps_to_new_fix_and_ignores_stale_ones():
    """A new fix replaces the dead-reckoned position at its stamp (snap); a fix stamped
    before the last accepted one is ignored and counted; a speed received before the
    current anchor's time changes only the speed."""
    tr = VehicleTracker(default_mass_kg=30_000.0)
    tr.update_position(0, 0.0)
    tr.update_speed(0, 2.0)
    tr.update_position(2 * S, 3.5)                       # dead reckoning said 4.0
    assert tr.estimate(2 * S).x_m == pytest.approx(3.5)
    assert tr.estimate(3 * S).x_m == pytest.approx(5.5)
    tr.update_position(1 * S, 100.0)                     # stale
    assert tr.n_stale_fixes == 1 and tr.estimate(3 * S).x_m == pytest.approx(5.5)
    tr.update_speed(int(1.9 * S), 1.0)                   # before the anchor (2 s)
    assert tr.estimate(3 * S).x_m == pytest.approx(4.5)


def test_tracker_defaults_and_run():
    """Mass is the default until a mass message, then the message's value; without a fix
    x is NaN and has_position False; run() applies events with t_ns <= each query time,
    positions at their stamps; invalid inputs raise InputError."""
    tr = VehicleTracker(default_mass_kg=30_000.0)
    e = tr.estimate(0)
    assert math.isnan(e.x_m) and not e.has_position and e.mass_kg == 30_000.0
    assert e.speed_m_s == 0.0
    events = [InputEvent(TOPIC_SPEED, 1 * S, 2.0, 1 * S),
              InputEvent(TOPIC_POSITION, 2 * S, 1.0, int(1.5 * S)),
              InputEvent(TOPIC_MASS, 3 * S, 60_000.0, 3 * S)]
    res = VehicleTracker(default_mass_kg=30_000.0).run(events, [0, 1 * S, 2 * S, 4 * S])
    assert res.has_position.tolist() == [False, False, True, True]
    assert res.speed_m_s.tolist() == [0.0, 2.0, 2.0, 2.0]
    assert_allclose(res.x_m[2:], [2.0, 6.0])
    assert res.mass_kg.tolist() == [30_000.0, 30_000.0, 30_000.0, 60_000.0]
    with pytest.raises(InputError, match='speed_m_s'):
        tr.update_speed(0, math.nan)
    with pytest.raises(InputError, match='mass_kg'):
        tr.update_mass(0, -1.0)
    with pytest.raises(InputError, match='default_mass_kg'):
        VehicleTracker(default_mass_kg=0.0)
    with pytest.raises(InputError, match='non-decreasing'):
        VehicleTracker(default_mass_kg=1.0).run(events, [2 * S, 1 * S])
    with pytest.raises(InputError, match='sorted'):
        VehicleTracker(default_mass_kg=1.0).run(events[::-1], [5 * S])
