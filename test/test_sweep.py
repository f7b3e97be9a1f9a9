"""Sweeps: the parallel grid equals separate simulate runs; the CLI writes its three files
(issue 5)."""

import csv
import json

import pytest

from floating_bridge_twin.cli.main import main
from floating_bridge_twin.core.errors import InputError
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.analysis.simulate import simulate
from floating_bridge_twin.analysis.sweep import crossing_duration, sweep


def _small():
    return BridgeModel.from_yaml('msg_config/reference_50t_coefficients.yaml').replace(pontoons=5, dt=0.002)


def test_parallel_sweep_equals_separate_simulate_runs():
    """Two worker processes, 2 speeds x 2 masses: every row's node and bridge-wide
    accumulation and lowest displacement are those of a separate simulate() call with
    the same speed, mass and duration (bit for bit: same fixed-step core)."""
    m = _small()
    rows = sweep(m, [6.0, 12.0], [20000.0, 50000.0], node=3, workers=2)
    assert [(r['mass_kg'], r['speed_m_s']) for r in rows] == \
        [(20000.0, 6.0), (20000.0, 12.0), (50000.0, 6.0), (50000.0, 12.0)]
    for r in rows:
        s = simulate(m, speed_m_s=r['speed_m_s'], mass_kg=r['mass_kg'],
                     duration_s=crossing_duration(m, r['speed_m_s']), keep_history=False).summary
        assert r['node_accumulation_m'] == s['nodes'][3]['accumulation_m']
        assert r['max_accumulation_m'] == s['max_accumulation_m']
        assert r['min_displacement_m'] == min(n['min_m'] for n in s['nodes'])
    assert rows[3]['max_accumulation_m'] > 0.0


def test_sweep_cli_writes_csv_markdown_plot(tmp_path, capsys):
    out = tmp_path / 'sw'
    cfg = tmp_path / 'small.yaml'
    import yaml
    cfg.write_text(yaml.safe_dump(_small().replace(pontoons=3).to_dict()))
    assert main(['sweep', str(cfg), '--speeds', '8,12', '--masses', '30000', '--node', '2',
                 '--out', str(out), '--workers', '1']) == 0
    d = json.loads(capsys.readouterr().out)
    assert len(d['rows']) == 2
    with (out / 'sweep.csv').open() as f:
        table = list(csv.DictReader(f))
    assert [float(r['speed_m_s']) for r in table] == [8.0, 12.0]
    assert float(table[1]['node_accumulation_m']) == d['rows'][1]['node_accumulation_m']
    assert (out / 'sweep.md').read_text().count('\n') == 4
    assert (out / 'sweep.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert main(['sweep', str(cfg), '--speeds', '0', '--masses', '1', '--out', str(out)]) == 2


def test_bad_grid_names_the_argument():
    with pytest.raises(InputError, match='speeds'):
        sweep(_small(), [-1.0], [1.0])
    with pytest.raises(InputError, match='node'):
        sweep(_small(), [1.0], [1.0], node=9)
