"""The twin's recording survives a SIGKILL: everything up to about the last second comes back.

The node runs in a separate process (``floating-bridge-twin twin``, wall clock, inputs
straight from ``bags/realistic_crossing_50t.mcap``, ``record_path`` set, the reference
bridge of ``reference_50t_coefficients.yaml``: what is checked is the recording and its
rates, not the water, and the default bem step is three times dearer) on a random
``ROS_DOMAIN_ID`` with localhost discovery, and is SIGKILLed a few seconds in. The
recorder closes a chunk every 0.5 s of log time, so the truncated file must give back
data up to about one second before the kill. What comes back is checked against
things that do not depend on the recorder: the source bag (read with rosbags), the
node's own tick counter on ``diagnostics``, the configured rates, and three readers
(``recording.recover``, mcap's ``NonSeekingReader`` on the truncated file, rosbags and
mcap_ros2 on the rewritten one).
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from proc_helpers import sigkill, ros_domain

ROOT = Path(__file__).resolve().parent.parent
BAG = ROOT / 'bags' / 'realistic_crossing_50t.mcap'
TOPICS = ('/vehicle/speed', '/vehicle/position', '/vehicle/mass', '/bridge/pontoon_poses',
          '/bridge/node_displacements', '/bridge/markers', '/bridge/wave_warning',
          '/bridge/advised_speed', '/diagnostics')


def _bag_series(topic):
    """(log times ns, decoded messages) of one topic of the source bag, via rosbags."""
    from rosbags.highlevel import AnyReader
    with AnyReader([BAG]) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        rows = [(t, reader.deserialize(raw, c.msgtype))
                for c, t, raw in reader.messages(connections=conns)]
    rows.sort(key=lambda r: r[0])
    return [r[0] for r in rows], [r[1] for r in rows]


@pytest.fixture(scope='module')
def killed_run(tmp_path_factory):
    """Run the twin recording, SIGKILL it ~4 s after its first chunk; (path, kill time ns)."""
    tmp = tmp_path_factory.mktemp('kill')
    rec = tmp / 'killed.mcap'
    env = dict(os.environ, PYTHONPATH=str(ROOT), ROS_DOMAIN_ID=str(ros_domain()),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    proc = subprocess.Popen(
        [sys.executable, '-m', 'floating_bridge_twin.cli', 'twin', '--ros-args',
         '--params-file', str(ROOT / 'msg_config' / 'twin_params.yaml'),
         '-p', f'input_bag:={BAG}', '-p', f'record_path:={rec}',
         '-p', f"config:={ROOT / 'msg_config' / 'reference_50t_coefficients.yaml'}"],
        env=env, cwd=tmp, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        t_end = time.monotonic() + 30.0
        while time.monotonic() < t_end and not (rec.exists() and rec.stat().st_size > 20000):
            assert proc.poll() is None, 'twin exited early'
            time.sleep(0.05)
        assert rec.exists(), 'no recording after 30 s'
        time.sleep(4.0)
        assert proc.poll() is None, 'twin exited early'
        kill_ns = time.time_ns()
    finally:
        sigkill(proc)
    assert proc.returncode == -signal.SIGKILL
    return rec, kill_ns


@pytest.mark.serial              # the kill instant in wall-clock time
def test_sigkilled_recording_recovers_up_to_about_the_last_second(killed_run, tmp_path):
    """recover() on the SIGKILLed file: not complete, every topic present, the last log
    time within 1 s of the kill (0.5 s chunks), the model/parameter metadata there; the
    rewritten file read by rosbags and by mcap_ros2 and the truncated original read by
    mcap's NonSeekingReader give the same per-topic counts, with monotonic log times."""
    from mcap.exceptions import EndOfFile
    from mcap.reader import NonSeekingReader
    from mcap_ros2.decoder import DecoderFactory
    from mcap_ros2.reader import read_ros2_messages
    from rosbags.highlevel import AnyReader

    from floating_bridge_twin.io.recover import recover
    rec, kill_ns = killed_run
    out = tmp_path / 'recovered.mcap'
    s = recover(rec, out)
    assert not s.complete
    # (no advised speed goes out before the first advice: it may have none yet)
    assert set(TOPICS) - {'/bridge/advised_speed'} <= set(s.counts), s.counts
    lost_s = (kill_ns - s.last_log_time_ns) * 1e-9
    print(f'recovered {s.message_count} messages; last log time {lost_s:.3f} s before the kill')
    assert -0.05 < lost_s < 1.0, f'last recovered message {lost_s:.3f} s before the kill'
    assert s.metadata['floating_bridge_twin.model']['bridge.pontoons'] == '15'
    assert s.metadata['floating_bridge_twin.parameters']['input_bag'] == str(BAG)

    def counts_of(pairs):
        counts, last = {}, {}
        for topic, t in pairs:
            counts[topic] = counts.get(topic, 0) + 1
            assert t >= last.get(topic, 0), f'{topic}: log time goes back'
            last[topic] = t
        return counts
    with AnyReader([out]) as reader:
        by_rosbags = counts_of((c.topic, t) for c, t, _ in reader.messages())
    by_mcap_ros2 = counts_of((m.channel.topic, m.log_time_ns) for m in read_ros2_messages(out))
    pairs = []
    with open(rec, 'rb') as f:
        it = NonSeekingReader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
            log_time_order=False)
        try:
            for _schema, channel, message, _decoded in it:
                pairs.append((channel.topic, message.log_time))
        except EndOfFile:
            pass
    by_stream = counts_of(pairs)
    assert by_rosbags == s.counts
    assert by_mcap_ros2 == s.counts
    assert by_stream == s.counts


