"""The pontoon sensor model (analysis/estimation/sensors.py) against independent computations.

- IMU readings against finite differences of the placements ``M_0k(q(t))`` of
  core.kinematics along a smooth trajectory q(t) (specific force from the second
  difference of the centroid's world position, pitch rate from the rotation between
  R_0k(t - h) and R_0k(t + h)), and against Legnani's acceleration matrix
  ``H_0k = Ht_0k + sum_j L_j ddq_j`` applied to the centroid's world position;
- the static case: at rest a tilted accelerometer reads g along its up axis;
- GNSS heights against kinematics.point_world;
- the ensemble form against the single-state form, member by member;
- the layout's validation (errors name key, value and unit) and the parameters file.

Five-point central differences with h = 1e-3 s on positions ~50 m: truncation
~h^4 |x^(6)| / 90 < 1e-9 m/s^2 for the rates used here, round-off ~64 eps |x| / (12 h^2)
~1e-7 m/s^2; the tolerance is 1e-6 m/s^2 (readings are ~10 m/s^2; the three-point
stencil's h^2 truncation alone is ~2e-5 m/s^2 at the chain's far end). The pitch rate
comes from the rotation between t - h and t + h (error ~h^2 |theta'''| / 6 < 1e-6 rad/s).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from floating_bridge_twin.analysis.estimation.sensors import (
    ObservationOperator, SensorLayout, gnss_point, imu_point, load_sensor_layout, observe,
    observe_state)
from floating_bridge_twin.core import homogeneous as hm
from floating_bridge_twin.core.errors import ConfigError, InputError
from floating_bridge_twin.core.kinematics import kinematics, point_world
from floating_bridge_twin.core.model import BridgeModel

ROOT = Path(__file__).resolve().parents[1]
G = hm.GRAVITY


def _model(N=6):
    return BridgeModel(pontoons=N, hinge_height=1.0, centroid_height=0.55)


def _trajectory(seed, n):
    """q(t) = q0 + v t + a t^2/2 + A sin(w t + phi) and its two derivatives, (n,) each."""
    rng = np.random.default_rng(seed)
    q0 = rng.uniform(-0.2, 0.2, n)
    v = rng.uniform(-0.5, 0.5, n)
    a = rng.uniform(-1.0, 1.0, n)
    A = rng.uniform(0.0, 0.1, n)
    w = rng.uniform(0.5, 3.0, n)
    ph = rng.uniform(0, 2 * np.pi, n)

    def q(t):
        return q0 + v * t + 0.5 * a * t * t + A * np.sin(w * t + ph)

    def dq(t):
        return v + a * t + A * w * np.cos(w * t + ph)

    def ddq(t):
        return a - A * w * w * np.sin(w * t + ph)
    return q, dq, ddq


@pytest.mark.parametrize('seed', range(4))
def test_imu_against_finite_differences_of_the_placements(seed):
    """Specific force and pitch rate of every pontoon's IMU equal the finite differences of
    M_0k(q(t)) P_c (core.kinematics, the homogeneous placement), rotated into the pontoon
    frame, with +g added for gravity, to 1e-6 m/s^2 and 1e-6 rad/s."""
    model = _model()
    N, l = model.pontoons, model.pontoon_length
    layout = SensorLayout(imu_pontoons=tuple(range(N)))
    q, dq, ddq = _trajectory(seed, model.n_coordinates)
    t, h = 0.37, 1e-3
    y = observe_state(layout, model, q(t), dq(t), ddq(t)).y.reshape(N, 3)
    P = np.append(imu_point(model), 1.0)
    Mmm, Mm, M0, Mp, Mpp = (kinematics(q(t + d), dq(t + d), l).M_0k
                            for d in (-2 * h, -h, 0.0, h, 2 * h))
    a_world = (-(Mpp @ P) + 16 * (Mp @ P) - 30 * (M0 @ P) + 16 * (Mm @ P)
               - (Mmm @ P))[:, :3] / (12 * h ** 2)
    f_world = a_world + np.array([0.0, 0.0, G])
    f_body = np.einsum('kji,kj->ki', M0[:, :3, :3], f_world)     # R^T f
    assert np.abs(f_body[:, 1]).max() < 1e-9                     # planar: y is zero
    np.testing.assert_allclose(y[:, 0], f_body[:, 0], rtol=0, atol=1e-6)
    np.testing.assert_allclose(y[:, 1], f_body[:, 2], rtol=0, atol=1e-6)
    R_rel = Mp[:, :3, :3] @ np.swapaxes(Mm[:, :3, :3], 1, 2)
    omega_fd = np.arctan2(R_rel[:, 0, 2], R_rel[:, 0, 0]) / (2 * h)
    np.testing.assert_allclose(y[:, 2], omega_fd, rtol=0, atol=1e-6)
    assert np.abs(y).max() > 1.0        # a real motion, not a near-zero case


@pytest.mark.parametrize('seed', range(3))
def test_imu_against_the_homogeneous_acceleration_matrix(seed):
    """a_P = H_0k P with H_0k = Ht_0k + sum_{j moving k} L_j ddq_j (Legnani, core.kinematics'
    Ht and L) gives the same specific force as the closed planar form, to 1e-10 m/s^2."""
    model = _model(5)
    N, l = model.pontoons, model.pontoon_length
    q, dq, ddq = _trajectory(100 + seed, model.n_coordinates)
    t = 0.8
    kin = kinematics(q(t), dq(t), l)
    P = np.append(imu_point(model), 1.0)
    H = kin.Ht_0k.copy()
    for k in range(N):
        for j in range(k + 2):                 # coordinates 0..k+1 move pontoon k
            H[k] += kin.L[j] * ddq(t)[j]
    P_world = kin.M_0k @ P                     # H acts on the world point: a = H M P
    f = np.einsum('kij,kj->ki', H, P_world)[:, :3] + np.array([0.0, 0.0, G])
    f_body = np.einsum('kji,kj->ki', kin.M_0k[:, :3, :3], f)
    y = observe_state(SensorLayout(tuple(range(N))), model, q(t), dq(t), ddq(t)).y.reshape(N, 3)
    np.testing.assert_allclose(y[:, 0], f_body[:, 0], rtol=0, atol=1e-10)
    np.testing.assert_allclose(y[:, 1], f_body[:, 2], rtol=0, atol=1e-10)
    np.testing.assert_allclose(y[:, 2], kin.omega, rtol=0, atol=1e-12)


def test_static_reading_is_g_along_the_tilted_up_axis():
    """At rest (dq = ddq = 0) a pontoon pitched by theta_k reads (-g sin, g cos) m/s^2:
    magnitude 9.81 m/s^2 on the pontoon's up axis tilted by theta_k; gyro 0; level: (0, g)."""
    model = _model()
    N = model.pontoons
    rng = np.random.default_rng(7)
    q = rng.uniform(-0.3, 0.3, model.n_coordinates)
    z = np.zeros_like(q)
    y = observe_state(SensorLayout(tuple(range(N))), model, q, z, z).y.reshape(N, 3)
    theta = np.cumsum(q[1:])
    np.testing.assert_allclose(y[:, 0], -G * np.sin(theta), atol=1e-12)
    np.testing.assert_allclose(y[:, 1], G * np.cos(theta), atol=1e-12)
    np.testing.assert_allclose(np.hypot(y[:, 0], y[:, 1]), G, atol=1e-12)
    assert np.all(y[:, 2] == 0.0)
    level = observe_state(SensorLayout((0, 3)), model, np.r_[0.9, np.zeros(N)], z, z).y
    np.testing.assert_array_equal(level, [0.0, G, 0.0, 0.0, G, 0.0])


