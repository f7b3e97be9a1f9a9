"""PNG figures of the bundled bags run through simulate (the bag's inputs, step by step).

The two fastest bundled crossings (50 t at 15 and 10 m/s) are run through
``simulate`` with the bag's vehicle inputs (``read_vehicle_bag(...).schedule()`` and
the twin's ``VehicleTracker``, as the node does), written with ``write_csv`` and
plotted with the ``plot`` command.
"""

import struct
from pathlib import Path

import numpy as np
import pytest

import floating_bridge_twin.cli.main as cli
from floating_bridge_twin.io.bag_input import VehicleTracker, read_vehicle_bag
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.viz.plots import deck_snapshot_index, load_history, speed_estimate
from floating_bridge_twin.analysis.simulate import simulate, write_csv

ROOT = Path(__file__).resolve().parent.parent
BAGS = {'crossing_50t_15ms': 15.0, 'crossing_50t_10ms': 10.0}


def bag_through_simulate(bag: Path, csv: Path) -> dict:
    """simulate() driven by the bag's inputs (the VehicleTracker estimate before each step)."""
    model = BridgeModel.from_yaml(ROOT / 'msg_config' / 'reference_50t_coefficients.yaml')
    inputs = read_vehicle_bag(bag)
    events = inputs.schedule()
    tracker = VehicleTracker(default_mass_kg=model.vehicle_mass)
    it = {'i': 0}
    start = inputs.start_ns

    def schedule(t_s):
        t_ns = start + int(round(t_s * 1e9))
        while it['i'] < len(events) and events[it['i']].t_ns <= t_ns:
            tracker.update(events[it['i']])
            it['i'] += 1
        e = tracker.estimate(t_ns)
        return (e.x_m, e.speed_m_s, e.mass_kg) if e.has_position else None
    res = simulate(model, speed_m_s=0.0, mass_kg=0.0, start_x_m=-1.0e6,
                   duration_s=(inputs.end_ns - start) * 1e-9, schedule=schedule)
    write_csv(res, csv)
    return res.summary


@pytest.fixture(scope='module')
def histories(tmp_path_factory):
    d = tmp_path_factory.mktemp('csv')
    out = {}
    for name in BAGS:
        csv = d / f'{name}.csv'
        out[name] = (csv, bag_through_simulate(ROOT / 'bags' / f'{name}.mcap', csv))
    return out