@pytest.mark.serial              # rates in wall-clock time
def test_sigkilled_recording_counts_match_the_bag_and_the_rates(killed_run):
    """The recovered inputs are the source bag's messages, in order, each shifted by one
    common offset (the node feeds the bag by node-clock time) with the same values; the
    poses are exactly one per tick (the node's own 'ticks' on its last recovered
    diagnostics message + 1), displacements as many (+-1, the cut), advised speeds as
    many as the warnings carrying one (-1, the cut), at rate_hz (100 Hz:
    median interval within 10 %, at least half the ticks of the span), markers at
    markers_hz (10 Hz: median interval within 15 %) and diagnostics at 1 Hz over the
    recovered span."""
    from floating_bridge_twin.io.mcap_read import read_messages
    rec, _kill_ns = killed_run
    got = {t: [] for t in TOPICS}
    for m in read_messages(rec):
        got[m.topic].append((m.log_time_ns, m.message))

    # Inputs: a prefix of the bag, shifted by one offset, same values.
    for topic, value in (('/vehicle/speed', lambda m: m.data),
                         ('/vehicle/mass', lambda m: m.data),
                         ('/vehicle/position', lambda m: m.point.x)):
        bag_t, bag_msgs = _bag_series(topic)
        rec_t = [t for t, _ in got[topic]]
        assert 0 < len(rec_t) <= len(bag_t)
        offset = rec_t[0] - bag_t[0]
        assert [t - offset for t in rec_t] == bag_t[:len(rec_t)], topic
        assert [value(m) for _, m in got[topic]] == \
            [value(m) for m in bag_msgs[:len(rec_t)]], topic
    bag_t, bag_pos = _bag_series('/vehicle/position')
    rec_pos = got['/vehicle/position']
    offset = rec_pos[0][0] - bag_t[0]
    for (_, m), b in zip(rec_pos, bag_pos):
        stamp = m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
        assert stamp - offset == b.header.stamp.sec * 10**9 + b.header.stamp.nanosec
        assert m.header.frame_id == 'bridge'

    # Outputs: one pose per tick, at the configured rates.
    poses = [t for t, _ in got['/bridge/pontoon_poses']]
    disp = [t for t, _ in got['/bridge/node_displacements']]
    assert abs(len(poses) - len(disp)) <= 1
    t_diag, diag = got['/diagnostics'][-1]
    kv = {v.key: v.value for v in diag.status[0].values}
    assert sum(1 for t in poses if t <= t_diag) == int(kv['ticks']) + 1
    span_s = (poses[-1] - poses[0]) * 1e-9
    assert span_s > 2.5, span_s
    rate = (len(poses) - 1) / span_s
    print(f'{len(poses)} poses over {span_s:.2f} s: {rate:.1f} Hz; overruns {kv["overruns"]}')
    # the periods from the median intervals: this machine's vCPU stalls (up to ~150 ms,
    # benchmarks/README.md) swallow timer periods, which moves a mean rate over a 3 s
    # span by 10 % or more but not the median; the counts only have to be plausible
    period_s = float(np.median(np.diff(np.array(poses)))) * 1e-9
    assert 0.009 <= period_s <= 0.011, f'pose period {period_s * 1e3:.2f} ms, expected 10 ms'
    assert len(poses) - 1 >= 0.5 * 100.0 * span_s, (len(poses), span_s)
    mk = [t for t, _ in got['/bridge/markers']]
    mk_period_s = float(np.median(np.diff(np.array(mk)))) * 1e-9
    assert 0.085 <= mk_period_s <= 0.115, f'marker period {mk_period_s * 1e3:.1f} ms'
    n_mk = len(mk)
    assert 0.5 * 10.0 * span_s <= n_mk <= 1.15 * 10.0 * span_s + 1, (n_mk, span_s)
    assert abs(len(got['/diagnostics']) - span_s) <= 1.5, (len(got['/diagnostics']), span_s)
    assert len(got['/bridge/wave_warning']) >= n_mk - 1
    # an advised speed goes out right after each wave warning that carries one, once an
    # advice has been computed (never before): as many as those warnings, or one fewer
    # when the kill (or the recovered file's last chunk) cut between the two messages
    with_advice = [m for _, m in got['/bridge/wave_warning']
                   if any(kv.key == 'advised_speed_m_s' for kv in m.status[0].values)]
    assert len(with_advice) - len(got['/bridge/advised_speed']) in (0, 1), \
        (len(with_advice), len(got['/bridge/advised_speed']))


