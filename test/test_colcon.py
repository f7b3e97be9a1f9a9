"""The package as a ROS 2 workspace sees it: ``colcon build``, the ament index, ``ros2 run``.

A module-scoped fixture copies the package sources into a temporary workspace
(``src/floating_bridge_twin``; the copy keeps the working tree free of build
output) and runs ``colcon build`` there. The environment of ``. install/setup.bash``
(with ``AMENT_PREFIX_PATH`` pointing at the venv first, as the README's "Running it"
says the pip wheels need) is captured once and used for every process below.

``ros2 run P E`` is not on PyPI; what it does is ``prefix =
ament_index_python.get_package_prefix(P)``, then run ``prefix/lib/P/E``, and the
tests do exactly that, in the workspace's environment.

The separate-process test runs the installed ``twin`` fed by the installed
``play`` from ``bags/crossing_50t_15ms.mcap`` on a random ``ROS_DOMAIN_ID`` with
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``; this test process subscribes to the
twin's outputs in a private rclpy context on the same domain.
"""

import math
import os
import shutil
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

import pytest
from proc_helpers import ros_domain
from tree_helpers import copy_sources

ROOT = Path(__file__).resolve().parent.parent
PKG = 'floating_bridge_twin'
VENV = Path(sys.prefix)
#: What colcon needs from the source tree (setup.py's data_files and packages).
SOURCES = ('package.xml', 'setup.py', 'setup.cfg', 'resource', PKG, 'msg_config', 'bags')


def _colcon() -> str | None:
    exe = VENV / 'bin' / 'colcon'
    if exe.is_file():
        return str(exe)
    return shutil.which('colcon')


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    """(workspace path, environment dict of ``. install/setup.bash``) after colcon build."""
    colcon = _colcon()
    if colcon is None:
        pytest.skip('colcon is not installed (pip install -r requirements-dev.txt installs '
                    'colcon-common-extensions)')
    ws = tmp_path_factory.mktemp('ws')
    src = ws / 'src' / PKG
    src.mkdir(parents=True)
    copy_sources(SOURCES, src)
    env = dict(os.environ, VIRTUAL_ENV=str(VENV),
               PATH=f"{VENV / 'bin'}{os.pathsep}{os.environ.get('PATH', '')}")
    env.pop('PYTHONPATH', None)
    env.pop('AMENT_PREFIX_PATH', None)
    build = subprocess.run(
        [colcon, 'build', '--base-paths', 'src', '--event-handlers', 'console_direct-'],
        cwd=ws, env=env, capture_output=True, text=True, timeout=180)
    assert build.returncode == 0, build.stdout + build.stderr
    _seed_kernel_cache(ws)
    # The environment of `. install/setup.bash`, as a user's shell would have it.
    dump = subprocess.run(
        ['bash', '-c', f'export AMENT_PREFIX_PATH="{VENV}"; . install/setup.bash && env -0'],
        cwd=ws, env=env, capture_output=True, timeout=60)
    assert dump.returncode == 0, dump.stderr.decode()
    ros_env = dict(item.split('=', 1) for item in dump.stdout.decode().split('\0') if '=' in item)
    return ws, ros_env


def _seed_kernel_cache(ws: Path) -> None:
    """Copy the source tree's numba cache of the fast kernels next to the installed ones.

    numba accepts a cached kernel only if its source file's mtime and size are those it
    was compiled from; copytree and colcon's install both keep mtimes, so the installed
    twin loads the kernels (under a second) instead of compiling them (~35 s of CPU).
    Where the stamps do not match numba simply compiles: nothing stale can load."""
    cache = ROOT / PKG / 'core' / 'engines' / '__pycache__'
    if not cache.is_dir():
        return
    for engines in (ws / 'install' / PKG).glob(f'lib/python*/site-packages/{PKG}/core/engines'):
        dest = engines / '__pycache__'
        dest.mkdir(exist_ok=True)
        for f in list(cache.glob('fast_*.nb[ic]')) + list(cache.glob('*.sha256')):
            shutil.copy2(f, dest / f.name)


