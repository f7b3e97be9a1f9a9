"""ROS conventions and live views of the twin node (issue 16, items 6 and 7), real rclpy.

The managed (lifecycle) node is driven through its transitions by the shipped client
(``floating-bridge-twin lifecycle``), the ``~/reset`` service is called, and the
diagnostics' names, hardware ids and frames are read back from the topics and from the
recording. The live views are checked as an operator's tools see them: a WebSocket
client speaking the Foxglove protocol (``foxglove.sdk.v1``) subscribes and decodes the
scene (protobuf, with the schema the server advertises) and the warning (JSON), and a
headless rerun viewer (``rerun --save``) receives the rerun stream. Each node spins in a
thread of its own private context, on a random domain kept on this machine.
"""

import base64
import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from proc_helpers import TwinContext, ros_domain

os.environ['ROS_DOMAIN_ID'] = str(ros_domain())
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

rclpy = pytest.importorskip('rclpy')

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from lifecycle_msgs.msg import Transition  # noqa: E402
from lifecycle_msgs.srv import ChangeState, GetState  # noqa: E402
from geometry_msgs.msg import PoseArray  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402

import floating_bridge_twin.cli.main as cli  # noqa: E402
from floating_bridge_twin.ros.lifecycle import ManagedTwinNode, lifecycle_client  # noqa: E402
from floating_bridge_twin.ros.node import TwinNode  # noqa: E402
from floating_bridge_twin.ros.qos import topic_qos  # noqa: E402
from floating_bridge_twin.runtime.params import validate  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
BAG = ROOT / 'bags' / 'realistic_crossing_50t.mcap'


class Spinning(TwinContext):
    """A twin node and a peer node on a private context, spun by a background thread."""

    def __init__(self, cls, overrides):
        # the reference bridge under the coefficient water unless a test names a config
        # (the lifecycle is the node's; the default bem model costs seconds per start)
        overrides = {'config': str(ROOT / 'msg_config' / 'reference_50t_coefficients.yaml'),
                     **overrides}
        super().__init__(cls, overrides, peer_name='lifecycle_test_peer')
        self.ex = self.executor
        self.got, self._clients = {}, {}
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        try:
            self.ex.spin()
        except Exception:       # noqa: BLE001 - the context shut down under it
            pass

    def listen(self, topic, msg_type):
        self.got[topic] = out = []
        self.peer.create_subscription(msg_type, topic, out.append, topic_qos(topic))
        return out

    def call(self, srv_type, name, request=None, timeout_s=30.0):
        cli_ = self._clients.get(name)
        if cli_ is None:
            cli_ = self._clients[name] = self.peer.create_client(srv_type, name)
        assert cli_.wait_for_service(timeout_sec=timeout_s), name
        fut = cli_.call_async(srv_type.Request() if request is None else request)
        t0 = time.monotonic()
        while not fut.done() and time.monotonic() - t0 < timeout_s:
            time.sleep(0.01)
        return fut.result()

    def close(self):
        super().close()
        if hasattr(self, 'thread'):
            self.thread.join(timeout=5.0)


def _wait(cond, timeout_s, what):
    t0 = time.monotonic()
    while not cond():
        assert time.monotonic() - t0 < timeout_s, f'timed out waiting for {what}'
        time.sleep(0.02)


def _transition(s, label):
    """A transition asked through the peer node's ChangeState client (the standard
    lifecycle_msgs service, as any manager calls it): (success, state label after)."""
    ok = s.call(ChangeState, '/twin/change_state',
                ChangeState.Request(transition=Transition(label=label))).success
    return ok, s.call(GetState, '/twin/get_state').current_state.label


def _cli(capsys, *args):
    """A CLI command in this process: (exit status, its one line)."""
    code = cli.main([*args, '--node', '/twin'])
    out = capsys.readouterr()
    return code, (out.out + out.err).strip()


