"""Sensor bags from a ground truth: the truth run, the sensor errors, the bag and its CSV.

The truth run (analysis/estimation/truth_run.py) is checked against ``simulate()`` (the
same history), its clean readings against the history itself (finite differences of the
node heights: pitch rate, vertical specific force of the centroid, deck height; an
independent path from the observation operator's closed form), and its errors against
their configured statistics. The bag written by ``make-sensor-bag`` is decoded by
mcap_ros2 and rosbags (two readers independent of the writer's rosbags serialiser
and of each other) and read by the project's io/bag_input.py; its readings are checked
against the truth CSV it writes. Small seeded cases: 4-5 pontoons, 1.5-3 s, on the
coefficient water (``reference_50t_coefficients.yaml``: the bag feeds the ensemble
estimator, whose kernel takes the coefficient model only; the default is bem).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from floating_bridge_twin.analysis.estimation.sensors import SensorLayout
from floating_bridge_twin.analysis.estimation.truth_run import (TRUTH_KEYS, parse_truth,
                                                                run_truth, truth_model)
from floating_bridge_twin.analysis.simulate import simulate
from floating_bridge_twin.core.errors import ConfigError, InputError
from floating_bridge_twin.core.homogeneous import GRAVITY as G
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.core.state import equilibrium_node_height

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'msg_config' / 'reference_50t_coefficients.yaml'


def _heights_theta(model, disp):
    """Node heights (K, N+1) m and pontoon pitches (K, N) rad from node displacements."""
    z = disp + equilibrium_node_height(model)
    return z, np.arcsin((z[:, :-1] - z[:, 1:]) / model.pontoon_length)


def _check_clean_against_history(model, t_hist, disp, t_imu, imu, pontoons, atol_a,
                                 atol_g=1e-6):
    """Pitch rate = backward difference of theta (exact for the scheme q_n = q_n-1 +
    dt dq_n, theta linear in q); world vertical specific force minus g = the second
    difference of the centroid height centred one step back (= (dq_n - dq_n-1)/dt on
    linear functions of q; on the nonlinear ones off by O(l |omega| |alpha| dt): ~1e-5
    m/s^2 in smooth motion, up to 2.5e-3 m/s^2 just before a hinge reaches its stop, and
    ~3e-4 of a stop impulse's ~300 m/s^2 step: atol_a + 1e-3 |a_z|)."""
    dt = model.dt
    z, th = _heights_theta(model, disp)
    n = np.rint(t_imu / dt).astype(int)
    assert np.allclose(t_hist[n], t_imu, atol=1e-9)
    k = np.asarray(pontoons)
    gyro = (th[n][:, k] - th[n - 1][:, k]) / dt
    np.testing.assert_allclose(imu[:, :, 2], gyro, rtol=0, atol=atol_g)
    px, pz = 0.5 * model.pontoon_length, model.centroid_height - model.hinge_height
    zc = z[:, :-1] - np.sin(th) * px + np.cos(th) * pz                  # (K, N)
    az = (zc[n][:, k] - 2 * zc[n - 1][:, k] + zc[n - 2][:, k]) / dt ** 2
    c, s = np.cos(th[n][:, k]), np.sin(th[n][:, k])
    fz_world = -s * imu[:, :, 0] + c * imu[:, :, 1]
    err = np.abs(fz_world - G - az)
    bad = err >= atol_a + 1e-3 * np.abs(az)
    assert not bad.any(), (t_imu[bad.any(axis=1)], err[bad], az[bad])
    return np.abs(az).max()


@pytest.fixture(scope='module')
def truth():
    model = truth_model(BridgeModel.from_yaml(CONFIG),
                        'bridge.pontoons=5,vehicle.speed=6.0,vehicle.start_x=-3.0,'
                        'bridge.hinge_play=0.047,vehicle.mass=65000')
    layout = SensorLayout((0, 2, 4), gnss_pontoons=(1, 3), rate_hz=100.0, gnss_rate_hz=20.0,
                          accel_noise_m_s2=0.05, gyro_noise_rad_s=0.01, gnss_noise_m=0.03,
                          accel_bias_m_s2=0.1, gyro_bias_rad_s=0.02, gnss_bias_m=0.05,
                          dropout_probability=0.2, timestamp_jitter_s=0.0005)
    return run_truth(model, layout, seed=11, duration_s=3.0)


def test_truth_history_is_simulate_and_clean_readings_match_it(truth):
    """The truth history equals simulate()'s bit for bit (same model, start and duration:
    run_truth is simulate's loop with the sampler as observer, this the compiled loop); the
    clean IMU readings match finite differences of that history (pitch rate to 1e-6
    rad/s, vertical specific force to 5e-3 m/s^2 + 1e-3 of the centroid's vertical
    acceleration, which reaches > 0.2 m/s^2); clean GNSS heights are the mid-chord heights (deck on the hinge line)."""
    model, res = truth.model, truth.result
    ref = simulate(model, duration_s=3.0)
    np.testing.assert_array_equal(res.disp, ref.disp)
    np.testing.assert_array_equal(res.t, ref.t)
    np.testing.assert_array_equal(res.vehicle_x, ref.vehicle_x)
    amax = _check_clean_against_history(model, res.t, res.disp, truth.imu.t_s, truth.imu.clean,
                                        truth.imu.pontoons, atol_a=5e-3)
    assert amax > 0.2                   # the crossing moves the bridge: not a trivial case
    assert model.deck_z_in_pontoon == 0.0
    z, _ = _heights_theta(model, res.disp)
    n = np.rint(truth.gnss.t_s / model.dt).astype(int)
    k = np.asarray(truth.gnss.pontoons)
    np.testing.assert_allclose(truth.gnss.clean[:, :, 0], 0.5 * (z[n][:, k] + z[n][:, k + 1]),
                               rtol=0, atol=1e-12)


def test_sensor_errors_have_the_configured_statistics(truth):
    """Residual noise (reading - clean - drawn bias) has the configured std (within 10 %,
    ~900 samples per component), each sensor's mean error is its drawn bias (within 4
    standard errors), dropouts occur with p = 0.2 (within 4 binomial sd), stamps are off
    by N(0, 0.5 ms) clipped to +-2 ms and increase per sensor."""
    lay = truth.layout
    for r, sds in ((truth.imu, (lay.accel_noise_m_s2, lay.accel_noise_m_s2,
                                lay.gyro_noise_rad_s)), (truth.gnss, (lay.gnss_noise_m,))):
        err = r.value - r.clean
        for c, sd in enumerate(sds):
            res = err[:, :, c] - r.bias[:, c]
            assert np.std(res) == pytest.approx(sd, rel=0.10)
            se = sd / np.sqrt(err.shape[0])
            np.testing.assert_allclose(err[:, :, c].mean(axis=0), r.bias[:, c], atol=4 * se)
        assert np.all(r.bias != 0.0)
        p = lay.dropout_probability
        n = r.valid.size
        assert abs((~r.valid).mean() - p) < 4 * np.sqrt(p * (1 - p) / n)
        d = r.stamp_s - r.t_s[:, None]
        assert np.abs(d).max() <= 4 * lay.timestamp_jitter_s + 1e-15
        assert np.all(np.diff(r.stamp_s, axis=0) > 0)
    d = (truth.imu.stamp_s - truth.imu.t_s[:, None]).ravel()
    assert np.std(d) == pytest.approx(lay.timestamp_jitter_s, rel=0.10)


#: A valid changed value for every YAML key of the scenario (the flow mapping has a comma).
TRUTH_VALUES = {
    'bridge.pontoons': '7', 'bridge.pontoon_length': '7.0', 'bridge.pontoon_width': '8.0',
    'bridge.pontoon_depth': '1.3', 'bridge.pontoon_mass': '5000.0',
    'bridge.pontoon_pitch_inertia': '21000.0', 'bridge.centroid_height': '0.5',
    'bridge.hinge_height': '1.1', 'bridge.hinge_play': '0.047', 'bridge.left_end': 'pinned',
    'bridge.right_end': '{stiffness: 2.0e+6, damping: 3.0e+4}', 'water.density': '1000.0',
    'water.buoyancy': 'linear', 'hydro.added_mass_coefficient': '1.5',
    'hydro.added_pitch_inertia_coefficient': '0.3', 'hydro.heave_damping_ratio': '0.17',
    'hydro.pitch_damping_ratio': '0.5', 'hydro.damping_model': 'per_unit_mass',
    'hydro.model': 'coefficients', 'hydro.database': '/nowhere/db.npz',
    'hydro.coupling_range': '3', 'vehicle.mass': '65000', 'vehicle.model': 'moving_force',
    'vehicle.footprint': '3.0', 'vehicle.speed': '6.0', 'vehicle.start_x': '-5.0',
    'solver.dt': '0.002', 'solver.engine': 'reference',
}


def test_every_scenario_key_is_a_truth_key_and_bad_ones_are_named():
    """Every section.key of the scenario YAML works in --truth (one text with all of them,
    a flow mapping with a comma among them) and lands in the model; an unknown key is an
    error listing the known ones; an invalid value is the model's error naming the key."""
    assert set(TRUTH_VALUES) == set(TRUTH_KEYS)
    text = ','.join(f'{k}={v}' for k, v in TRUTH_VALUES.items())
    assert parse_truth(text)['bridge.right_end'] == {'stiffness': 2.0e6, 'damping': 3.0e4}
    m = truth_model(BridgeModel.from_yaml(CONFIG), text)
    got = {f'{sec}.{key}': val for sec, body in m.to_dict().items() for key, val in body.items()}
    got.update({'hydro.database': m.hydro_database, 'hydro.coupling_range': m.coupling_range,
                'hydro.model': m.hydro_model})
    import yaml
    for key, value in TRUTH_VALUES.items():
        assert got[key] == yaml.safe_load(value), key
    with pytest.raises(InputError, match=r"unknown key 'bridge.hinge_pla'; known: bridge.pontoons"):
        parse_truth('bridge.hinge_pla=0.05')
    with pytest.raises(ConfigError, match=r'bridge.hinge_play must be >= 0 rad, got -1 rad'):
        truth_model(BridgeModel.from_yaml(CONFIG), 'bridge.hinge_play=-1')
    with pytest.raises(InputError, match='is not KEY=VALUE'):
        parse_truth('vehicle.mass')


def test_make_sensor_bag_reads_back_with_three_readers(tmp_path, capsys):
    """``make-sensor-bag`` writes a bag that mcap_ros2 and rosbags decode alike (same topics,
    types and counts) and io/bag_input reads (vehicle topics, mass with --with-mass):
    IMU frames pontoon_<k>, orientation_covariance[0] = -1, covariances the noise
    variances, zero planar components; readings match the truth CSV's finite
    differences and mid-chord heights (noise 1e-5); vehicle position and speed follow the
    truth (x0 + v t); the metadata record holds the truth model; a second run without
    --force is refused."""
    from mcap_ros2.reader import read_ros2_messages
    from rosbags.highlevel import AnyReader

    from floating_bridge_twin.cli.main import main
    from floating_bridge_twin.io.bag_input import read_vehicle_bag
    from floating_bridge_twin.io.sensor_bag import META_SENSOR_BAG, SENSOR_BAG_T0_NS
    bag = tmp_path / 'run.mcap'
    args = ['make-sensor-bag', str(CONFIG), '--out', str(bag), '--truth',
            'bridge.pontoons=4,vehicle.speed=8,vehicle.start_x=-4,bridge.hinge_play=0.047,'
            'vehicle.mass=65000', '--sensors', '0,3', '--gnss', '1', '--noise',
            'accel=1e-5,gyro=1e-5,gnss=1e-5', '--jitter', '0', '--duration', '1.5',
            '--with-mass', '--seed', '5']
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out)
    csv = tmp_path / 'run_truth.csv'
    assert summary['truth_csv'] == str(csv) and csv.is_file()
    by = {}
    for m in read_ros2_messages(str(bag)):
        by.setdefault(m.channel.topic, []).append((m.log_time_ns, m.ros_msg, m.schema.name))
    assert {t: len(v) for t, v in by.items()} == {'/' + t: c for t, c in summary['counts'].items()}
    assert by['/bridge/pontoon_imu'][0][2] == 'sensor_msgs/msg/Imu'
    with AnyReader([bag]) as r:
        assert {c.topic: c.msgcount for c in r.connections} == {t: len(v) for t, v in by.items()}
        assert {c.topic: c.msgtype for c in r.connections}['/bridge/pontoon_gnss'] == \
            'geometry_msgs/msg/PointStamped'
    assert len(by['/bridge/pontoon_imu']) == 2 * 150 and len(by['/bridge/pontoon_gnss']) == 15
    model = truth_model(BridgeModel.from_yaml(CONFIG), 'bridge.pontoons=4,vehicle.speed=8,'
                        'vehicle.start_x=-4,bridge.hinge_play=0.047,vehicle.mass=65000')
    data = np.loadtxt(csv, delimiter=',', skiprows=1)
    t_hist, x_hist, disp = data[:, 0], data[:, 1], data[:, 2:]
    imu = {0: [], 3: []}
    for log, msg, _ in by['/bridge/pontoon_imu']:
        k = int(msg.header.frame_id.removeprefix('pontoon_'))
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        assert 1_000_000 - 1 <= log - stamp <= 5_000_000 + 1       # latency 1-5 ms
        assert msg.orientation_covariance[0] == -1.0
        np.testing.assert_allclose(msg.linear_acceleration_covariance,
                                   np.diag([1e-10] * 3).ravel(), rtol=1e-12)
        assert (msg.linear_acceleration.y, msg.angular_velocity.x, msg.angular_velocity.z) == \
            (0.0, 0.0, 0.0)
        imu[k].append(((stamp - SENSOR_BAG_T0_NS) * 1e-9, msg.linear_acceleration.x,
                       msg.linear_acceleration.z, msg.angular_velocity.y))
    a = np.array([imu[0], imu[3]]).transpose(1, 0, 2)                  # (K, 2, 4)
    _check_clean_against_history(model, t_hist, disp, a[:, 0, 0], a[:, :, 1:], (0, 3),
                                 atol_a=5e-3, atol_g=6e-5)       # 6 sd of the 1e-5 noise
    z, _ = _heights_theta(model, disp)
    for _, msg, _ in by['/bridge/pontoon_gnss']:
        t = (msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec - SENSOR_BAG_T0_NS) * 1e-9
        n = int(round(t / model.dt))
        assert msg.header.frame_id == 'bridge' and msg.point.x == 1.5 * model.pontoon_length
        assert msg.point.z == pytest.approx(0.5 * (z[n, 1] + z[n, 2]), abs=1e-4)
    vi = read_vehicle_bag(bag)
    assert set(vi.topics) == {'vehicle/speed', 'vehicle/position', 'vehicle/mass'}
    assert set(vi.mass.value) == {65000.0}
    tx = (vi.position.t_ns - SENSOR_BAG_T0_NS) * 1e-9
    assert np.abs(vi.position.x - (-4.0 + 8.0 * tx)).max() < 0.25       # 5 sd of 0.05 m
    np.testing.assert_allclose(x_hist, -4.0 + 8.0 * t_hist, atol=1e-9)
    assert abs(vi.speed.value.mean() - 8.0) < 0.01
    rec = {k: json.loads(v) for k, v in vi.metadata[META_SENSOR_BAG].items()}
    assert rec['truth_model']['vehicle']['mass'] == 65000.0
    assert rec['truth_model']['bridge']['hinge_play'] == 0.047 and rec['seed'] == 5
    assert main(args) == 2
    assert 'exists; add --force to replace it' in capsys.readouterr().err


