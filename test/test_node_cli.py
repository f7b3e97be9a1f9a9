"""The twin as a user starts it: the README's own commands, ``--help``, and signals at start-up.

Processes on a random ROS domain with localhost discovery; the test process listens with
rclpy. Kept few and short (they start real twins).
"""

import os
import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from proc_helpers import ros_domain, sigkill

os.environ['ROS_DOMAIN_ID'] = DOMAIN = str(ros_domain())
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
rclpy = pytest.importorskip('rclpy')

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import PointStamped  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402

from floating_bridge_twin.ros.qos import topic_qos  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent
ENV = dict(os.environ, PYTHONPATH=str(ROOT), ROS_DOMAIN_ID=DOMAIN,
           ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
#: the README's pair: the wall-clock twin and the player, as the README writes them
README_TWIN = ('.venv/bin/floating-bridge-twin twin --ros-args --params-file '
               'msg_config/twin_params.yaml')
README_PLAY = '.venv/bin/play bags/crossing_50t_10ms.mcap --rate 1.0 --loop'
BAG_SPEED_M_S = 10.0    # the vehicle's speed in that bag
L_M = 100.5


def _readme_command(cmd: str) -> list[str]:
    """The README line ``cmd`` (asserted present as written), run with this venv's bin/."""
    text = (ROOT / 'README.md').read_text()
    assert re.search(r'^\s*' + re.escape(cmd) + r'(\s|$)', text, re.M), cmd
    argv = shlex.split(cmd)
    return [str(BIN / Path(argv[0]).name)] + argv[1:]


def _kv(status) -> dict:
    return {kv.key: kv.value for kv in status.values}


def test_readme_pair_never_ok_with_the_vehicle_placed_absurdly(tmp_path):
    """The README's two commands run together (wall-clock twin with the shipped params,
    `play` of the 10 m/s bag with its defaults; the twin runs the default scenario, bem
    water): the twin places the vehicle where the bag says (every non-STALE warning's
    vehicle_x_m within 3 m of the bag's latest fix heard here, plus the distance the
    vehicle covers in the largest lag behind its clock that the twin reports on
    diagnostics, at most MAX_LAG_S = 0.5 s: 5 m), gives non-STALE warnings while the vehicle is on the deck, and never an
    OK with an absurd vehicle x. Before that, the same bag played with its recorded 2025
    stamps (`play --time bag`, what `play` did before; at 4x to save time) gets no OK at
    all: the fixes are rejected as stale_stamp (counted on diagnostics), the warning is
    STALE naming it, even once the bag's vehicle is on the deck."""
    twin = subprocess.Popen(_readme_command(README_TWIN), cwd=ROOT, env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(DOMAIN))   # the twin's (other modules move the env's)
    node = rclpy.create_node('readme_listener', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    got = {'w': [], 'fix': None, 'diag': []}

    def on_warning(msg):
        st = msg.status[0]
        got['w'].append((int.from_bytes(st.level, 'little') if isinstance(st.level, bytes)
                         else int(st.level), _kv(st), st.message, got['fix']))

    def on_fix(msg):
        got['fix'] = msg.point.x

    node.create_subscription(DiagnosticArray, 'bridge/wave_warning', on_warning,
                             topic_qos('bridge/wave_warning'))
    node.create_subscription(DiagnosticArray, 'diagnostics',
                             lambda m: got['diag'].append(_kv(m.status[0])),
                             topic_qos('diagnostics'))
    node.create_subscription(PointStamped, 'vehicle/position', on_fix,
                             topic_qos('vehicle/position'))
    players = []

    def spin(seconds, until=None):
        end = time.monotonic() + seconds
        while time.monotonic() < end and not (until and until()):
            ex.spin_once(timeout_sec=0.05)
        assert until is None or until(), f'timed out after {seconds} s'

    def past(x_m):                  # the bag's vehicle heard here beyond x_m
        return lambda: got['fix'] is not None and got['fix'] > x_m
    try:
        end = time.monotonic() + 60
        while not got['diag']:                  # the twin is up: it publishes its health
            if twin.poll() is not None or time.monotonic() > end:
                sigkill(twin)
                raise AssertionError(f'no diagnostics from the twin within 60 s: '
                                     f'{twin.communicate(timeout=10)[0][-3000:]!r}')
            spin(0.2)
        # 1. the old behaviour: the bag's own stamps, to a twin on the wall clock
        old = _readme_command(README_PLAY)[:2] + ['--time', 'bag', '--rate', '4']
        players.append(subprocess.Popen(old, cwd=ROOT, env=ENV, stdout=subprocess.DEVNULL,
                                        stderr=subprocess.DEVNULL))
        spin(30.0, lambda: past(20.0)() and int(got['diag'][-1].get(
            'vehicle/position_rejected_stale_stamp', 0)) > 10)
        sigkill(players[-1])
        before = list(got['w'])
        assert before and all(lv == 3 for lv, *_ in before), [w[:1] for w in before]
        assert any('stale_stamp' in msg for _, _, msg, _ in before), before[-1][2]
        # 2. the README's pair
        got['w'].clear()
        got['fix'] = None
        players.append(subprocess.Popen(_readme_command(README_PLAY), cwd=ROOT, env=ENV,
                                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        spin(30.0, past(20.0))          # 2 s on the deck: ~20 periodic warnings
    finally:
        for p in players:
            sigkill(p)
        twin.send_signal(signal.SIGINT)
        try:
            out = twin.communicate(timeout=20)[0].decode()
        finally:
            sigkill(twin)
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    assert twin.returncode == 0, out
    fresh = [(lv, kv, fix) for lv, kv, _, fix in got['w'] if lv != 3]
    on_deck = [(lv, kv, fix) for lv, kv, fix in fresh if fix is not None and 0 < fix < L_M]
    health = got['diag'][-1]
    assert len(on_deck) >= 10, (len(got['w']), [w[2] for w in got['w'][-3:]], health,
                                out[-3000:])
    # the twin steps up to MAX_LAG_S behind its clock when it cannot keep up (the bem
    # step under load): its vehicle is where the bag put it at the twin's own time, so
    # the bound is 3 m plus the bag's speed times the largest lag the twin reported
    tol_m = 3.0 + BAG_SPEED_M_S * float(health['max_lag_ms']) * 1e-3
    for lv, kv, fix in fresh:       # fix None: the twin heard the bag before this listener
        x = float(kv['vehicle_x_m'])
        assert -200.0 <= x <= L_M + 200.0 and (fix is None or abs(x - fix) < tol_m), \
            (lv, kv, fix, tol_m, health)
    assert int(got['diag'][-1].get('vehicle/position_rejected', -1)) >= 10   # the first part


def _catches_sigterm(pid: int) -> bool:
    """The process has a SIGTERM handler (SigCgt in /proc): the launcher's first line ran."""
    try:
        with open(f'/proc/{pid}/status') as f:
            for line in f:
                if line.startswith('SigCgt:'):
                    return bool(int(line.split()[1], 16) >> (signal.SIGTERM - 1) & 1)
    except FileNotFoundError:
        return False
    return False


def test_signal_at_any_moment_of_start_up_exits_0_cleanly(tmp_path):
    """`twin` (the README's command) is sent SIGINT or SIGTERM at 0, 0.5, 1, 2 s after
    the launcher's first line (it catches SIGTERM from then on: /proc SigCgt; before it
    only the interpreter runs), which lands in the imports, rclpy.init, the model, the
    engine warm-up and the first ticks, and once more after start-up is complete (the
    'twin 0.1.0: ...' line): every one exits 0 with no traceback and no rcl
    'context is invalid' message."""
    cmd = _readme_command(README_TWIN)[:2] + ['--ros-args', '-p', 'advice_process:=false']
    cases = [(signal.SIGINT, 0.0), (signal.SIGTERM, 0.5), (signal.SIGINT, 1.0),
             (signal.SIGTERM, 2.0), (signal.SIGINT, None)]
    procs = []
    try:
        for sig, delay in cases:
            log = open(tmp_path / f'{len(procs)}.log', 'w+b')
            procs.append((sig, delay, subprocess.Popen(cmd, cwd=tmp_path, env=ENV, stdout=log,
                                                       stderr=subprocess.STDOUT), log))
        t_ready = {}
        end = time.monotonic() + 60
        while len(t_ready) < len(procs):
            assert time.monotonic() < end, 'no launcher installed its handlers'
            for i, (_, _, p, _) in enumerate(procs):
                if i not in t_ready and (_catches_sigterm(p.pid) or p.poll() is not None):
                    t_ready[i] = time.monotonic()
            time.sleep(0.002)
        order = sorted((t_ready[i] + (d if d is not None else 0.0), i)
                       for i, (_, d, _, _) in enumerate(procs) if d is not None)
        for t, i in order:
            time.sleep(max(0.0, t - time.monotonic()))
            procs[i][2].send_signal(procs[i][0])
        i_last = len(procs) - 1
        end = time.monotonic() + 60
        while b'pontoons, dt' not in (tmp_path / f'{i_last}.log').read_bytes():
            assert time.monotonic() < end and procs[i_last][2].poll() is None
            time.sleep(0.05)
        procs[i_last][2].send_signal(procs[i_last][0])
        for sig, delay, p, log in procs:
            p.wait(timeout=30)
            log.seek(0)
            out = log.read().decode(errors='replace')
            assert p.returncode == 0, (sig.name, delay, p.returncode, out[-2000:])
            assert 'Traceback' not in out and 'context is invalid' not in out, (sig.name, out)
    finally:
        for _, _, p, log in procs:
            sigkill(p)
            log.close()


def test_twin_help_prints_usage_without_starting_ros():
    """`twin --help` and `floating-bridge-twin twin --help` print the usage and exit 0;
    the launcher answers it without importing rclpy (so no ROS context, no node)."""
    for cmd in ([str(BIN / 'floating-bridge-twin'), 'twin', '--help'],
                [sys.executable, '-c', 'import sys; from floating_bridge_twin.ros.launch import '
                 "twin_main; r = twin_main(['twin', '-h']); "
                 "assert 'rclpy' not in sys.modules, 'rclpy imported'; sys.exit(r)"]):
        r = subprocess.run(cmd, cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=60)
        assert r.returncode == 0 and r.stdout.startswith('usage: twin'), (cmd, r.stdout,
                                                                          r.stderr)
        assert 'use_sim_time' in r.stdout and not r.stderr, r.stderr