def test_gnss_height_and_ensemble_rows():
    """GNSS rows are the deck point's world z (kinematics.point_world); the (M, n) form
    equals the single-state form member by member; rows are named and unit-tagged, and
    rows_of finds a sensor's rows."""
    model = _model()
    layout = SensorLayout((1, 4), gnss_pontoons=(0, 5))
    op = ObservationOperator(layout, model)
    rng = np.random.default_rng(3)
    M, n = 7, model.n_coordinates
    q, dq, ddq = (rng.uniform(-0.2, 0.2, (M, n)) for _ in range(3))
    y, rows = observe(layout, model, q, dq, ddq)
    assert y.shape == (M, 3 * 2 + 2) and len(rows) == 8
    assert [r.name for r in rows[:3]] == ['pontoon_1/linear_acceleration.x',
                                          'pontoon_1/linear_acceleration.z',
                                          'pontoon_1/angular_velocity.y']
    assert [r.unit for r in rows] == ['m/s^2', 'm/s^2', 'rad/s'] * 2 + ['m', 'm']
    for m in range(M):
        np.testing.assert_array_equal(y[m], op.one(q[m], dq[m], ddq[m]))
        kin = kinematics(q[m], dq[m], model.pontoon_length)
        gp = gnss_point(model)
        _, z = point_world(kin, np.array([0, 5]), gp[0], gp[2])
        np.testing.assert_allclose(y[m, layout.gnss_slice], z, atol=1e-12)
    np.testing.assert_array_equal(op.noise_std, [0.02, 0.02, 0.002] * 2 + [0.02, 0.02])
    np.testing.assert_array_equal(layout.rows_of(4), [3, 4, 5])
    np.testing.assert_array_equal(layout.rows_of(5, 'gnss'), [7])
    with pytest.raises(InputError, match='no imu sensor on pontoon 2; imu pontoons: \\[1, 4\\]'):
        layout.rows_of(2)