def test_demo_runs_the_twin_on_a_bag_and_summarizes_its_recording(tmp_path):
    """The demo (ros.lockstep.run_lockstep) on the 15 m/s, 50 t bag for 6 s of sim time: one tick per 10 ms
    of /clock (601 ticks, 6000 steps, nothing dropped), the recording read back holds one
    pose and one displacement per tick and exactly the bag's input messages up to the end
    of the run; the fast heavy crossing raises WARN; the summary files say so; the twin
    runs the node's default scenario, which is bem water (``make demo``'s model). A second
    run, on the coefficient file through ``--config``, replaces twin.mcap on purpose
    instead of refusing and says it ran the coefficient water. (Lock-step, one tick per
    /clock step: nothing here is a wall-clock rate, so it runs in the parallel phase, on
    this worker's slice of ROS domain ids.)"""
    import json
    from rosbags.highlevel import AnyReader
    from floating_bridge_twin.cli import demo
    bag = ROOT / 'bags' / 'crossing_50t_15ms.mcap'
    out = tmp_path / 'demo'
    domain = ['--domain-id', str(ros_domain())]
    assert demo.main(['--bag', str(bag), '--out', str(out), '--duration', '6', *domain]) == 0
    s = json.loads((out / 'summary.json').read_text())
    node, rec = s['node'], s['recording']
    assert node['ticks'] == 601 and node['steps'] == 6000, node
    assert node['dropped_steps'] == 0 and node['clock_stalls'] == 0
    assert node['hydro_model'] == 'bem', node
    assert rec['counts']['/bridge/pontoon_poses'] == 601
    assert rec['counts']['/bridge/node_displacements'] == 601
    end_ns = node['bag_start_ns'] + 6_000_000_000
    with AnyReader([bag]) as reader:
        expected = {}
        for conn, t, _ in reader.messages():
            if t <= end_ns:
                expected[conn.topic] = expected.get(conn.topic, 0) + 1
    for topic, n in expected.items():
        assert rec['counts'][topic] == n, (topic, rec['counts'][topic], n)
    assert rec['warning_levels']['WARN'] > 0, rec['warning_levels']
    assert rec['max_accumulation']['accumulation_m'] >= node['warn_accumulation_m']
    assert rec['displacements_finite']
    md = (out / 'summary.md').read_text()
    assert '| `/bridge/pontoon_poses` | 601 |' in md and '| WARN |' in md
    assert 'twin of 15 pontoons (bem water)' in md
    first = (out / 'twin.mcap').stat().st_size
    coef = ROOT / 'msg_config' / 'reference_50t_coefficients.yaml'
    assert demo.main(['--bag', str(bag), '--out', str(out), '--duration', '1',
                      '--config', str(coef), *domain]) == 0
    s2 = json.loads((out / 'summary.json').read_text())
    assert s2['node']['hydro_model'] == 'coefficients'
    assert s2['recording']['counts']['/bridge/pontoon_poses'] == 101
    assert (out / 'twin.mcap').stat().st_size < first


def test_existing_record_path_is_refused_unless_overwrite(tmp_path):
    """A record_path that exists makes the node refuse to start (RecordingError naming
    record_overwrite) and leaves the file's bytes untouched; with record_overwrite true
    the node replaces it with a finished MCAP (rosbags reads it)."""
    import rclpy
    from rclpy.parameter import Parameter
    from rosbags.highlevel import AnyReader

    from floating_bridge_twin.core.errors import RecordingError
    from floating_bridge_twin.ros.node import TwinNode
    path = tmp_path / 'old.mcap'
    path.write_bytes(b'precious')
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain())
    try:
        with pytest.raises(RecordingError, match='record_overwrite'):
            TwinNode(context=ctx, parameter_overrides=[
                Parameter('record_path', value=str(path))])
        assert path.read_bytes() == b'precious'
        node = TwinNode(context=ctx, parameter_overrides=[
            Parameter('record_path', value=str(path)),
            Parameter('record_overwrite', value=True)])
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    with AnyReader([path]) as reader:
        assert '/bridge/pontoon_poses' in {c.topic for c in reader.connections}