def test_text_parameters_are_validated():
    """frame_id must be a tf frame name (no leading /, no spaces, not empty), rerun_connect
    a rerun URL or '', foxglove_host an address; foxglove_port is an int in [0, 65535]:
    each bad value is refused with a reason naming the parameter, a good one passes."""
    for good in ({'frame_id': 'bridge'}, {'frame_id': 'site_a/bridge1'},
                 {'rerun_connect': ''}, {'rerun_connect': 'rerun+http://127.0.0.1:9876/proxy'},
                 {'foxglove_port': 0}, {'foxglove_port': 8765}, {'foxglove_host': '0.0.0.0'}):
        assert validate(good) == '', good
    for bad, name in (({'frame_id': '/bridge'}, 'frame_id'), ({'frame_id': ''}, 'frame_id'),
                      ({'frame_id': 'my bridge'}, 'frame_id'), ({'frame_id': 'a//b'}, 'frame_id'),
                      ({'rerun_connect': 'localhost:9876'}, 'rerun_connect'),
                      ({'foxglove_port': 70000}, 'foxglove_port'),
                      ({'foxglove_port': 1.5}, 'foxglove_port'),
                      ({'foxglove_host': ''}, 'foxglove_host')):
        reason = validate(bad)
        assert reason.startswith(name) and repr(bad[name]) in reason, (bad, reason)


def test_foxglove_layout_file_is_the_generated_one():
    """msg_config/foxglove_layout.json is what viz.foxglove_live.layout() writes (foxglove
    SDK's layout types), with a 3D panel showing the scene topic and panels on the
    warning topic (indicator of its level, its fields)."""
    from floating_bridge_twin.viz.foxglove_live import SCENE_TOPIC, WARNING_TOPIC, layout
    text = (ROOT / 'msg_config' / 'foxglove_layout.json').read_text()
    assert text == layout()
    panels = []

    def walk(node):
        if isinstance(node, dict):
            if node.get('type') == 'panel':
                panels.append(node)
            for v in node.values():
                walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)
    walk(json.loads(text))
    kinds = {p['panelType']: p for p in panels}
    assert kinds['ThreeDee']['config']['topics'][SCENE_TOPIC]['visible'] is True
    assert kinds['Indicator']['config']['path'] == f'{WARNING_TOPIC}.level'
    assert kinds['RawMessages']['config']['topicPath'] == WARNING_TOPIC