def test_layout_validation_names_key_value_unit():
    """Bad layouts are ConfigErrors naming the key, the value and the unit; a sensor off
    the bridge and a wrongly shaped state are refused."""
    with pytest.raises(ConfigError, match=r'sensors.rate_hz must be in \(0, 10000\] Hz, got -1'):
        SensorLayout((0,), rate_hz=-1)
    with pytest.raises(ConfigError, match=r'sensors.accel_noise_m_s2 .*m/s\^2.*got .nan'):
        SensorLayout((0,), accel_noise_m_s2='nan')
    with pytest.raises(ConfigError, match='lists a pontoon twice'):
        SensorLayout((0, 0))
    with pytest.raises(ConfigError, match='unknown key.*sensors.rate; known'):
        SensorLayout.from_mapping({'imu_pontoons': [0], 'rate': 5})
    with pytest.raises(ConfigError, match=r'sensors.imu_pontoons: pontoon\(s\) \[6\] do not'):
        ObservationOperator(SensorLayout((0, 6)), _model(6))
    with pytest.raises(ConfigError, match='dropout_probability must be in'):
        SensorLayout((0,), dropout_probability=1.0)
    op = ObservationOperator(SensorLayout((0,)), _model(3))
    with pytest.raises(InputError, match=r'q must have shape \(M, 4\)'):
        op(np.zeros((2, 5)), np.zeros((2, 5)), np.zeros((2, 5)))


def test_parameters_file_sensors_section():
    """The bundled parameters file's sensors section builds a layout (5 IMUs 0,4,7,10,14 at
    100 Hz) that round-trips through to_mapping; a file without the section gives None."""
    layout = load_sensor_layout(ROOT / 'msg_config' / 'twin_params.yaml')
    assert layout is not None
    assert layout.imu_pontoons == (0, 4, 7, 10, 14) and layout.rate_hz == 100.0
    assert SensorLayout.from_mapping(layout.to_mapping()) == layout
    assert load_sensor_layout(ROOT / 'msg_config' / 'reference_50t.yaml') is None
