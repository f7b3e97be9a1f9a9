"""The node's recording under hostile parameters and faults, and hostile input files.

- ``record_dir`` confines what the node writes: a ``record_path`` that resolves outside
  it ('..', an absolute path elsewhere, a symlink out) is refused with an ERROR on
  ``diagnostics`` and the twin keeps publishing; nothing is written outside.
- ``record_max_bytes`` / ``record_max_duration_s`` rotate the recording; every file is a
  finished MCAP that rosbags reads, and together they hold one pose per tick.
- A full disk (the file-size limit RLIMIT_FSIZE of a child process, with SIGXFSZ
  ignored, so a write fails with EFBIG as it would with ENOSPC) stops recording with an
  ERROR diagnostic while the twin keeps publishing, and the file written so far recovers.
- Hostile files (a bag with a custom message type, YAML that asks for Python objects)
  give one-line errors, exit status 2, no traceback, and nothing is evaluated.

In-process nodes run on a private context, a random domain and localhost discovery,
on the wall clock; every wait is on a condition with a generous bounded timeout. The twin
runs the reference bridge under the coefficient water (``reference_50t_coefficients.yaml``):
the checks are the node's, and the default bem model costs seconds per start.
"""

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from proc_helpers import ros_domain

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
rclpy = pytest.importorskip('rclpy')

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import PoseArray  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from floating_bridge_twin.core.errors import InputError  # noqa: E402
from floating_bridge_twin.ros.node import TwinNode  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
BAG = ROOT / 'bags' / 'realistic_crossing_50t.mcap'
#: the reference bridge under the coefficient water (the default scenario is bem)
COEF_YAML = ROOT / 'msg_config' / 'reference_50t_coefficients.yaml'


def _lvl(status) -> int:
    lv = status.level
    return lv[0] if isinstance(lv, (bytes, bytearray)) else int(lv)


class Harness:
    """The twin (wall clock, inputs from BAG) and a listener node on a private context."""

    def __init__(self, params):
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=ros_domain())
        self.twin = self.lst = None
        try:
            # the reference bridge under the coefficient water (the checks are the node's,
            # not the water's; the default bem model costs seconds per start)
            self.twin = TwinNode(context=self.ctx, parameter_overrides=[
                Parameter('config', value=str(COEF_YAML)),
                Parameter('input_bag', value=str(BAG)), *params])
            self.lst = rclpy.create_node('security_listener', context=self.ctx)
            self.ex = SingleThreadedExecutor(context=self.ctx)
            self.ex.add_node(self.twin)
            self.ex.add_node(self.lst)
            self.poses, self.health = [], []
            self.lst.create_subscription(PoseArray, 'bridge/pontoon_poses',
                                         self.poses.append, 100)
            self.lst.create_subscription(DiagnosticArray, 'diagnostics',
                                         lambda m: self.health.extend(m.status), 50)
        except Exception:
            self.close()
            raise

    def spin_until(self, cond, timeout_s=30.0):
        end = time.monotonic() + timeout_s
        while not cond():
            assert time.monotonic() < end, 'timed out waiting'
            self.ex.spin_once(timeout_sec=0.02)

    def close(self):
        for n in (self.twin, self.lst):
            if n is not None:
                n.destroy_node()
        self.twin = self.lst = None
        rclpy.shutdown(context=self.ctx)


def _files(root: Path) -> list[Path]:
    return sorted(p for p in root.rglob('*') if p.is_file())


@pytest.mark.parametrize('how', ['dotdot', 'absolute', 'symlink'])
def test_record_path_outside_record_dir_is_refused_twin_keeps_publishing(tmp_path, how):
    """A record_path that resolves outside record_dir ('../escape.mcap', an absolute
    path in another directory, a symlink inside record_dir pointing out of it) is
    refused: no recorder, no file anywhere outside record_dir (the directory tree is
    listed), an ERROR node-health status naming 'record_path refused' and
    'outside'; meanwhile the twin publishes poses (>= 30, all finite)."""
    rec_dir = tmp_path / 'rec'
    other = tmp_path / 'other'
    rec_dir.mkdir()
    other.mkdir()
    if how == 'dotdot':
        path = '../escape.mcap'
    elif how == 'absolute':
        path = str(other / 'escape.mcap')
    else:
        (rec_dir / 'link').symlink_to(other, target_is_directory=True)
        path = 'link/escape.mcap'
    h = Harness([Parameter('record_dir', value=str(rec_dir)),
                 Parameter('record_path', value=path)])
    try:
        assert h.twin.runtime.recording.recorder is None
        assert 'outside' in h.twin.runtime.recording.error
        h.spin_until(lambda: len(h.poses) >= 30 and any(
            _lvl(s) == 2 and 'record_path refused' in s.message for s in h.health))
    finally:
        h.close()
    assert all(math.isfinite(p.position.z) for m in h.poses for p in m.poses)
    assert _files(tmp_path) == [], _files(tmp_path)


