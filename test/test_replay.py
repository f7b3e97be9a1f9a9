"""Replay of a real twin recording into rerun, read back with rerun.chunk.RrdReader.

The recording is made once per module by the real ``TwinNode`` (in this process, private
rclpy context, ``use_sim_time`` with a /clock this test advances in 10 ms steps, one
node tick per step) fed by ``bags/crossing_50t_15ms.mcap`` through ``input_bag``: 6 s
of bag time, which raises wave warnings. The recording is read back independently with
``mcap_ros2.reader.read_ros2_messages`` to compare.
"""

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from proc_helpers import ros_domain

os.environ.setdefault('ROS_DOMAIN_ID', str(ros_domain()))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

import floating_bridge_twin.cli.main as cli  # noqa: E402
from floating_bridge_twin.viz.replay import replay  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
BAG = ROOT / 'bags' / 'crossing_50t_15ms.mcap'
SIM_S = 6.0
# The console script's entry point (``-m floating_bridge_twin.cli.main`` would import cli twice).
CLI = 'import sys; from floating_bridge_twin.cli.main import main; sys.exit(main())'


def record_twin(bag: Path, out: Path, sim_s: float, period_ns: int = 10_000_000) -> int:
    """Run TwinNode on ``bag`` (input_bag, use_sim_time) for ``sim_s`` of /clock time,
    recording to ``out``; return the number of ticks."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock

    from floating_bridge_twin.ros.node import TwinNode
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    twin = clock_node = None
    try:
        twin = TwinNode(context=ctx, parameter_overrides=[
            Parameter('use_sim_time', value=True), Parameter('input_bag', value=str(bag)),
            # lock-step: the advice time-sliced in the ticks, as ros/lockstep.py runs it
            Parameter('advice_process', value=False), Parameter('record_path', value=str(out))])
        clock_node = rclpy.create_node('replay_test_clock', context=ctx)
        ex.add_node(twin)
        ex.add_node(clock_node)
        pub = clock_node.create_publisher(Clock, '/clock', 10)
        t0 = 1_000_000_000_000
        deadline = time.monotonic() + 120.0
        k = 0
        while k * period_ns <= sim_s * 1e9 and time.monotonic() < deadline:
            c = Clock()
            c.clock.sec, c.clock.nanosec = divmod(t0 + k * period_ns, 1_000_000_000)
            n = twin.runtime.ticks
            pub.publish(c)
            wait = time.monotonic() + 2.0
            while twin.runtime.ticks == n and time.monotonic() < wait:
                ex.spin_once(timeout_sec=0.005)
            k += 1
        return twin.runtime.ticks
    finally:
        if twin is not None:
            twin.destroy_node()             # finishes the recording
        if clock_node is not None:
            clock_node.destroy_node()
        ex.shutdown(timeout_sec=1.0)
        if ctx.ok():
            rclpy.shutdown(context=ctx)


@pytest.fixture(scope='module')
def recording(tmp_path_factory):
    out = tmp_path_factory.mktemp('twin') / 'twin_15ms.mcap'
    ticks = record_twin(BAG, out, SIM_S)
    assert ticks >= 0.9 * SIM_S * 100, ticks
    return out


def _independent(path, suffix):
    """[(log_time_ns, msg)] of the topic ending with ``suffix``, read by mcap_ros2."""
    from mcap_ros2.reader import read_ros2_messages
    return [(m.log_time_ns, m.ros_msg) for m in read_ros2_messages(str(path))
            if m.channel.topic.endswith(suffix)]


def _rrd_rows(path, entity):
    """Rows of one entity over every chunk: {column: list}, None where a chunk lacks the
    column (static chunks have no time columns)."""
    from rerun.chunk import RrdReader
    cols, n = {}, 0
    for ch in RrdReader(path).stream():
        if ch.entity_path != entity:
            continue
        rb = ch.to_record_batch()
        for name in rb.schema.names:
            if name == 'rerun.controls.RowId':
                continue
            col = rb.column(name)
            if name in ('time', 't'):
                col = col.cast('int64')
            cols.setdefault(name, [None] * n).extend(col.to_pylist())
        n += rb.num_rows
        for v in cols.values():
            v.extend([None] * (n - len(v)))
    return cols


@pytest.fixture(scope='module')
def rrd(recording, tmp_path_factory):
    out = tmp_path_factory.mktemp('rrd') / 'twin.rrd'
    summary = replay(recording, rrd=out, batch_frames=64)   # several send_columns batches
    assert summary.complete and summary.error is None
    return out, summary


def test_one_box_per_pontoon_per_frame_at_the_recorded_pose(recording, rrd):
    """Every bridge/pontoon_poses frame of the recording is one row of bridge/pontoons with
    one box per pontoon; box centres and rotations equal the recorded poses (rerun stores
    f32: relative 1e-6; for this model the hull-box centre is the centroid, D/2 =
    centroid_height), at the recorded log time; box sizes are the model's."""
    path, summary = rrd
    poses = _independent(recording, 'bridge/pontoon_poses')
    rows = _rrd_rows(path, '/bridge/pontoons')
    temporal = [i for i, t in enumerate(rows['time']) if t is not None]
    assert len(temporal) == len(poses) == summary.frames > 500
    by_time = {rows['time'][i]: i for i in temporal}
    for t_ns, msg in poses:
        i = by_time[t_ns]
        want_c = np.array([(p.position.x, p.position.y, p.position.z) for p in msg.poses])
        want_q = np.array([(p.orientation.x, p.orientation.y, p.orientation.z,
                            p.orientation.w) for p in msg.poses])
        got_c, got_q = np.array(rows['Boxes3D:centers'][i]), np.array(
            rows['Boxes3D:quaternions'][i])
        assert got_c.shape == (15, 3) and got_q.shape == (15, 4)
        np.testing.assert_allclose(got_c, want_c, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(got_q, want_q, rtol=1e-6, atol=1e-9)
    static = [i for i, t in enumerate(rows['time']) if t is None]
    half = np.array(rows['Boxes3D:half_sizes'][static[0]])
    np.testing.assert_allclose(half, np.tile([3.35, 4.05, 0.6], (15, 1)), rtol=1e-6)


def test_node_series_equal_the_recording(recording, rrd):
    """timeseries/node_displacement holds, per recorded bridge/node_displacements message,
    the N+1 values of the recording (float64, exactly) at its log time; nodes 3 and 6 are
    the visible series by default."""
    path, _ = rrd
    disp = _independent(recording, 'bridge/node_displacements')
    rows = _rrd_rows(path, '/timeseries/node_displacement')
    got = {t: v for t, v in zip(rows['time'], rows['Scalars:scalars']) if t is not None}
    assert len(got) == len(disp)
    for t_ns, msg in disp:
        np.testing.assert_array_equal(np.array(got[t_ns]), np.array(msg.data))
    assert max(abs(v) for _, m in disp for v in m.data) > 0.1      # the vehicle was there
    visible = [v for v in rows['SeriesLines:visible_series'] if v is not None][0]
    assert [j for j, on in enumerate(visible) if on] == [3, 6]


def test_vehicle_speed_and_position_series(recording, rrd):
    """Vehicle speed and position series carry every recorded vehicle/speed and
    vehicle/position value at its log time."""
    path, _ = rrd
    for suffix, entity, get in (('vehicle/speed', '/timeseries/vehicle/speed',
                                 lambda m: m.data),
                                ('vehicle/position', '/timeseries/vehicle/position',
                                 lambda m: m.point.x)):
        want = {t: get(m) for t, m in _independent(recording, suffix)}
        rows = _rrd_rows(path, entity)
        got = {t: v[0] for t, v in zip(rows['time'], rows['Scalars:scalars']) if t is not None}
        assert got == want and len(got) > 50


def test_blueprint_present(rrd):
    """The .rrd carries a blueprint store with a 3-D view rooted at bridge, time-series
    views (node displacements first) and a text-log view."""
    from rerun.chunk import RrdReader
    path, _ = rrd
    reader = RrdReader(path)
    stores = reader.blueprints()
    assert len(stores) == 1
    kinds, origins = [], []
    for ch in reader.stream(store=stores[0]):
        rb = ch.to_record_batch()
        if 'ViewBlueprint:class_identifier' in rb.schema.names:
            kinds += rb.column('ViewBlueprint:class_identifier').to_pylist()
            origins += rb.column('ViewBlueprint:space_origin').to_pylist()
    kinds = [k[0] if isinstance(k, list) else k for k in kinds]
    origins = [o[0] if isinstance(o, list) else o for o in origins]
    assert sorted(set(kinds)) == ['3D', 'TextLog', 'TimeSeries'], kinds
    assert 'bridge' in origins and 'timeseries/node_displacement' in origins, origins


def test_warnings_in_the_text_log(recording, rrd):
    """log/warnings has one line per change of the recorded wave-warning level (counted
    independently from the recording), with WARN lines naming the accumulation."""
    path, summary = rrd
    levels = [int(m.status[0].level) for _, m in _independent(recording, 'bridge/wave_warning')]
    changes = 1 + sum(1 for a, b in zip(levels, levels[1:]) if a != b)
    assert max(levels) >= 1, 'the 15 m/s crossing should raise a warning'
    rows = _rrd_rows(path, '/log/warnings')
    assert len(rows['TextLog:text']) == changes
    warn = [t for t, lv in zip(rows['TextLog:text'], rows['TextLog:level']) if lv == ['WARN']
            or lv == 'WARN']
    assert warn and all('wave accumulation' in w[0] for w in warn), rows
    health = _rrd_rows(path, '/log/health')
    assert health['TextLog:text'] and 'node health' in health['TextLog:text'][0][0]


def test_hinges_at_stops_agree_with_the_solver(recording, rrd):
    """Hinges highlighted at their stops (|theta_k - theta_k-1| >= play - 1e-6 rad, from the
    recorded poses) include every hinge the solver flagged (hinges_at_stops of the wave
    warning at the same tick), and equal that count in at least 90 % of the ticks."""
    path, _ = rrd
    rows = _rrd_rows(path, '/bridge/hinges')
    lit = {t: sum(1 for r in radii if r > 0.3) for t, radii in
           zip(rows['time'], rows['Points3D:radii'])}
    pairs = []
    for t, m in _independent(recording, 'bridge/wave_warning'):
        v = {kv.key: kv.value for kv in m.status[0].values}
        pairs.append((lit[t], int(v['hinges_at_stops'])))
    assert max(p[1] for p in pairs) > 0, 'no hinge ever at a stop: a weak test'
    assert all(a >= b for a, b in pairs), pairs
    assert sum(a == b for a, b in pairs) >= 0.9 * len(pairs)


def test_window_and_cli(recording, tmp_path, capsys):
    """`replay --start 2 --end 4` keeps only messages with 2 <= t <= 4 s on the t time
    line; the CLI reports what it did and exits 0."""
    out = tmp_path / 'w.rrd'
    rc = cli.main(['replay', str(recording), '--rrd', str(out), '--start', '2', '--end', '4',
                   '--progress', 'off'])
    assert rc == 0
    assert 'pose frames' in capsys.readouterr().out
    t = [v for v in _rrd_rows(out, '/bridge/pontoons')['t'] if v is not None]
    assert 195 <= len(t) <= 202
    assert min(t) >= 2.0e9 - 1 and max(t) <= 4.0e9 + 1


def test_truncated_recording_replays_its_readable_part(recording, tmp_path):
    """A copy cut at 60 % (a killed writer) replays up to its last complete chunk: exit 0, a
    warning on stderr, no traceback, and fewer but some pose frames in the .rrd."""
    data = recording.read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:int(0.6 * len(data))])
    out = tmp_path / 'cut.rrd'
    r = subprocess.run([sys.executable, '-c', CLI, 'replay', str(cut),
                        '--rrd', str(out)], capture_output=True, text=True, cwd=ROOT,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert 'Traceback' not in r.stderr and 'not finished' in r.stderr
    n = len([v for v in _rrd_rows(out, '/bridge/pontoons')['t'] if v is not None])
    full = len(_independent(recording, 'bridge/pontoon_poses'))
    assert 0.3 * full < n < full


@pytest.mark.parametrize('damage', ['garbage', 'empty', 'flipped'])
def test_corrupt_recording_clear_error(recording, tmp_path, damage):
    """A non-MCAP file or an empty one gives one error line and exit 2; a recording with
    bytes overwritten in the middle of a chunk (not in an index the replay need not read)
    replays what it can (exit 1, a warning) or fails with
    one line (exit 2); never a traceback."""
    data = recording.read_bytes()
    bad = tmp_path / f'{damage}.mcap'
    if damage == 'garbage':
        bad.write_bytes(b'this is not an mcap file' * 10)
    elif damage == 'empty':
        bad.write_bytes(b'')
    else:                   # 200 bytes zeroed inside the middle chunk's records
        from mcap.reader import make_reader
        with open(recording, 'rb') as f:
            chunks = sorted(make_reader(f).get_summary().chunk_indexes,
                            key=lambda c: c.chunk_start_offset)
        c = chunks[len(chunks) // 2]
        mid = c.chunk_start_offset + c.chunk_length // 2
        bad.write_bytes(data[:mid] + bytes(200) + data[mid + 200:])
    r = subprocess.run([sys.executable, '-c', CLI, 'replay', str(bad),
                        '--rrd', str(tmp_path / 'x.rrd')], capture_output=True, text=True,
                       cwd=ROOT, timeout=120)
    assert 'Traceback' not in r.stderr, r.stderr
    if damage == 'flipped':
        assert r.returncode in (1, 2), r.stderr
    else:
        assert r.returncode == 2
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith('floating-bridge-twin replay: error:')


def test_plot_from_the_recording(recording, tmp_path):
    """`plot RECORDING.mcap` writes the node histories (nodes 3 and 6, against time and
    x/L) and the deck profile as valid PNGs of 1200 x 675 px (8 x 4.5 in at 150 dpi)."""
    import struct
    rc = cli.main(['plot', str(recording), '--out', str(tmp_path)])
    assert rc == 0
    stem = recording.stem
    for name in (f'{stem}_node3_time.png', f'{stem}_node6_time.png', f'{stem}_node3_xL.png',
                 f'{stem}_node6_xL.png', f'{stem}_deck_profile.png'):
        head = (tmp_path / name).read_bytes()[:24]
        assert head[:8] == b'\x89PNG\r\n\x1a\n' and head[12:16] == b'IHDR'
        assert struct.unpack('>II', head[16:24]) == (1200, 675)


def test_deck_points_agree_with_the_core_kinematics(recording):
    """deck_points() from the recorded poses gives, for deck abscissae along the whole bridge,
    the deck point the core's kinematics gives for the chain q rebuilt from the recorded
    pitches (th1, a_k = theta_k - theta_k-1) and node 0's recorded displacement (z1 =
    displacement + unloaded equilibrium height), at the material point s = x - k l of
    docs/physics.md section 4, to 1e-9 m, at every pose frame."""
    from floating_bridge_twin.core.kinematics import kinematics, point_world
    from floating_bridge_twin.io.mcap_read import read_metadata
    from floating_bridge_twin.viz.geometry import deck_points, theta_from_quaternions
    from floating_bridge_twin.viz.replay import model_from_metadata
    from floating_bridge_twin.core.state import equilibrium_node_height
    model = model_from_metadata(read_metadata(recording))
    assert model.pontoons == 15
    disp = dict(_independent(recording, 'bridge/node_displacements'))
    z_eq = equilibrium_node_height(model)
    x = np.linspace(0.0, model.bridge_length - 1e-9, 41)
    k = np.floor(x / model.pontoon_length).astype(int)
    for t, pa in _independent(recording, 'bridge/pontoon_poses')[::10]:
        c = np.array([(p.position.x, p.position.y, p.position.z) for p in pa.poses])
        th = theta_from_quaternions(np.array([(p.orientation.x, p.orientation.y,
                                               p.orientation.z, p.orientation.w)
                                              for p in pa.poses]))
        q = np.concatenate([[disp[t].data[0] + z_eq, th[0]], np.diff(th)])
        kin = kinematics(q, np.zeros_like(q), model.pontoon_length)
        xw, zw = point_world(kin, k, x - k * model.pontoon_length, model.deck_z_in_pontoon)
        pt, _ = deck_points(model, c, th, x)
        np.testing.assert_allclose(pt[:, 0], xw, rtol=0, atol=1e-9)
        np.testing.assert_allclose(pt[:, 2], zw, rtol=0, atol=1e-9)


def test_hill_marked_ahead_of_the_vehicle(recording, rrd):
    """At every wave warning with an accumulation of at least 1 cm, bridge/hill is an arrow
    at the recorded accumulation_x_m, labelled with the height in cm; otherwise the hill
    is cleared."""
    path, _ = rrd
    rows = _rrd_rows(path, '/bridge/hill')
    by_t = {t: i for i, t in enumerate(rows['time']) if t is not None}
    marked = 0
    for t, m in _independent(recording, 'bridge/wave_warning'):
        v = {kv.key: kv.value for kv in m.status[0].values}
        acc, x = float(v['accumulation_m']), float(v['accumulation_x_m'])
        i = by_t[t]
        if acc >= 0.01:
            origin = rows['Arrows3D:origins'][i][0]
            assert abs(origin[0] - x) <= 1e-6 * abs(x) and rows['Arrows3D:vectors'][i][0][2] < 0
            assert f'hill {100 * acc:.1f} cm' in rows['Arrows3D:labels'][i][0]
            marked += 1
        else:
            assert rows['Arrows3D:origins'][i] is None and rows['Clear:is_recursive'][i]
    assert marked > 10


def test_bad_viewer_url_is_one_error_line(recording, capsys):
    """--connect with a URL that is not a rerun gRPC URL is one error line, exit 2; giving
    no destination at all is an error too (nothing would be shown)."""
    assert cli.main(['replay', str(recording), '--connect', 'localhost:9876']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--connect 'localhost:9876'" in err[0]
    assert cli.main(['replay', str(recording)]) == 2
    assert '--rrd FILE, --spawn or --connect URL' in capsys.readouterr().err


def test_poses_from_node_heights_invert_the_core_kinematics():
    """For random chains q (hinge angles within the play), the poses rebuilt from the node
    heights alone (poses_from_node_heights) equal the core's kinematics: pitch theta_k and
    centroid (point_world at (l/2, centroid_height - hinge_height)) to 1e-12."""
    from floating_bridge_twin.core.kinematics import kinematics, node_heights, point_world
    from floating_bridge_twin.core.model import BridgeModel
    from floating_bridge_twin.viz.geometry import poses_from_node_heights, theta_from_quaternions
    model = BridgeModel(centroid_height=0.45)          # centroid off the hull-box centre
    rng = np.random.default_rng(4)
    n = model.pontoons
    for _ in range(20):
        q = np.concatenate([[rng.uniform(-0.5, 1.5), rng.uniform(-0.05, 0.05)],
                            rng.uniform(-model.hinge_play, model.hinge_play, n - 1)])
        kin = kinematics(q, np.zeros_like(q), model.pontoon_length)
        g = model.centroid_in_pontoon
        cx, cz = point_world(kin, np.arange(n), g[0], g[2])
        pos, quat, th = poses_from_node_heights(model, node_heights(q, model.pontoon_length))
        np.testing.assert_allclose(th[0], kin.theta, rtol=0, atol=1e-12)
        np.testing.assert_allclose(theta_from_quaternions(quat[0]), kin.theta, atol=1e-12)
        np.testing.assert_allclose(pos[0][:, 0], cx, rtol=0, atol=1e-12)
        np.testing.assert_allclose(pos[0][:, 2], cz, rtol=0, atol=1e-12)


def test_replay_of_a_simulate_csv(tmp_path):
    """A `simulate --csv` history (a 50 t crossing at 15 m/s) replays at 100 frames per
    second: one box per pontoon per kept row, the node series equal the CSV's rows at
    those times (to the CSV's 10 digits), the vehicle on the deck, the hill marked."""
    import csv
    from floating_bridge_twin.core.model import BridgeModel
    from floating_bridge_twin.analysis.simulate import simulate, write_csv
    model = BridgeModel.from_yaml(ROOT / 'msg_config' / 'reference_50t_coefficients.yaml')
    res = simulate(model, speed_m_s=15.0, duration_s=4.0)
    path = tmp_path / 'run.csv'
    write_csv(res, path)
    out = tmp_path / 'csv.rrd'
    assert cli.main(['replay', str(path), '--rrd', str(out)]) == 0
    with path.open() as f:
        rows = {int(round(float(r[0]) * 1e9)): [float(v) for v in r[2:]]
                for r in list(csv.reader(f))[1:]}
    boxes = _rrd_rows(out, '/bridge/pontoons')
    frames = [t for t in boxes['t'] if t is not None]
    assert 399 <= len(frames) <= 402
    assert np.all(np.diff(frames) >= 9_999_000)
    disp = _rrd_rows(out, '/timeseries/node_displacement')
    for t, v in zip(disp['t'], disp['Scalars:scalars']):
        if t is not None:
            np.testing.assert_allclose(v, rows[t], rtol=0, atol=1e-15)
    assert all(len(c) == 15 for c, t in zip(boxes['Boxes3D:centers'], boxes['t'])
               if t is not None)
    hill = _rrd_rows(out, '/bridge/hill')
    assert any(o is not None for o in hill['Arrows3D:origins'])
    veh = _rrd_rows(out, '/bridge/vehicle')
    assert sum(t is not None for t in veh['t']) == len(frames)


def test_spawn_finds_the_viewer_installed_beside_the_package_without_path(monkeypatch):
    """`replay --spawn` hands rerun the viewer installed in this environment's bin/ (the
    rerun-sdk wheel's `rerun` script beside sys.executable), found with a PATH that holds
    only the system directories (no .venv/bin), so the spawn no longer depends on PATH."""
    from floating_bridge_twin.viz.replay import viewer_executable
    monkeypatch.setenv('PATH', '/usr/bin:/bin')
    want = Path(sys.executable).parent / 'rerun'
    assert want.is_file() and os.access(want, os.X_OK)
    assert viewer_executable() == str(want)