@pytest.mark.serial          # a machine stall over MAX_LAG_S would drop steps too
def test_managed_node_lifecycle_reset_frame_and_diagnostic_names(tmp_path, capsys):
    """The managed twin starts unconfigured (no publishers, no twin); the shipped client
    (floating-bridge-twin lifecycle) reads its state and refuses a transition that is
    not possible; configure builds the twin (inactive: no ticks); activate runs it:
    poses, markers and diagnostics are in the frame_id parameter's frame, statuses are
    named '<node name>: <task>' with hardware_id = frame_id; ~/reset (floating-bridge-twin
    reset) restarts from equilibrium (the core's time starts again at the reset, no
    vehicle) and is published as 'twin: reset'; the standard ChangeState service
    refuses cleanup from active; deactivate pauses (no ticks) and a later activate resumes
    without dropping the paused time; a reset while inactive is recorded, not published;
    cleanup finishes the recording, which holds both resets; shutdown finalizes. A configure with a bad frame_id fails and stays
    unconfigured."""
    rec = tmp_path / 'run.mcap'
    s = Spinning(ManagedTwinNode, {'advice_process': False, 'frame_id': 'bridge_a',
                                   'record_path': str(rec), 'rate_hz': 50.0})
    try:
        tw = s.twin
        assert tw.runtime is None and tw.pubs == {}
        assert _cli(capsys, 'lifecycle', 'get') == (0, '/twin: unconfigured')
        code, line = _cli(capsys, 'lifecycle', 'set', 'activate')
        assert code == 1 and 'not possible from unconfigured' in line and 'configure' in line
        assert _cli(capsys, 'lifecycle', 'set', 'configure') == (0, '/twin: unconfigured -> inactive')
        assert tw.runtime is not None and set(tw.pubs) and tw._timer is None
        time.sleep(0.3)
        assert tw.runtime.ticks == 0                      # inactive: not running
        diag = s.listen('diagnostics', DiagnosticArray)
        poses = s.listen('bridge/pontoon_poses', PoseArray)
        markers = s.listen('bridge/markers', MarkerArray)
        warn = s.listen('bridge/wave_warning', DiagnosticArray)
        assert _cli(capsys, 'lifecycle', 'set', 'activate') == (0, '/twin: inactive -> active')
        _wait(lambda: diag and markers and warn and len(poses) > 5, 10, 'outputs')
        for m in diag + poses[:3] + warn:
            assert m.header.frame_id == 'bridge_a'
        assert all(mk.header.frame_id == 'bridge_a' for mk in markers[0].markers)
        st = diag[0].status[0]
        assert (st.name, st.hardware_id) == ('twin: node health', 'bridge_a')
        assert (warn[0].status[0].name, warn[0].status[0].hardware_id) == \
            ('twin: wave accumulation', 'bridge_a')
        rt = tw.runtime
        _wait(lambda: rt.state.steps > 40, 10, 'steps')
        before = rt.state.steps
        code, line = _cli(capsys, 'reset')
        assert code == 0 and 'reset to the unloaded equilibrium' in line
        assert rt.resets == 1
        _wait(lambda: any(d.status[0].name == 'twin: reset' for d in diag), 5, 'reset status')
        reset_st = [d.status[0] for d in diag if d.status[0].name == 'twin: reset'][0]
        kv = {k.key: k.value for k in reset_st.values}
        assert int(kv['steps']) >= before and reset_st.hardware_id == 'bridge_a'
        # the core's time started again at the reset: t0 after it, t = time since it
        _wait(lambda: rt.t0_ns is not None, 5, 'the first tick after the reset')
        reset_ns = int(kv['clock_ns'])
        assert rt.t0_ns >= reset_ns
        since_s = (tw.get_clock().now().nanoseconds - reset_ns) * 1e-9
        assert rt.state.t <= since_s + 0.05 and not rt.has_vehicle
        assert _transition(s, 'deactivate') == (True, 'inactive')
        ticks, dropped, t_paused = rt.ticks, rt.dropped_steps, rt.state.t
        time.sleep(0.8)                         # longer than MAX_LAG_S: would be dropped
        assert rt.ticks == ticks
        assert _transition(s, 'activate') == (True, 'active')
        _wait(lambda: rt.ticks > ticks + 10, 5, 'ticks after the pause')
        assert rt.dropped_steps == dropped      # the pause was skipped, not dropped ...
        assert rt.state.t < t_paused + 0.6      # ... nor simulated
        assert _transition(s, 'cleanup') == (False, 'active')     # rcl: only from inactive
        assert _transition(s, 'deactivate') == (True, 'inactive')
        assert s.call(Trigger, '/twin/reset').success  # inactive: recorded, not published
        assert rt.resets == 2
        time.sleep(0.3)
        assert sum(d.status[0].name == 'twin: reset' for d in diag) == 1
        assert _transition(s, 'cleanup') == (True, 'unconfigured')
        assert tw.runtime is None and tw.pubs == {}
        res = s.call(Trigger, '/twin/reset')
        assert not res.success and 'not configured' in res.message
        assert _transition(s, 'shutdown') == (True, 'finalized')
    finally:
        s.close()
    from mcap_ros2.reader import read_ros2_messages
    names = [m.ros_msg.status[0].name for m in read_ros2_messages(str(rec))
             if m.channel.topic == '/diagnostics']
    assert names.count('twin: reset') == 2 and 'twin: node health' in names
    # a bad frame_id: configure fails with a logged reason, the node stays unconfigured
    s = Spinning(ManagedTwinNode, {'advice_process': False, 'frame_id': '/no good'})
    try:
        assert _transition(s, 'configure') == (False, 'unconfigured')
        assert s.twin.runtime is None
    finally:
        s.close()


def _free_port() -> int:
    with socket.socket() as so:
        so.bind(('127.0.0.1', 0))
        return so.getsockname()[1]


