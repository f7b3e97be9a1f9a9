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


def _misuse_rows() -> list[tuple[str, int, str]]:
    """The rows of the README's misuse table: (command, exit status, text of the line)."""
    text = (ROOT / 'README.md').read_text()
    body = text.split('<!-- misuse table: test/test_cli.py runs each row -->')[1]
    body = body.split('<!-- end of misuse table -->')[0]
    rows = []
    for line in body.strip().splitlines()[2:]:
        cmd, status, says = (c.strip() for c in line.strip('|').split('|'))
        rows.append((cmd.strip('`'), int(status), says.strip('`')))
    return rows


def test_every_misuse_the_readme_lists_is_one_line_and_a_nonzero_exit(tmp_path, capfd):
    """Each row of the README's misuse table, run as written through the executables'
    own entry points (in this process: the same main functions the console scripts call;
    `CUT.mcap` / `FLIPPED.mcap` made here from a bundled bag), exits with the status the
    table gives, prints exactly one non-empty stderr line containing the table's text, and
    no traceback; nothing the commands name is overwritten or created."""
    import os
    import shlex

    from proc_helpers import ros_domain
    import signal

    os.environ.setdefault('ROS_DOMAIN_ID', str(ros_domain()))
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    from floating_bridge_twin.cli.cmd_replay import plot_main, replay_main
    from floating_bridge_twin.cli.main import main as fbt_main
    from floating_bridge_twin.ros.launch import play_main, twin_main
    raw = (ROOT / 'bags' / 'crossing_50t_10ms.mcap').read_bytes()
    (tmp_path / 'CUT.mcap').write_bytes(raw[:len(raw) // 2])
    flipped = bytearray(raw)
    mid = len(raw) // 2
    flipped[mid:mid + 64] = bytes(b ^ 0xFF for b in flipped[mid:mid + 64])
    (tmp_path / 'FLIPPED.mcap').write_bytes(bytes(flipped))
    entry = {'floating-bridge-twin': lambda a: fbt_main(a[1:]), 'twin': twin_main,
             'play': play_main, 'replay': lambda a: replay_main(a[1:]),
             'plot': lambda a: plot_main(a[1:])}
    protected = {p: p.read_bytes() for p in (ROOT / 'bags').iterdir()}
    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    rows = _misuse_rows()
    assert len(rows) >= 12
    cwd = os.getcwd()
    try:
        for cmd, status, says in rows:
            argv = [a if a not in ('CUT.mcap', 'FLIPPED.mcap') else str(tmp_path / a)
                    for a in shlex.split(cmd)]
            os.chdir(ROOT)
            try:
                got = entry[argv[0]](argv)
            except SystemExit as e:                       # argparse's own refusals
                got = e.code
            err = capfd.readouterr().err
            lines = [ln for ln in err.splitlines() if ln.strip()]
            assert got == status, (cmd, got, err)
            assert len(lines) == 1 and says in lines[0], (cmd, err)
            assert 'Traceback' not in err, (cmd, err)
    finally:
        os.chdir(cwd)
        for s, h in old.items():
            signal.signal(s, h)
    assert {p: p.read_bytes() for p in (ROOT / 'bags').iterdir()} == protected
    assert not Path('/tmp/fbt_plots').exists() or not any(Path('/tmp/fbt_plots').iterdir())


class _Terminal:
    """A text stream that says it is a terminal (what tqdm draws on is kept)."""

    def __init__(self):
        import io
        self.buf = io.StringIO()

    def isatty(self):
        return True

    def write(self, s):
        return self.buf.write(s)

    def flush(self):
        pass


def test_progress_bars_on_a_terminal_only(tmp_path):
    """simulate's bar: none when stderr is not a terminal; on a terminal a tqdm bar whose
    count reaches exactly the run's simulated time (the callback's increments, every
    1000 steps and at the end, add up to the duration: 2.5 s = 1250 steps of 2 ms); not
    drawn at all before its delay (5 s by default). The replay bar (viz.summary.Progress)
    ends at the replayed time, with the message count."""
    import io

    from floating_bridge_twin.analysis.simulate import simulate
    from floating_bridge_twin.cli.main import _progress_bar
    from floating_bridge_twin.core.model import BridgeModel
    from floating_bridge_twin.viz.summary import Progress
    with _progress_bar(1.0, 'simulate', stream=io.StringIO()) as bar:
        assert bar is None
    model = BridgeModel.from_yaml(_config(tmp_path))
    term = _Terminal()
    with _progress_bar(2.5, 'simulate', stream=term, delay_s=0.0) as bar:
        simulate(model, duration_s=2.5, keep_history=False, progress=bar.update)
        assert abs(bar.n - 2.5) < 1e-9
    assert '100%' in term.buf.getvalue() and '2.5/2.5 s simulated' in term.buf.getvalue()
    quiet = _Terminal()
    with _progress_bar(1.0, 'simulate', stream=quiet) as bar:
        simulate(model, duration_s=0.2, keep_history=False, progress=bar.update)
    assert quiet.buf.getvalue() == ''
    rep = _Terminal()
    p = Progress(10.0, rep)
    p.update(4.0, 100)
    p.update(10.0, 250, final=True)
    assert '10.0/10.0 s' in rep.buf.getvalue() and '250 messages' in rep.buf.getvalue()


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