def _ros2_run_path(ros_env, ws, exe: str) -> Path:
    """``ros2 run floating_bridge_twin EXE``'s resolution, in the workspace's environment."""
    code = ('from ament_index_python.packages import get_package_prefix; '
            f'print(get_package_prefix({PKG!r}))')
    out = subprocess.run([sys.executable, '-c', code], env=ros_env, cwd=ws,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return Path(out.stdout.strip()) / 'lib' / PKG / exe


def test_colcon_build_and_ament_index_resolve_twin(workspace):
    """After ``colcon build`` and ``. install/setup.bash``, the ament index gives the
    workspace's install prefix for the package, ``prefix/lib/floating_bridge_twin/twin``
    (and ``play``) are executable files there, the package imported in that environment
    is the installed copy (not the source tree) and its default scenario and parameter
    file resolve to the installed ``share/`` directory."""
    ws, ros_env = workspace
    install = (ws / 'install' / PKG).resolve()
    for exe in ('twin', 'play', 'floating-bridge-twin'):
        p = _ros2_run_path(ros_env, ws, exe)
        assert p.resolve().parent == install / 'lib' / PKG, p
        assert p.is_file() and os.access(p, os.X_OK), p
    code = ('import floating_bridge_twin as f; from floating_bridge_twin.core.config import '
            'config_dir; print(f.__file__); print(config_dir())')
    out = subprocess.run([sys.executable, '-c', code], env=ros_env, cwd=ws,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    mod_file, cfg_dir = (Path(x) for x in out.stdout.split())
    assert install in mod_file.resolve().parents, mod_file
    assert cfg_dir.resolve() == install / 'share' / PKG / 'msg_config'
    assert (cfg_dir / 'twin_params.yaml').is_file() and (cfg_dir / 'reference_50t.yaml').is_file()
    assert (install / 'share' / PKG / 'bags' / 'crossing_50t_15ms.mcap').is_file()


def _level(status) -> int:
    lv = status.level
    return lv[0] if isinstance(lv, (bytes, bytearray)) else int(lv)


@pytest.mark.serial
def test_installed_twin_fed_by_installed_play(workspace, tmp_path):
    """``ros2 run floating_bridge_twin twin --ros-args --params-file <share>/twin_params.yaml``
    (resolved through the ament index) and ``ros2 run floating_bridge_twin play`` of the
    15 m/s, 50 t bag (rate 0.5, /clock) run as separate processes on a random domain
    (the twin on the installed ``reference_50t_coefficients.yaml``: the rate checked below
    is the node's, and the default bem step is three times dearer on a loaded machine),
    localhost discovery. This process receives N finite pontoon poses in frame 'bridge'
    and a wave warning that rises to WARN (the fast heavy case); SIGINT stops both with
    exit status 0 and no traceback; the recording read back with rosbags has poses at
    rate_hz (100 Hz of sim time, within 10 %) over its sim-time span."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from geometry_msgs.msg import PoseArray
    from rclpy.executors import SingleThreadedExecutor
    from rosbags.highlevel import AnyReader

    from floating_bridge_twin.ros.qos import topic_qos
    WARNING_QOS = topic_qos('bridge/wave_warning')

    ws, ros_env = workspace
    domain = ros_domain()
    env = dict(ros_env, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONUNBUFFERED='1')
    share = ws / 'install' / PKG / 'share' / PKG
    twin_exe = _ros2_run_path(env, ws, 'twin')
    play_exe = _ros2_run_path(env, ws, 'play')
    rec = tmp_path / 'twin.mcap'

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    procs = []
    poses, warnings = [], []
    try:
        node = rclpy.create_node('colcon_test', context=ctx)
        node.create_subscription(PoseArray, 'bridge/pontoon_poses', poses.append, 50)
        node.create_subscription(DiagnosticArray, 'bridge/wave_warning',
                                 lambda m: warnings.append(m.status[0]), WARNING_QOS)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        twin = subprocess.Popen(
            [str(twin_exe), '--ros-args', '--params-file', str(share / 'msg_config' /
             'twin_params.yaml'), '-p', 'use_sim_time:=true', '-p', f'record_path:={rec}',
             '-p', f"config:={share / 'msg_config' / 'reference_50t_coefficients.yaml'}"],
            env=env, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        procs.append(twin)
        t_end = time.monotonic() + 60.0         # the node warms its core up first
        while node.count_publishers('/bridge/pontoon_poses') == 0:
            assert time.monotonic() < t_end and twin.poll() is None, 'twin did not start'
            ex.spin_once(timeout_sec=0.05)
        play = subprocess.Popen(
            [str(play_exe), str(share / 'bags' / 'crossing_50t_15ms.mcap'), '--rate', '0.5'],
            env=env, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        procs.append(play)
        warn = _level(DiagnosticStatus(level=DiagnosticStatus.WARN))
        def sim_span_s():
            if len(poses) < 2:
                return 0.0
            a, b = poses[0].header.stamp, poses[-1].header.stamp
            return (b.sec - a.sec) + (b.nanosec - a.nanosec) * 1e-9
        # Until 4 s of sim time were received and WARN was seen (the bag lasts 18 s at
        # rate 0.5; discovery between the processes can take a few seconds).
        t_end = time.monotonic() + 30.0
        while time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.05)
            if sim_span_s() >= 4.0 and any(_level(s) >= warn for s in warnings):
                break
        assert twin.poll() is None, twin.communicate()[0].decode()
        twin.send_signal(signal.SIGINT)
        play.send_signal(signal.SIGINT)
        out = twin.communicate(timeout=20)[0].decode()
        play_out = play.communicate(timeout=20)[0].decode()
        ex.shutdown(timeout_sec=1.0)
        node.destroy_node()
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.communicate()
        if ctx.ok():
            rclpy.shutdown(context=ctx)
    assert twin.returncode == 0, out
    assert play.returncode == 0, play_out
    assert 'Traceback' not in out and 'Traceback' not in play_out, out + play_out
    assert 'recording finished' in out, out
    assert poses, f'no poses received\n{out}'
    for m in poses[-20:]:
        assert m.header.frame_id == 'bridge' and len(m.poses) == 15
        for p in m.poses:
            assert all(math.isfinite(v) for v in (p.position.x, p.position.z,
                                                  p.orientation.y, p.orientation.w))
    # STALE (3, before the first fix) is no wave level: the highest assessed one rises
    levels = [_level(s) for s in warnings if _level(s) != 3]
    assert levels and max(levels) >= warn, f'levels seen {sorted(set(levels))}\n{out}'
    with AnyReader([rec]) as reader:
        t_poses = [t for conn, t, _ in reader.messages()
                   if conn.topic == '/bridge/pontoon_poses']
    span_s = (t_poses[-1] - t_poses[0]) * 1e-9
    assert span_s > 3.0, span_s
    # 100 Hz of sim time: the median pose interval (a stall of this machine's vCPU makes
    # the sim-time timer skip periods, which moves the mean rate but not the median),
    # and at least half the ticks of the span. Back to 11 ms: the skipped periods of the
    # session-4 merges came from ~230 advice and static-table steps in every sim-time
    # tick; the advice (and the table) now run in the child process under sim time too
    # (benchmarks/README.md, "The sim-time twin fed by play": median 10.0-10.1 ms in
    # 4 of 5 runs at load 10-12, against 10-25 ms with the advice in the tick).
    period_ms = statistics.median(b - a for a, b in zip(t_poses, t_poses[1:])) * 1e-6
    assert 9.0 <= period_ms <= 11.0, f'{period_ms:.2f} ms of sim time between poses'
    assert len(t_poses) - 1 >= 50.0 * span_s, (len(t_poses), span_s)