def _reachable(port: int) -> bool:
    try:
        with socket.create_connection(('127.0.0.1', port), timeout=0.5):
            return True
    except OSError:
        return False


def test_a_live_view_that_cannot_start_is_one_error_and_the_twin_runs_on():
    """A rerun URL where no viewer listens, and a Foxglove port already taken, each give
    one error line (logged and kept in ``errors``) and no view; ticks go on without
    them (LiveViews.tick with no view is a no-op)."""
    from floating_bridge_twin.core.model import BridgeModel
    from floating_bridge_twin.viz.live import LiveViews
    logged = []
    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen()
        busy = taken.getsockname()[1]
        free = _free_port()
        lv = LiveViews(BridgeModel(), frame_id='bridge', name='/twin', foxglove_port=busy,
                       rerun_connect=f'rerun+http://127.0.0.1:{free}/proxy',
                       log=lambda level, text: logged.append((level, text)))
    assert lv.views == [] and not lv.active and len(lv.errors) == 2
    assert [lv_ for lv_, _ in logged] == ['error', 'error']
    assert 'Foxglove live view not started' in lv.errors[0]
    assert f'no rerun viewer at rerun+http://127.0.0.1:{free}/proxy' in lv.errors[1]
    assert all('\n' not in e for e in lv.errors)
    lv.tick(1, None)
    lv.close()


def _proto_class(channel: dict, name: str):
    """The protobuf message class of an advertised channel, from its own schema (a
    base64 FileDescriptorSet, as the Foxglove app reads it)."""
    assert channel['encoding'] == 'protobuf' and channel['schemaEncoding'] == 'protobuf'
    return _proto_from_fds(base64.b64decode(channel['schema']), name)


def _proto_from_fds(data: bytes, name: str):
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
    fds = descriptor_pb2.FileDescriptorSet.FromString(data)
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))