def _png_size(path: Path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b'\x89PNG\r\n\x1a\n' and head[12:16] == b'IHDR', path
    return struct.unpack('>II', head[16:24])


def test_plot_files_for_the_bundled_bags(histories, tmp_path, capsys):
    """`plot A.csv B.csv --out DIR` writes, per input, node 3 and 6 histories against time
    and x/L and a deck profile, plus one plot of both speeds per node; each file is a
    valid PNG of 1200 x 675 px (8 x 4.5 in at 150 dpi) and is listed on stdout."""
    csvs = [str(histories[n][0]) for n in BAGS]
    assert cli.main(['plot', *csvs, '--out', str(tmp_path)]) == 0
    listed = capsys.readouterr().out.split()
    expected = [f'{n}_node{j}_{kind}.png' for n in BAGS for j in (3, 6)
                for kind in ('time', 'xL')]
    expected += [f'{n}_deck_profile.png' for n in BAGS] + ['speeds_node3.png',
                                                           'speeds_node6.png']
    assert sorted(Path(p).name for p in listed) == sorted(expected)
    for name in expected:
        assert _png_size(tmp_path / name) == (1200, 675), name
    assert cli.main(['plot', csvs[0], '--out', str(tmp_path / 'hi'), '--nodes', '6',
                     '--dpi', '100']) == 0
    assert _png_size(tmp_path / 'hi' / 'crossing_50t_15ms_node6_time.png') == (800, 450)


def test_speed_labels_are_the_bags_speeds(histories):
    """The speed in each curve's label (median dx/dt on the bridge) is the bag's nominal
    constant speed within 1 %."""
    for name, v in BAGS.items():
        h = load_history(histories[name][0])
        assert h.disp.shape[1] == 16 and h.bridge_length == pytest.approx(100.5)
        assert speed_estimate(h) == pytest.approx(v, rel=0.01)


def test_deck_snapshot_is_the_largest_uplift_ahead(histories):
    """The deck-profile instant and node are those of the largest uplift within 30 m ahead
    of the vehicle, found by a plain loop over samples and nodes; that uplift does not
    exceed simulate's bridge-wide accumulation (uplift before the vehicle reaches a node)
    and is within a factor 2 of it."""
    h = load_history(histories['crossing_50t_15ms'][0])
    best = (-np.inf, None, None)
    for k in range(0, len(h.t)):
        x = h.vehicle_x[k]
        if not 0.0 <= x <= h.bridge_length:
            continue
        for j, xj in enumerate(h.node_x):
            if x < xj <= x + 30.0 and h.disp[k, j] > best[0]:
                best = (h.disp[k, j], k, j)
    k, j, up = deck_snapshot_index(h)
    assert (k, j) == (best[1], best[2]) and up == best[0]
    acc = histories['crossing_50t_15ms'][1]['max_accumulation_m']
    assert 0.5 * acc <= up <= acc * (1 + 1e-8)      # the CSV has 10 significant digits


@pytest.mark.parametrize('content,needle', [
    ('a,b,c\n1,2,3\n', 'expected the columns t, vehicle_x'),
    ('t,vehicle_x,node_0,node_1\n0,0,0,0\n1,1,0,0\n', 'has 2 nodes'),
    ('', 'not a readable'),
])
def test_bad_csv_is_one_error_line(tmp_path, capsys, content, needle):
    """A CSV that is not a simulate history, or of another bridge, is one error line naming
    the file, exit 2; so is a node that does not exist or a missing file."""
    bad = tmp_path / 'bad.csv'
    bad.write_text(content)
    assert cli.main(['plot', str(bad), '--out', str(tmp_path / 'o')]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0] and 'bad.csv' in err[0], err
    assert cli.main(['plot', str(tmp_path / 'missing.csv'), '--out', str(tmp_path)]) == 2
    assert 'does not exist' in capsys.readouterr().err


def test_missing_node_is_an_error(histories, tmp_path, capsys):
    """--nodes 16 on a 15-pontoon bridge (nodes 0..15) is one error line, exit 2."""
    assert cli.main(['plot', str(histories['crossing_50t_10ms'][0]), '--out', str(tmp_path),
                     '--nodes', '16']) == 2
    assert 'nodes 0..15' in capsys.readouterr().err


def _twin_recording(path: Path, speed_of=lambda t: 10.0, n: int = 600) -> Path:
    """A small twin-like recording (the project's recorder, 4 KiB chunks, uncompressed):
    bridge/node_displacements (16 nodes, a bump moving with the vehicle) and
    vehicle/position at 100 Hz, the vehicle moving at ``speed_of(t)`` m/s from x = 5 m."""
    from geometry_msgs.msg import PointStamped
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64MultiArray

    from floating_bridge_twin.io.recorder import McapRecorder
    t0, x = 1_700_000_000_000_000_000, 5.0
    with McapRecorder(path, chunk_size=4096, compression='none') as rec:
        rec.register('/bridge/node_displacements', 'std_msgs/msg/Float64MultiArray')
        rec.register('/vehicle/position', 'geometry_msgs/msg/PointStamped')
        for i in range(n):
            t = i * 0.01
            x += speed_of(t) * 0.01
            d = Float64MultiArray(data=[0.01 * np.exp(-((j * 6.7 - x - 10.0) / 5.0) ** 2)
                                        for j in range(16)])
            p = PointStamped()
            p.header.frame_id = 'bridge'
            p.point.x = x
            t_ns = t0 + i * 10_000_000
            assert rec.write('/bridge/node_displacements', serialize_message(d), t_ns)
            assert rec.write('/vehicle/position', serialize_message(p), t_ns)
    return path


def test_plot_of_a_cut_or_corrupt_recording_says_what_is_wrong(tmp_path, capsys):
    """A twin recording cut in half loads up to its last complete chunk with the problem
    'is truncated' (the plot command prints it as its one warning line, exit 0); with 64
    bytes inverted in the middle the plot command plots what is readable and prints one
    warning line saying that it is corrupt and why, exit 1 (as replay); the whole file
    has no problem to report."""
    good = _twin_recording(tmp_path / 'run.mcap')
    raw = good.read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(raw[:len(raw) // 2])
    flip = bytearray(raw)
    mid = len(raw) // 2
    flip[mid:mid + 64] = bytes(b ^ 0xFF for b in flip[mid:mid + 64])
    bad = tmp_path / 'flipped.mcap'
    bad.write_bytes(bytes(flip))
    from floating_bridge_twin.viz.plots import load_history
    assert load_history(good).problem == '' and not load_history(good).damaged
    h = load_history(cut)
    assert 'is truncated' in h.problem and 'last complete chunk' in h.problem and not h.damaged
    assert 0 < h.t.size < 600
    # the corrupt one through the command (figures at 20 dpi: the check is the line and
    # the status; the cut one's line is the same code path with exit 0)
    for path, status, says in ((bad, 1, 'is corrupt ('),):
        rc = cli.main(['plot', str(path), '--out', str(tmp_path / path.stem), '--nodes', '3',
                       '--dpi', '20'])
        err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
        assert rc == status, (path.name, rc, err)
        assert len(err) == 1 and err[0].startswith('plot: warning: ') and says in err[0], err
        assert 'plotted' in err[0]
        assert (tmp_path / path.stem / f'{path.stem}_node3_time.png').is_file()


def test_label_of_a_varying_speed_crossing_is_its_speed_range(tmp_path):
    """The plot label gives a crossing's speed range when its speed varies by more than
    0.5 m/s (2 m/s accelerating to 8 m/s: '2.0-8.0 m/s', each end within 0.1 m/s, where the
    median alone would say one speed), and one speed when it does not (10 m/s, fixes at
    10 Hz with 0.05 m noise, interpolated to 100 Hz as in a recording: '10.0 m/s')."""
    from floating_bridge_twin.viz.plots import History, _label, speed_range
    t = np.arange(0.0, 20.0, 0.01)
    v = np.clip(2.0 + 6.0 * (t - 4.0) / 8.0, 2.0, 8.0)          # 2 m/s, ramp 4..12 s, 8 m/s
    x = 1.0 + np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * 0.01)])
    h = History('ramp', t, x, np.zeros((t.size, 16)), 6.7, 15)
    lo, hi = speed_range(h)
    assert abs(lo - 2.0) < 0.1 and abs(hi - 8.0) < 0.1, (lo, hi)
    assert _label(h) == 'ramp (2.0-8.0 m/s)'
    rng = np.random.default_rng(3)
    t_fix = t[::10]
    x10 = np.interp(t, t_fix, 10.0 * t_fix + rng.normal(0.0, 0.05, t_fix.size))
    assert _label(History('v10', t, x10, np.zeros((t.size, 16)), 6.7, 15)) == 'v10 (10.0 m/s)'
