"""The `floating-bridge-twin simulate` command: JSON summary, CSV history, clean errors."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent


def _run(*args):
    return subprocess.run([sys.executable, '-m', 'floating_bridge_twin.cli', *args],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)


def _config(tmp_path, **vehicle):
    cfg = {'bridge': {'pontoons': 5}, 'vehicle': {'mass': 40000.0, 'speed': 8.0, **vehicle},
           'solver': {'dt': 0.002}}
    p = tmp_path / 'small.yaml'
    p.write_text(yaml.safe_dump(cfg))
    return p


def test_simulate_summary_matches_csv(tmp_path):
    """The JSON per-node accumulation/min/max equal those recomputed independently from the
    CSV history (accumulation: max upward displacement while vehicle_x < node x); the
    default duration is the crossing time plus 5 s."""
    cfg = _config(tmp_path)
    out = tmp_path / 'h.csv'
    r = _run('simulate', str(cfg), '--csv', str(out))
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary['run']['duration_s'] == np.float64(5 * 6.7 / 8.0 + 5.0).round(3)
    with out.open() as f:
        rows = list(csv.reader(f))
    assert rows[0] == ['t', 'vehicle_x'] + [f'node_{j}' for j in range(6)]
    data = np.array(rows[1:], dtype=float)
    x, d = data[:, 1], data[:, 2:]
    assert len(summary['nodes']) == 6
    for j, node in enumerate(summary['nodes']):
        before = x < j * 6.7
        acc = max(0.0, d[before, j].max()) if before.any() else 0.0
        assert abs(node['accumulation_m'] - acc) < 1e-8
        assert abs(node['min_m'] - d[:, j].min()) < 1e-8
        assert abs(node['max_m'] - d[:, j].max()) < 1e-8
    assert d[0].tolist() == [0.0] * 6               # starts in the unloaded equilibrium
    assert d[:, 2].min() < -0.05                     # the load pushes node 2 down


def test_overrides(tmp_path):
    """--speed, --mass and --duration override the scenario and appear in the metadata."""
    r = _run('simulate', str(_config(tmp_path)), '--speed', '2', '--mass', '1000',
             '--duration', '1.0')
    assert r.returncode == 0, r.stderr
    run = json.loads(r.stdout)['run']
    assert (run['vehicle_speed_m_s'], run['vehicle_mass_kg'], run['steps']) == (2.0, 1000.0, 500)


def test_errors_are_one_line(tmp_path):
    """A bad key, a missing file and a negative mass exit 2 with a message naming the
    problem, and no traceback."""
    bad = tmp_path / 'bad.yaml'
    bad.write_text('bridge: {pontoon_mass: -3}\n')
    for args, needle in (((str(bad),), 'bridge.pontoon_mass'),
                         ((str(tmp_path / 'none.yaml'),), 'cannot read'),
                         ((str(_config(tmp_path)), '--mass', '-5'), 'mass')):
        r = _run('simulate', *args)
        assert r.returncode == 2
        assert needle in r.stderr and 'Traceback' not in r.stderr


def test_advise_prints_the_advised_speed_and_a_spacing_table(tmp_path, capsys):
    """`advise` on a small bridge (4 bays, 30 t, 10 ms step): the advised speed is one
    of the bisection's, its crossing normal; the spacing table has a row per spacing
    (the --spacing one added) with its class, and the minimum spacing is a spacing whose
    row and every larger one are normal; a bad --spacings is a one-line error."""
    cfg = {'bridge': {'pontoons': 4}, 'vehicle': {'mass': 30000.0}, 'solver': {'dt': 0.01}}
    p = tmp_path / 'tiny.yaml'
    p.write_text(yaml.safe_dump(cfg))
    from floating_bridge_twin.cli.main import main
    rc = main(['advise', str(p), '--mass', '30000', '--vehicles', '2', '--floor', '1',
               '--top', '3', '--tol', '1', '--spacings', '10', '--spacing', '30', '--json'])
    got = capsys.readouterr()
    assert rc == 0, got.err
    out = json.loads(got.out)
    assert 1.0 <= out['advised_speed_m_s'] <= 3.0 and isinstance(out['advice_feasible'], bool)
    rows = out['spacing_table']
    assert [row['spacing_m'] for row in rows] == [10.0, 30.0]
    assert all(row['crossing_class'] in ('normal', 'caution', 'risk', 'halt') for row in rows)
    ms = out['min_spacing_m']
    if ms == ms:                                    # not nan
        assert all(row['crossing_class'] == 'normal' for row in rows if row['spacing_m'] >= ms)
    assert main(['advise', str(p), '--mass', '30000', '--spacings', '10,x']) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and '--spacings' in err


def test_simulate_takes_a_convoy_yaml(tmp_path, capsys):
    """`simulate --vehicles FILE` (a YAML list under `vehicles`, lead first): a convoy whose
    second vehicle is massless gives the single vehicle's summary exactly; a real second
    vehicle changes it and is counted in `run.vehicles`; a row without `mass` is a
    one-line error naming it."""
    from floating_bridge_twin.cli.main import main
    cfg = _config(tmp_path)

    def run(*extra):
        assert main(['simulate', str(cfg), '--duration', '1.5', *extra]) == 0
        return json.loads(capsys.readouterr().out)

    single = run()
    conv = tmp_path / 'convoy.yaml'
    conv.write_text(yaml.safe_dump({'vehicles': [{'mass': 40000.0, 'start_x': 0.0},
                                                 {'mass': 0.0, 'start_x': -10.0}]}))
    ghost = run('--vehicles', str(conv))
    assert ghost['nodes'] == single['nodes'] and ghost['run']['vehicles'] == 2
    conv.write_text(yaml.safe_dump({'vehicles': [{'mass': 40000.0, 'start_x': 0.0},
                                                 {'mass': 40000.0, 'start_x': -10.0}]}))
    two = run('--vehicles', str(conv))
    assert two['nodes'] != single['nodes']
    conv.write_text(yaml.safe_dump({'vehicles': [{'start_x': 0.0}]}))
    assert main(['simulate', str(cfg), '--vehicles', str(conv)]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'vehicles[0]: mass (kg) is required' in err