def _rot_y(theta, a, b):
    """Ry(theta) (a, 0, b) per row (the rotation about +y of the pontoon pitch)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([c * a + s * b, np.zeros_like(c), -s * a + c * b], axis=1)


def _json_value(text):
    try:
        v = float(text)
    except ValueError:
        return text
    return v if math.isfinite(v) else None


def test_foxglove_and_rerun_live_views(tmp_path):
    """With foxglove_port and rerun_connect set, a Foxglove WebSocket client subscribes to
    /bridge/scene and /bridge/wave_warning and receives binary message data: the
    SceneUpdate (decoded with the advertised protobuf schema) has one cube per pontoon
    at the pose published on bridge/pontoon_poses at the same time stamp (to 1e-9 m),
    the hull boxes join at the hinges, the water line is at z = 0 and the vehicle box
    appears with the bag's vehicle, all in frame frame_id; each warning carries every
    key/value of the bridge/wave_warning message of its time stamp (numbers as numbers).
    A headless rerun viewer receives the rerun stream: pontoon boxes per frame at the
    published poses (f32)."""
    from websockets.sync.client import connect
    port, rr_port = _free_port(), _free_port()
    rrd = tmp_path / 'live.rrd'
    viewer = subprocess.Popen(
        [str(Path(sys.executable).with_name('rerun')), '--port', str(rr_port), '--bind',
         '127.0.0.1', '--save', str(rrd)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        start_new_session=True)         # its own group: the wrapper's viewer binary is stopped too
    s = None
    try:
        _wait(lambda: _reachable(rr_port), 30, 'the rerun viewer')
        s = Spinning(TwinNode, {'advice_process': False, 'input_bag': str(BAG),
                                'frame_id': 'bridge_b', 'foxglove_port': port,
                                'rerun_connect': f'rerun+http://127.0.0.1:{rr_port}/proxy'})
        poses = s.listen('bridge/pontoon_poses', PoseArray)
        warns = s.listen('bridge/wave_warning', DiagnosticArray)
        m = s.twin.model
        with connect(f'ws://127.0.0.1:{port}', subprotocols=['foxglove.sdk.v1'],
                     open_timeout=10) as ws:
            channels = {}
            while not {'/bridge/scene', '/bridge/wave_warning'} <= set(channels):
                msg = json.loads(ws.recv(timeout=10))
                if msg['op'] == 'advertise':
                    channels.update({c['topic']: c for c in msg['channels']})
            scene_ch, warn_ch = channels['/bridge/scene'], channels['/bridge/wave_warning']
            assert scene_ch['schemaName'] == 'foxglove.SceneUpdate'
            SceneUpdate = _proto_class(scene_ch, 'foxglove.SceneUpdate')
            ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                {'id': 1, 'channelId': scene_ch['id']}, {'id': 2, 'channelId': warn_ch['id']}]}))
            scenes, fx_warns = [], []
            t0 = time.monotonic()
            while (len(scenes) < 15 or len(fx_warns) < 5) and time.monotonic() - t0 < 20:
                data = ws.recv(timeout=10)
                if isinstance(data, str):
                    continue
                assert data[0] == 0x01                          # message data
                sub = int.from_bytes(data[1:5], 'little')
                log_ns = int.from_bytes(data[5:13], 'little')
                if sub == 1:
                    scenes.append((log_ns, SceneUpdate.FromString(data[13:])))
                elif sub == 2:
                    fx_warns.append((log_ns, json.loads(data[13:])))
        time.sleep(0.2)
        assert s.twin.live.errors == [] and len(s.twin.live.views) == 2
    finally:
        if s is not None:
            s.close()                   # closes the live views: the rerun stream is flushed
        time.sleep(0.5)
        os.killpg(viewer.pid, signal.SIGTERM)   # the `rerun` wrapper and the binary it starts
        viewer.wait(timeout=10)
    assert len(scenes) >= 15 and len(fx_warns) >= 5
    by_stamp = {p.header.stamp.sec * 10**9 + p.header.stamp.nanosec: p for p in poses}
    matched = vehicle_seen = 0
    for log_ns, su in scenes:
        ents = {e.id: e for e in su.entities}
        assert {'pontoons', 'water'} <= set(ents)
        assert all(e.frame_id == 'bridge_b' for e in su.entities)
        cubes = ents['pontoons'].cubes
        assert len(cubes) == m.pontoons
        assert all((c.size.x, c.size.y, c.size.z) == (m.pontoon_length, m.pontoon_width,
                                                      m.pontoon_depth) for c in cubes)
        pos = np.array([(c.pose.position.x, c.pose.position.y, c.pose.position.z)
                        for c in cubes])
        th = np.array([2 * math.atan2(c.pose.orientation.y, c.pose.orientation.w)
                       for c in cubes])
        # hull boxes join: box k's right hinge is box k+1's left hinge
        zc = 0.5 * m.pontoon_depth - m.hinge_height
        half = 0.5 * m.pontoon_length
        right = pos + _rot_y(th, half, -zc)
        left = pos - _rot_y(th, half, zc)
        np.testing.assert_allclose(right[:-1], left[1:], atol=1e-9)
        water = ents['water'].lines[0].points
        assert [p.z for p in water] == [0.0, 0.0] and water[0].x < 0 < m.bridge_length < water[1].x
        pa = by_stamp.get(log_ns)
        if pa is not None:              # the same tick's poses (centroid = box centre here)
            assert 0.5 * m.pontoon_depth == m.centroid_height
            np.testing.assert_allclose(pos, [(p.position.x, p.position.y, p.position.z)
                                             for p in pa.poses], atol=1e-9)
            matched += 1
        if 'vehicle' in ents:
            vehicle_seen += 1
            vx = ents['vehicle'].cubes[0].pose.position.x
            assert -10.0 < vx < m.bridge_length + 10.0
    assert matched >= 5 and vehicle_seen >= 1
    ros = {w.header.stamp.sec * 10**9 + w.header.stamp.nanosec: w.status[0] for w in warns}
    compared = 0
    for log_ns, fw in fx_warns:
        st = ros.get(log_ns)
        if st is None:
            continue
        compared += 1
        assert (fw['level'], fw['name'], fw['message'], fw['hardware_id']) == \
            (st.level[0], st.name, st.message, st.hardware_id)
        assert fw['values'] == {kv.key: _json_value(kv.value) for kv in st.values}
        assert isinstance(fw['values']['accumulation_m'], float)
    assert compared >= 3
    # rerun: the stream reached the viewer, boxes at the published poses
    from rerun.chunk import RrdReader
    rows = []
    for ch in RrdReader(rrd).stream():
        if ch.entity_path == '/bridge/pontoons':
            rb = ch.to_record_batch()
            if 'time' in rb.schema.names:
                t = rb.column('time').cast('int64').to_pylist()
                c = rb.column('Boxes3D:centers').to_pylist()
                rows += list(zip(t, c))
    assert len(rows) >= 10
    hits = 0
    for t, centres in rows:
        pa = by_stamp.get(t)
        if pa is not None:
            assert len(centres) == m.pontoons
            np.testing.assert_allclose(centres, [(p.position.x, p.position.y, p.position.z)
                                                 for p in pa.poses], rtol=1e-6, atol=1e-5)
            hits += 1
    assert hits >= 5


def test_managed_flag_is_taken_before_ros_args_only():
    """``twin --managed`` selects the managed node and is removed from the arguments rclpy
    sees; after ``--ros-args`` it is left to rclpy (a ROS argument, not ours)."""
    from floating_bridge_twin.ros.run_node import _pop_flag
    argv = ['twin', '--managed', '--ros-args', '-p', 'rate_hz:=50.0']
    assert _pop_flag(argv, '--managed') and argv == ['twin', '--ros-args', '-p', 'rate_hz:=50.0']
    argv = ['twin', '--ros-args', '--managed']
    assert not _pop_flag(argv, '--managed') and argv == ['twin', '--ros-args', '--managed']
    assert not _pop_flag(['twin'], '--managed')


def test_large_bridge_scene_is_one_line_through_the_nodes():
    """Above SCENE_CUBES_MAX pontoons (N = 200) the scene's pontoons are one line whose
    points are the core's node positions (chain geometry, to 1e-9 m), as thick as a
    pontoon is deep; with no vehicle and no hill those two entities are deleted."""
    from types import SimpleNamespace

    from floating_bridge_twin.core.kinematics import chain_geometry
    from floating_bridge_twin.core.model import BridgeModel
    from floating_bridge_twin.core.state import equilibrium_state
    from floating_bridge_twin.viz.foxglove_live import SCENE_CUBES_MAX, scene_update
    from floating_bridge_twin.viz.live import live_frame
    m = BridgeModel(pontoons=200)
    assert m.pontoons > SCENE_CUBES_MAX
    st = equilibrium_state(m, vehicle_x=-1e6, vehicle_speed=0.0, vehicle_mass=0.0)
    st.q[0] += 0.01                     # a pitched first pontoon: not a flat line
    kin = chain_geometry(st.q, m.pontoon_length)
    a = SimpleNamespace(accumulation_m=0.0, accumulation_x_m=math.nan, vehicle_x_m=math.nan)
    out = SimpleNamespace(q=st.q, kin=kin, vehicle_x_m=math.nan, has_vehicle=False,
                          assessment=a, markers=True)
    fx = scene_update(m, 'bridge', live_frame(m, out, 5), 0)
    su = _proto_from_fds(fx.get_schema().data, 'foxglove.SceneUpdate').FromString(fx.encode())
    ents = {e.id: e for e in su.entities}
    (line,) = ents['pontoons'].lines
    assert not ents['pontoons'].cubes and line.thickness == m.pontoon_depth
    got = np.array([(p.x, p.y, p.z) for p in line.points])
    want = np.stack([kin.node_x, np.zeros_like(kin.node_x), kin.node_z], axis=1)
    np.testing.assert_allclose(got, want, atol=1e-9)
    assert sorted(d.id for d in su.deletions) == ['hill', 'vehicle']