def test_unwritable_record_path_stops_recording_not_the_twin():
    """A record_path whose directory cannot be created (under /proc, refused even to
    root): the recorder is failed from the start ('cannot create'), node health is
    ERROR 'recording failed', and the twin publishes poses (>= 30, finite)."""
    h = Harness([Parameter('record_path', value='/proc/twin_no_such_dir/run.mcap')])
    try:
        assert h.twin.runtime.recording.recorder is not None and 'cannot create' in h.twin.runtime.recording.recorder.failed
        h.spin_until(lambda: len(h.poses) >= 30 and any(
            _lvl(s) == 2 and 'recording failed' in s.message for s in h.health))
    finally:
        h.close()
    assert all(math.isfinite(p.position.z) for m in h.poses for p in m.poses)
    assert not Path('/proc/twin_no_such_dir').exists()


def test_relative_record_path_is_written_under_record_dir(tmp_path):
    """A relative record_path is taken relative to record_dir: the file appears there
    (and nowhere else) and is a finished MCAP that rosbags reads, with one pose per
    tick of the node."""
    from rosbags.highlevel import AnyReader
    rec_dir = tmp_path / 'rec'
    h = Harness([Parameter('record_dir', value=str(rec_dir)),
                 Parameter('record_path', value='sub/run.mcap')])
    try:
        h.spin_until(lambda: h.twin.runtime.ticks >= 50)
    finally:
        ticks = h.twin.runtime.ticks
        h.close()
    assert _files(tmp_path) == [rec_dir / 'sub' / 'run.mcap']
    with AnyReader([rec_dir / 'sub' / 'run.mcap']) as reader:
        n = sum(1 for c, _, _ in reader.messages() if c.topic == '/bridge/pontoon_poses')
    assert n == ticks


def _read_rotated(paths):
    from rosbags.highlevel import AnyReader

    from floating_bridge_twin.io.mcap_read import read_messages
    per_file = []
    for p in paths:
        msgs = [(m.topic, m.log_time_ns) for m in read_messages(p, allow_truncated=False)]
        with AnyReader([p]) as reader:
            other = sorted((c.topic, t) for c, t, _ in reader.messages())
        assert sorted(msgs) == other, p
        per_file.append(msgs)
    return per_file


def _rotated_run(tmp_path, rotation, files):
    """Run the twin recording to tmp_path/run.mcap with the ``rotation`` parameter until
    it has written ``files`` files; finish it; (recorder, ticks of the node)."""
    h = Harness([Parameter('record_path', value=str(tmp_path / 'run.mcap')), rotation])
    try:
        h.spin_until(lambda: len(h.twin.runtime.recording.recorder.paths) >= files, timeout_s=60.0)
    finally:
        rec = h.twin.runtime.recording.recorder
        h.twin.finish_recording()
        ticks = h.twin.runtime.ticks
        h.close()
    return rec, ticks


def test_rotation_by_size_keeps_every_file_under_the_limit_and_loses_nothing(tmp_path):
    """record_max_bytes = 40 kB: the recording rotates into >= 3 files, each a
    finished MCAP no larger than the limit, read identically by the project's reader
    and rosbags; pose log times increase across the files with no duplicate, and the
    files together hold exactly one pose per tick of the node."""
    limit = 40_000
    rec, ticks = _rotated_run(tmp_path, Parameter('record_max_bytes', value=limit), 4)
    paths = rec.paths
    assert paths[0] == tmp_path / 'run.mcap' and paths[1] == tmp_path / 'run_001.mcap'
    sizes = [p.stat().st_size for p in paths]
    assert max(sizes) <= limit, sizes
    per_file = _read_rotated(paths)
    poses = [t for msgs in per_file for topic, t in msgs if topic == '/bridge/pontoon_poses']
    assert len(poses) == ticks
    assert all(b > a for a, b in zip(poses, poses[1:]))


def test_rotation_by_duration_bounds_each_files_span(tmp_path):
    """record_max_duration_s = 0.5: >= 4 files, each spanning < 0.5 s of log time (the
    span of all its log times: inputs from the bag are logged at their own, sometimes
    older, time), and each rotation was needed: with the next file's first message
    (file order) the span would have reached 0.5 s; the poses together are one per
    tick, in increasing log time."""
    from mcap.reader import make_reader
    rec, ticks = _rotated_run(tmp_path, Parameter('record_max_duration_s', value=0.5), 5)
    per_file = _read_rotated(rec.paths)
    spans = [(max(t for _, t in msgs) - min(t for _, t in msgs)) * 1e-9 for msgs in per_file]
    assert all(s < 0.5 for s in spans), spans
    for i, msgs in enumerate(per_file[:-1]):
        with open(rec.paths[i + 1], 'rb') as f:
            _, _, first = next(make_reader(f).iter_messages(log_time_order=False))
        times = [t for _, t in msgs] + [first.log_time]
        assert (max(times) - min(times)) * 1e-9 >= 0.5, (i, spans)
    poses = [t for msgs in per_file for topic, t in msgs if topic == '/bridge/pontoon_poses']
    assert len(poses) == ticks
    assert all(b > a for a, b in zip(poses, poses[1:]))


