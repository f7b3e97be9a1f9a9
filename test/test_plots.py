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
    model = BridgeModel.from_yaml(ROOT / 'msg_config' / 'reference_50t.yaml')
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
