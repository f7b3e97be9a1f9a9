"""The twin node with pontoon sensors (issue 14, item 4): a real TwinNode fed the bundled
sensors bag in lock-step sim time, read back from its own MCAP recording with rosbags;
and the runtime part (runtime/sensor_fusion.py) without ROS: message checks, a model the
filter refuses, the section without messages, the child process against the inline path."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from floating_bridge_twin.core.config import config_dir

ROOT = Path(__file__).resolve().parent.parent
BAG = ROOT / 'bags' / 'sensors_50t_06ms.mcap'
TRUTH = ROOT / 'bags' / 'sensors_50t_06ms_truth.csv'
#: The coefficient-model scenario the bundled sensors bag was made from (the default
#: reference_50t.yaml is bem water, whose members would step the coefficient surrogate).
CONFIG = config_dir() / 'reference_50t_coefficients.yaml'
#: Sim time (s) the node runs: the vehicle enters at 2 s; the mass estimate moves within
#: a few seconds after (docs/estimation.md).
SIM_S = 4.0
MEMBERS = 8


def _bag_layout():
    from floating_bridge_twin.analysis.estimation.sensors import SensorLayout
    from floating_bridge_twin.io.mcap_read import read_metadata
    meta = read_metadata(BAG)['floating_bridge_twin.sensor_bag']
    return SensorLayout.from_mapping(json.loads(meta['sensors'])), meta


def _lockstep(node, ex, pub, start_ns, n_ticks, period_ns):
    from floating_bridge_twin.ros.lockstep import clock_tick
    for k in range(n_ticks):
        t_ns = start_ns + k * period_ns
        assert clock_tick(node.runtime, ex, pub, t_ns, timeout_s=10.0), \
            f'no tick at sim {(t_ns - start_ns) * 1e-9:.2f} s'


def _sensor_params(layout):
    """The layout as the node's ``sensors.*`` parameters (an empty list has no ROS type:
    left out, its default is empty)."""
    return {f'sensors.{k}': v for k, v in layout.to_mapping().items() if v != []}


def _read(path, topics):
    """(log ns, message) per topic of an MCAP file, decoded by rosbags (independent of the
    twin's own reader)."""
    from rosbags.highlevel import AnyReader
    out = {t: [] for t in topics}
    with AnyReader([Path(path)]) as reader:
        conns = [c for c in reader.connections if c.topic in out]
        for c, t, raw in reader.messages(connections=conns):
            out[c.topic].append((t, reader.deserialize(raw, c.msgtype)))
    return out


def _open_loop(model, start_ns, n_ticks, period_ns):
    """The open-loop twin (runtime Twin without sensors) on the same bag and clock: node
    displacements (n_ticks, N+1) m at each tick's clock time."""
    from floating_bridge_twin.core.state import node_displacements
    from floating_bridge_twin.io.bag_input import read_vehicle_bag
    from floating_bridge_twin.runtime.params import MUTABLE, PARAMS
    from floating_bridge_twin.runtime.twin import Twin
    vin = read_vehicle_bag(BAG)
    p = {q.name: q.default for q in PARAMS if q.name in MUTABLE}
    p['vehicle_mass'] = model.vehicle_mass
    tw = Twin(model, p, sim_time=True, input_events=vin.schedule(), input_start_ns=vin.start_ns)
    rows = {}
    for k in range(n_ticks):
        t_ns = start_ns + k * period_ns
        res = tw.tick(t_ns)
        rows[t_ns] = node_displacements(model, res.outputs.q)
        tw.end_tick(res, t_ns)
    tw.close()
    return rows


def test_node_assimilates_the_sensors_bag(tmp_path):
    """A real TwinNode (lock-step sim time, the ensemble inline, 8 members) fed the bundled
    sensors bag through ``input_bag`` with the bag's layout as ``sensors.*`` parameters:
    its recording, read back with rosbags, holds bridge/node_displacement_std (N+1
    spreads > 0), the bag's IMU messages, wave warnings carrying probability_exceed_warn
    in [0, 1] and mass_estimate_kg / mass_std_kg, and node health with NIS per dof and
    the excluded sensors; the mass estimate moves from the 50 t prior towards the bag's
    65 t truth; and the published posterior mean is closer to the bag's truth CSV than
    the open-loop twin (runtime Twin without sensors, same bag and clock) over the
    crossing."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock

    from floating_bridge_twin.core.model import BridgeModel
    from floating_bridge_twin.io.bag_input import read_vehicle_bag
    from floating_bridge_twin.io.contract import TOPIC_CLOCK
    from floating_bridge_twin.ros.node import TwinNode
    from floating_bridge_twin.ros.qos import topic_qos
    from proc_helpers import ros_domain
    layout, meta = _bag_layout()
    truth_mass = json.loads(meta['truth_model'])['vehicle']['mass']
    model = BridgeModel.from_yaml(CONFIG)
    rec = tmp_path / 'twin.mcap'
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain())
    node = driver = None
    vin = read_vehicle_bag(BAG)
    period_ns = 10_000_000
    n_ticks = int(SIM_S * 100)
    try:
        over = {'config': str(CONFIG), 'use_sim_time': True, 'advice_process': False,
                'input_bag': str(BAG), 'record_path': str(rec), 'ensemble_members': MEMBERS,
                **_sensor_params(layout)}
        node = TwinNode(context=ctx, parameter_overrides=[Parameter(k, value=v)
                                                          for k, v in over.items()])
        driver = rclpy.create_node('sensor_clock', context=ctx)
        pub = driver.create_publisher(Clock, TOPIC_CLOCK, topic_qos(TOPIC_CLOCK))
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        ex.add_node(driver)
        _lockstep(node, ex, pub, vin.start_ns, n_ticks, period_ns)
        fusion = node.runtime.fusion
        assert fusion.mode == 'inline' and fusion.started and fusion.active
        ex.shutdown(timeout_sec=1.0)
    finally:
        for n in (driver, node):
            if n is not None:
                n.destroy_node()
        if ctx.ok():
            rclpy.shutdown(context=ctx)
    got = _read(rec, ['/bridge/node_displacement_std', '/bridge/node_displacements',
                      '/bridge/wave_warning', '/diagnostics', '/bridge/pontoon_imu',
                      '/vehicle/position'])
    std = got['/bridge/node_displacement_std']
    assert len(std) > 0.8 * n_ticks
    assert all(len(m.data) == model.pontoons + 1 and m.layout.dim[0].label == 'node'
               for _, m in std)
    assert np.all(np.asarray(std[-1][1].data) > 0)
    assert len(got['/bridge/pontoon_imu']) > 0.9 * 5 * 100 * SIM_S
    warn = [{kv.key: kv.value for kv in m.status[0].values}
            for _, m in got['/bridge/wave_warning']]
    used = [w for w in warn if w.get('posterior_used') == 'True']
    assert used, warn[-1]
    p = [float(w['probability_exceed_warn']) for w in used]
    assert all(0.0 <= v <= 1.0 for v in p)
    mass = float(used[-1]['mass_estimate_kg'])
    mass_std = float(used[-1]['mass_std_kg'])
    prior = model.vehicle_mass
    health = [{kv.key: kv.value for kv in s.values} for _, m in got['/diagnostics']
              for s in m.status if s.name.endswith('node health')]
    assert health and 'nis_per_dof' in health[-1] and 'sensors_excluded' in health[-1]
    assert math.isfinite(float(health[-1]['nis_per_dof']))
    # the mass: from the 50 t prior towards the 65 t truth
    assert abs(mass - truth_mass) < 0.6 * abs(prior - truth_mass), (mass, mass_std)
    # the posterior mean against the truth, and the open loop against it, at the same
    # clock times (truth t = log time - the bag's shift - the bag's t0)
    from floating_bridge_twin.io.mcap_read import read_messages
    src_pos = next(t for _topic, t, _m in read_messages(BAG, {'/vehicle/position'}))
    shift = got['/vehicle/position'][0][0] - src_pos
    tt = np.loadtxt(TRUTH, delimiter=',', skiprows=1)
    t_truth, nodes_truth = tt[:, 0], tt[:, 2:]
    disp = got['/bridge/node_displacements']
    ol = _open_loop(model, vin.start_ns + shift, n_ticks, period_ns)
    err_post, err_ol = [], []
    for t_ns, m in disp:
        t = (t_ns - shift - int(meta['t0_ns'])) * 1e-9
        if t < 2.0 or t_ns not in ol:
            continue
        truth = np.array([np.interp(t, t_truth, nodes_truth[:, j])
                          for j in range(model.pontoons + 1)])
        err_post.append(np.asarray(m.data) - truth)
        err_ol.append(ol[t_ns] - truth)
    rms_post = float(np.sqrt(np.mean(np.square(err_post))))
    rms_ol = float(np.sqrt(np.mean(np.square(err_ol))))
    print(f'RMS posterior {rms_post:.4f} m, open loop {rms_ol:.4f} m, mass {mass:.0f} '
          f'+- {mass_std:.0f} kg (truth {truth_mass:.0f}, prior {prior:.0f})')
    assert len(err_post) > 150
    assert rms_post < rms_ol


# ---------------------------------------------------------------------- runtime part
T0_NS = 10 ** 18        # the clock at the twin's first tick


@pytest.fixture(scope='module')
def small():
    """5 pontoons (the coefficient scenario), IMUs on 0 and 4, GNSS on 2, a 40 t truth
    against the 30 t prior, 0.6 s of its readings."""
    from floating_bridge_twin.analysis.estimation.sensors import SensorLayout
    from floating_bridge_twin.analysis.estimation.truth_run import run_truth
    from floating_bridge_twin.core.model import BridgeModel
    prior = BridgeModel.from_yaml(CONFIG).replace(pontoons=5, vehicle_speed=6.0,
                                                  vehicle_start_x=-1.0, vehicle_mass=30000.0)
    layout = SensorLayout(imu_pontoons=(0, 4), gnss_pontoons=(2,))
    truth = run_truth(prior.replace(vehicle_mass=40000.0), layout, seed=3, duration_s=0.6)
    return prior, layout, truth


def _settings(members=6):
    from floating_bridge_twin.analysis.estimation.estimator import EstimatorSettings
    return EstimatorSettings(members=members, seed=2, mass_prior_kg=30000.0)


def _messages(prior, truth):
    """The truth's readings as (arrival ns, topic, stamp ns, frame, values) in arrival
    order (3 ms after their stamp)."""
    from floating_bridge_twin.io.contract import TOPIC_GNSS, TOPIC_IMU
    out = []
    for rd, topic in ((truth.imu, TOPIC_IMU), (truth.gnss, TOPIC_GNSS)):
        for i, j in zip(*np.nonzero(rd.valid)):
            stamp = T0_NS + int(round(rd.stamp_s[i, j] * 1e9))
            k, v = rd.pontoons[j], rd.value[i, j]
            if topic == TOPIC_IMU:
                frame, vals = f'pontoon_{k}', (v[0], 0.0, v[1], 0.0, v[2], 0.0)
            else:
                frame, vals = 'bridge', ((k + 0.5) * prior.pontoon_length, 0.0, v[0])
            out.append((stamp + 3_000_000, topic, stamp, frame, vals))
    out.sort(key=lambda m: m[0])
    return out


def _twin(model, layout=None, settings=None):
    from floating_bridge_twin.runtime.params import MUTABLE, PARAMS
    from floating_bridge_twin.runtime.twin import Twin
    p = {q.name: q.default for q in PARAMS if q.name in MUTABLE}
    p['vehicle_mass'] = model.vehicle_mass
    tw = Twin(model, p, sim_time=True, sensors=layout, sensor_settings=settings,
              log=lambda level, text: None)
    tw.start(False)
    return tw


def _run(tw, msgs, n_ticks, model):
    """Tick the twin at 100 Hz from T0_NS with the vehicle (x = -1 + 6 t m) and the
    messages fed as they arrive; the outputs of each tick."""
    from floating_bridge_twin.io.contract import TOPIC_POSITION, TOPIC_SPEED
    outs, k = [], 0
    for i in range(n_ticks):
        now = T0_NS + i * 10_000_000
        t = i * 0.01
        tw.on_input(TOPIC_POSITION, now, -1.0 + 6.0 * t, now)
        tw.on_input(TOPIC_SPEED, now, 6.0, now)
        while k < len(msgs) and msgs[k][0] <= now:
            _, topic, stamp, frame, vals = msgs[k]
            tw.on_sensor(topic, now, stamp, frame, vals)
            k += 1
        res = tw.tick(now)
        outs.append(res)
        tw.end_tick(res, now)
    return outs


def test_fusion_refuses_bad_messages_with_the_reason_and_keeps_running(small):
    """Every kind of bad sensor message is refused (False), counted under its reason,
    named in node health's message (WARN) with what was wrong, and the next good message
    is still taken: an unknown frame, a pontoon without that sensor, a NaN component, a
    stamp before the previous one of that sensor, before the start, far in the future,
    older than the analysed slots (stale), and a message before the clock runs."""
    from floating_bridge_twin.analysis.detector import WARN
    from floating_bridge_twin.io.contract import TOPIC_GNSS, TOPIC_IMU
    from floating_bridge_twin.runtime.sensor_fusion import SensorFusion
    prior, layout, _ = small
    f = SensorFusion(prior, layout, _settings(), frame_id='bridge', warn_m=0.05,
                     lookahead_m=30.0, log=lambda *a, **k: None)
    good = (0.0, 0.0, 9.81, 0.0, 0.0, 0.0)
    assert not f.on_message(TOPIC_IMU, T0_NS, T0_NS, 'pontoon_0', good)
    assert f.rejected['no_clock'] == 1
    f.set_origin(T0_NS)
    now = T0_NS + 50_000_000
    cases = [
        (TOPIC_IMU, now, 'imu_0', good, 'unknown_frame', "'imu_0'"),
        (TOPIC_IMU, now, 'pontoon_2', good, 'not_configured', 'pontoon 2'),
        (TOPIC_IMU, now, 'pontoon_0', (0.0, 0.0, math.nan, 0.0, 0.0, 0.0), 'non_finite',
         'linear_acceleration.z = nan m/s^2'),
        (TOPIC_GNSS, now, 'map', (5.0, 0.0, 0.1), 'unknown_frame', "'map'"),
        (TOPIC_GNSS, now, 'bridge', (1.0, 0.0, 0.1), 'not_configured', 'pontoon 0'),
        (TOPIC_IMU, T0_NS - 100_000_000, 'pontoon_4', good, 'before_start', '-0.100 s'),
        (TOPIC_IMU, now + 2_000_000_000, 'pontoon_4', good, 'future', '2.000 s ahead'),
    ]
    for n, (topic, stamp, frame, vals, reason, text) in enumerate(cases, 1):
        assert not f.on_message(topic, now, stamp, frame, vals), reason
        assert f.rejected[reason] >= 1 and f.last_rejection.reason == reason
        assert text in f.last_rejection.detail, (reason, f.last_rejection.detail)
        assert sum(f.rejected.values()) == n + 1
    assert f.on_message(TOPIC_IMU, now, now, 'pontoon_0', good)
    assert not f.on_message(TOPIC_IMU, now, now - 10_000_000, 'pontoon_0', good)
    assert f.last_rejection.reason == 'out_of_order'
    f.tick(T0_NS + 500_000_000, -1.0e6, 0.0)         # analysed up to 0.48 s
    assert not f.on_message(TOPIC_IMU, now, T0_NS + 100_000_000, 'pontoon_4', good)
    assert f.last_rejection.reason == 'stale' and 'analysed already' in f.last_rejection.detail
    assert f.on_message(TOPIC_IMU, now, T0_NS + 490_000_000, 'pontoon_4', good)
    level, msgs, kv = f.health(T0_NS + 500_000_000)
    assert level == WARN and any('(stale)' in m for m in msgs)
    kv = dict(kv)
    assert kv['sensor_rejected_stale'] == '1' and kv['sensor_fusion'] == 'running (inline)'
    assert kv['sensor_forecast_water'].startswith('forecast water: coefficients')
    assert kv['imu_received'] == str(sum(1 for c in cases if c[0] == TOPIC_IMU) + 5)


def test_refused_model_one_error_then_open_loop(small):
    """A model the filter refuses (here solver.engine: reference; hydro.model: bem takes
    the same path, the ensemble kernel's InputError: its 15-pontoon radiation realisation
    costs 7-20 s to load, too much for a test) is found at start but reported only when
    sensor messages come: one ERROR status naming why, once. A twin whose sensors are on
    pontoons the bridge lacks runs, with messages, tick for tick the same chain as the
    twin without sensors (open loop, no spread published), and its first tick with
    messages carries the one notice."""
    from floating_bridge_twin.analysis.detector import ERROR
    from floating_bridge_twin.analysis.estimation.sensors import SensorLayout
    from floating_bridge_twin.io.contract import TOPIC_IMU
    from floating_bridge_twin.runtime.sensor_fusion import SensorFusion
    prior, layout, truth = small
    f = SensorFusion(prior.replace(engine='reference'), layout, _settings(), frame_id='bridge',
                     warn_m=0.05, lookahead_m=30.0, log=lambda *a, **k: None)
    assert not f.active and "solver.engine 'reference' is not supported" in f.error
    assert f.take_notice() is None                    # no sensor message yet
    f.set_origin(T0_NS)
    good = (0.0, 0.0, 9.81, 0.0, 0.0, 0.0)
    assert not f.on_message(TOPIC_IMU, T0_NS, T0_NS, 'pontoon_0', good)
    note = f.take_notice()
    assert note.level == ERROR and 'reference' in note.message and 'open loop' in note.message
    assert not f.on_message(TOPIC_IMU, T0_NS, T0_NS + 10_000_000, 'pontoon_0', good)
    assert f.take_notice() is None                    # once
    msgs = _messages(prior, truth)
    plain = _run(_twin(prior), msgs, 30, prior)
    off = _twin(prior, SensorLayout(imu_pontoons=(0, 9)), _settings())
    refused = _run(off, msgs, 30, prior)
    assert not off.fusion.active and 'do not exist' in off.fusion.error
    notices = [n for r in refused for n in r.notices]
    assert len(notices) == 1 and notices[0].level == ERROR
    for a, b in zip(plain, refused):
        assert np.array_equal(a.outputs.q, b.outputs.q) and b.outputs.std_m is None


def test_twin_publishes_the_posterior_and_without_messages_runs_as_before(small):
    """With the section but no sensor message the twin's chain is tick for tick the one
    without sensors (bit for bit: nothing runs). Fed the truth's readings, each tick
    publishes the snapshot's mean coordinates (their node displacements are the
    posterior mean, 1e-9 m) and its spread, the wave warning carries the mass estimate
    and probability_exceed_warn, and the posterior lags the clock by the latency window
    (20 ms) plus under one sample period; the mass moves from the 30 t prior."""
    from floating_bridge_twin.core.state import node_displacements
    from floating_bridge_twin.runtime.sensor_fusion import LATENCY_S
    prior, layout, truth = small
    plain = _run(_twin(prior), [], 40, prior)
    idle = _run(_twin(prior, layout, _settings()), [], 40, prior)
    for a, b in zip(plain, idle):
        assert np.array_equal(a.outputs.q, b.outputs.q) and b.outputs.std_m is None
    tw = _twin(prior, layout, _settings())
    outs = _run(tw, _messages(prior, truth), 51, prior)     # a warning due at the last
    snap = tw.fusion.snapshot
    last = outs[-1].outputs
    np.testing.assert_array_equal(last.q, snap.q_mean)
    np.testing.assert_allclose(node_displacements(prior, last.q), snap.mean_m, atol=1e-9)
    np.testing.assert_array_equal(last.std_m, snap.std_m)
    assert np.all(snap.std_m > 0)
    lag = tw.fusion.lag_s(outs[-1].now_ns)
    assert LATENCY_S - 1e-9 <= lag < LATENCY_S + 0.01 + 1e-9
    w = last.warning
    assert w.extra['mass_estimate_kg'] == snap.mass_kg != 30000.0
    assert 0.0 <= w.extra['probability_exceed_warn'] <= 1.0 and w.extra['posterior_used']


def test_child_process_gives_the_inline_posterior(small):
    """The AssimilationWorker (a spawned child running the same SensorAssimilator) fed
    the same batches as the inline path gives the same posterior, bit for bit (mean,
    spread, mass, probability, NIS): running the ensemble in its own process changes
    when the posterior arrives, never what it is."""
    from floating_bridge_twin.runtime.assimilation import SensorAssimilator
    from floating_bridge_twin.runtime.assimilation_worker import (AssimilationWorker, Batch,
                                                                  VehicleHistory, apply_batch)
    prior, layout, truth = small
    kw = dict(vehicle_x_m=-1.0e6, vehicle_speed_m_s=0.0, latency_s=0.02, warn_m=0.002,
              lookahead_m=30.0)
    sa, hist = SensorAssimilator(prior, layout, _settings(), **kw), VehicleHistory()
    msgs = _messages(prior, truth)
    batches, k = [], 0
    for i in range(1, 31):                     # 0.3 s in 15 requests of 20 ms
        now = T0_NS + i * 20_000_000
        part = []
        while k < len(msgs) and msgs[k][0] <= now:
            _, topic, stamp, _frame, v = msgs[k]
            t = (stamp - T0_NS) * 1e-9
            part.append(('imu', t, int(_frame[8:]), v[0], v[2], v[4]) if topic.endswith('imu')
                        else ('gnss', t, v[0], v[2]))
            k += 1
        t = i * 0.02
        batches.append(Batch(part, [(t, -1.0 + 6.0 * t, 6.0)], t, 0.002, 30.0, -1.0 + 6.0 * t))
    inline = [apply_batch(sa, hist, b)[0] for b in batches]
    with AssimilationWorker(prior, layout, _settings(), **kw) as w:
        child = []
        for b in batches:
            assert w.submit('batch', b)
            out = w.poll(timeout_s=60.0)
            assert out[0] == 'ok', out
            child.append(out[1])
    for a, b in zip(inline, child):
        assert (a is None) == (b is None)
        if a is not None:
            assert a.t == b.t and a.mass_kg == b.mass_kg and a.nis_ratio == b.nis_ratio
            assert a.probability_exceed_warn == b.probability_exceed_warn
            np.testing.assert_array_equal(a.mean_m, b.mean_m)
            np.testing.assert_array_equal(a.std_m, b.std_m)
    assert inline[-1].analyses > 0