@pytest.mark.parametrize('name,value', [('record_max_bytes', -1),
                                        ('record_max_duration_s', -0.5),
                                        ('record_max_duration_s', math.inf),
                                        ('input_depth', 0), ('input_depth', 10**6)])
def test_bad_rotation_limits_and_depth_stop_the_start(tmp_path, name, value):
    """A negative or infinite rotation limit, or an input queue depth outside
    [1, 100000], is a configuration error at start (InputError naming the parameter)
    and no file is created."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain())
    try:
        with pytest.raises(InputError, match=name):
            TwinNode(context=ctx, parameter_overrides=[
                Parameter('record_path', value=str(tmp_path / 'x.mcap')),
                Parameter(name, value=value)])
    finally:
        rclpy.shutdown(context=ctx)
    assert _files(tmp_path) == []


_DISK_FULL_CHILD = r'''
import json, math, resource, signal, sys, time
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)      # a write past the limit fails: EFBIG
limit = int(sys.argv[2])
resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from floating_bridge_twin.ros.node import TwinNode
ctx = rclpy.Context()
rclpy.init(context=ctx)           # ROS_DOMAIN_ID from the environment
twin = TwinNode(context=ctx, parameter_overrides=[
    Parameter('input_bag', value=sys.argv[3]), Parameter('record_path', value=sys.argv[1]),
    Parameter('config', value=sys.argv[4])])
lst = rclpy.create_node('listener', context=ctx)
ex = SingleThreadedExecutor(context=ctx)
ex.add_node(twin); ex.add_node(lst)
poses, health = [], []
lst.create_subscription(PoseArray, 'bridge/pontoon_poses',
                        lambda m: poses.append((time.monotonic(), m)), 100)
lst.create_subscription(DiagnosticArray, 'diagnostics',
                        lambda m: health.extend((time.monotonic(), s) for s in m.status), 50)
end = time.monotonic() + 60.0
while twin.runtime.recording.recorder.failed is None and time.monotonic() < end:
    ex.spin_once(timeout_sec=0.02)
failed_at = time.monotonic()
ticks_at_failure = twin.runtime.ticks
after = lambda: [m for t, m in poses if t > failed_at]
while (len(after()) < 100 or not any(t > failed_at for t, _ in health)) \
        and time.monotonic() < end + 30.0:
    ex.spin_once(timeout_sec=0.02)
lv = lambda s: s.level[0] if isinstance(s.level, (bytes, bytearray)) else int(s.level)
out = {'failed': twin.runtime.recording.recorder.failed, 'written': twin.runtime.recording.recorder.message_count,
       'ticks_at_failure': ticks_at_failure, 'ticks': twin.runtime.ticks,
       'poses_after': len(after()),
       'finite_after': all(math.isfinite(p.position.z) for m in after() for p in m.poses),
       'health_after': [(lv(s), s.message) for t, s in health if t > failed_at]}
twin.destroy_node(); lst.destroy_node(); rclpy.shutdown(context=ctx)
print(json.dumps(out))
'''


def test_full_disk_stops_recording_with_error_while_twin_keeps_publishing(tmp_path):
    """A child process whose file-size limit is 150 kB (SIGXFSZ ignored, so a write
    beyond it fails with EFBIG, like ENOSPC on a full disk) runs the twin recording:
    the recorder fails with an OSError text ('File too large'), the file stays within
    the limit and recover() reads it back (the messages the recorder counted, minus at
    most the chunk being written), node health turns ERROR 'recording failed', and the
    twin keeps ticking and publishing finite poses (>= 100 after the failure)."""
    from floating_bridge_twin.io.recover import recover
    limit = 150_000
    rec = tmp_path / 'full.mcap'
    env = dict(os.environ, PYTHONPATH=str(ROOT), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=str(ros_domain()),
               FASTDDS_BUILTIN_TRANSPORTS='UDPv4', ROS_LOG_DIR=str(tmp_path / 'log'))
    res = subprocess.run([sys.executable, '-c', _DISK_FULL_CHILD, str(rec), str(limit),
                          str(BAG), str(COEF_YAML)], env=env, cwd=tmp_path, capture_output=True, text=True,
                         timeout=150)
    assert res.returncode == 0, res.stderr[-3000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out['failed'] and 'File too large' in out['failed'], out['failed']
    assert rec.stat().st_size <= limit
    s = recover(rec)
    assert not s.complete
    assert 0 < s.message_count <= out['written']
    assert s.counts['/bridge/pontoon_poses'] <= out['ticks_at_failure'] + 1
    errors = [m for lv, m in out['health_after'] if lv == 2 and 'recording failed' in m]
    assert errors, out['health_after']
    assert out['poses_after'] >= 100 and out['finite_after']
    assert out['ticks'] >= out['ticks_at_failure'] + 90


def _write_custom_type_bag(path: Path, topic: str) -> None:
    from mcap.writer import Writer
    with open(path, 'wb') as f:
        w = Writer(f)
        w.start(profile='ros2', library='test')
        sid = w.register_schema('acme_msgs/msg/Secret', 'ros2msg',
                                b'uint8[] blob\nacme_msgs/Inner inner\n')
        cid = w.register_channel(topic, 'cdr', sid)
        for i in range(5):
            w.add_message(cid, log_time=i * 10**8, data=b'\x00\x01\x00\x00' + bytes(8),
                          publish_time=i * 10**8)
        w.finish()


def _cli(args, cwd, timeout=60):
    env = dict(os.environ, PYTHONPATH=str(ROOT), ROS_DOMAIN_ID=str(ros_domain()),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    return subprocess.run([sys.executable, '-m', 'floating_bridge_twin.cli', *args], env=env,
                          cwd=cwd, capture_output=True, text=True, timeout=timeout)


def _one_line_error(res, *needles):
    assert res.returncode == 2, (res.returncode, res.stderr[-2000:])
    assert 'Traceback' not in res.stderr, res.stderr
    errors = [ln for ln in res.stderr.splitlines() if 'error:' in ln]
    assert len(errors) == 1, res.stderr
    for n in needles:
        assert n in errors[0], errors[0]


def test_custom_message_type_bag_is_a_clear_error_everywhere(tmp_path):
    """A bag whose /vehicle/speed carries a custom type (acme_msgs/msg/Secret, unknown
    to the twin) as input_bag: the node exits 2 with one line naming the type and the
    expected one; the same file (and one with the custom type on a twin output topic)
    given to replay and to recover: exit 2, one line naming the undecodable type."""
    bag = tmp_path / 'custom.mcap'
    _write_custom_type_bag(bag, '/vehicle/speed')
    res = _cli(['twin', '--ros-args', '-p', f'config:={COEF_YAML}', '-p', f'input_bag:={bag}'],
               tmp_path)
    _one_line_error(res, 'acme_msgs/msg/Secret', 'std_msgs/msg/Float64')
    out_topic = tmp_path / 'custom_out.mcap'
    _write_custom_type_bag(out_topic, '/bridge/pontoon_poses')
    for f in (bag, out_topic):
        _one_line_error(_cli(['replay', str(f), '--rrd', str(tmp_path / 'x.rrd')], tmp_path),
                        'acme_msgs/msg/Secret')
        _one_line_error(_cli(['recover', str(f)], tmp_path), 'acme_msgs/msg/Secret')


def test_yaml_asking_for_python_objects_is_refused_not_evaluated(tmp_path):
    """A scenario YAML with a python/object tag that would run a shell command if it
    were loaded unsafely: the node (config parameter) and simulate exit 2 with one
    ConfigError line, and the command's marker file is never created."""
    marker = tmp_path / 'PWNED'
    cfg = tmp_path / 'evil.yaml'
    cfg.write_text(f'bridge: !!python/object/apply:os.system ["touch {marker}"]\n')
    _one_line_error(_cli(['twin', '--ros-args', '-p', f'config:={cfg}'], tmp_path), 'evil.yaml')
    _one_line_error(_cli(['simulate', str(cfg)], tmp_path), 'evil.yaml')
    assert not marker.exists()


def test_security_enforce_without_keys_refuses_to_start(tmp_path):
    """ROS_SECURITY_ENABLE=true with ROS_SECURITY_STRATEGY=Enforce and a keystore that
    has no enclave for the node: rcl refuses to initialise and the twin exits 2 with
    one line naming the missing enclave directory (no traceback, no unsecured start)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), ROS_DOMAIN_ID=str(ros_domain()),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_SECURITY_ENABLE='true',
               ROS_SECURITY_STRATEGY='Enforce', ROS_SECURITY_KEYSTORE=str(tmp_path / 'keys'))
    res = subprocess.run([sys.executable, '-m', 'floating_bridge_twin.cli', 'twin',
                          '--ros-args', '--enclave', '/floating_bridge_twin/twin'],
                         env=env, cwd=tmp_path, capture_output=True, text=True, timeout=60)
    _one_line_error(res, 'SECURITY ERROR', 'enclaves/floating_bridge_twin/twin')