@pytest.mark.parametrize('name, config', [
    ('sensors_50t_06ms', 'reference_50t_coefficients.yaml'),
    ('sensors_50t_06ms_bem', 'reference_50t.yaml')])
def test_bundled_sensor_bag_names_its_scenario_and_truth(name, config):
    """Each bundled sensor bag (scripts/make_sensor_bags.py) is for the twin of one scenario:
    its metadata names that config, its config_model has that config's water model
    (coefficients / bem, read from the YAML independently) with the database relative to the
    config folder (no machine path), and its truth_model is the config with hinge play x 1.5
    and 65 t at 6 m/s from -12 m. Its truth CSV has the columns of ``simulate --csv`` (t,
    vehicle_x, node_0..node_15) at 100 rows/s from t = 0 and the vehicle where the truth
    puts it (x = -12 + 6 t m, to the CSV's 1e-6 m)."""
    import yaml

    from floating_bridge_twin.io.mcap_read import read_metadata
    bag = ROOT / 'bags' / f'{name}.mcap'
    meta = {k: json.loads(v) for k, v in
            read_metadata(bag)['floating_bridge_twin.sensor_bag'].items()}
    assert meta['config'] == config
    raw = yaml.safe_load((ROOT / 'msg_config' / config).read_text(encoding='utf-8'))
    water = raw['hydro'].get('model', 'coefficients')
    for key in ('config_model', 'truth_model'):
        hydro = meta[key]['hydro']
        assert hydro.get('model', 'coefficients') == water, (key, hydro)
        assert hydro.get('database') == raw['hydro'].get('database'), (key, hydro)
    play = raw['bridge']['hinge_play']
    assert meta['config_model']['bridge']['hinge_play'] == play
    assert meta['truth_model']['bridge']['hinge_play'] == pytest.approx(1.5 * play, rel=1e-12)
    assert meta['truth_model']['vehicle'] == {**meta['config_model']['vehicle'],
                                              'mass': 65000.0, 'speed': 6.0, 'start_x': -12.0}
    assert meta['sensors']['imu_pontoons'] == [0, 4, 7, 10, 14]
    csv = ROOT / 'bags' / meta['truth_csv']
    assert csv.name == f'{name}_truth.csv'
    header = csv.read_text(encoding='utf-8').splitlines()[0].split(',')
    assert header == ['t', 'vehicle_x'] + [f'node_{j}' for j in range(16)]
    data = np.loadtxt(csv, delimiter=',', skiprows=1)
    np.testing.assert_allclose(data[:, 0], np.arange(len(data)) * 0.01, atol=2e-6)
    assert data[-1, 0] == pytest.approx(meta['duration_s'], abs=0.01)
    np.testing.assert_allclose(data[:, 1], -12.0 + 6.0 * data[:, 0], atol=1e-5)
