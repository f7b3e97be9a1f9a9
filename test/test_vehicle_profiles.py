"""Tests of floating_bridge_twin.io.vehicle_profiles: true crossings and sensor sampling.

Profiles must be kinematically consistent (x is the integral of v, v >= 0,
bounded acceleration, a real stop in the realistic crossing); the sensor
sampler must give the configured rates, noise, jitter and latency,
reproducibly for a seed.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose

from floating_bridge_twin.core.errors import InputError
from floating_bridge_twin.io.contract import TOPIC_MASS, TOPIC_POSITION, TOPIC_SPEED
from floating_bridge_twin.io.vehicle_profiles import (DEFAULT_BRIDGE_LENGTH_M, VehicleProfile,
                                                   constant_speed, realistic_crossing,
                                                   sample_sensors)

L = DEFAULT_BRIDGE_LENGTH_M


def _independent_integral(p: VehicleProfile, n_sub: int = 8) -> np.ndarray:
    """x(t_k) from x(t_0) plus a midpoint-rule integral of v (via state_at) on a sub-grid."""
    t = p.t_s
    out = np.empty_like(t)
    out[0] = p.x_m[0]
    frac = (np.arange(n_sub) + 0.5) / n_sub
    tq = t[:-1, None] + np.diff(t)[:, None] * frac[None, :]
    _, v = p.state_at(tq.ravel())
    out[1:] = p.x_m[0] + np.cumsum(v.reshape(tq.shape).mean(axis=1) * np.diff(t))
    return out


def test_constant_speed_kinematics():
    """A constant-speed profile starts at start_x, ends at end_x, has v = const, a = 0,
    and x = start_x + v t (exactly, to float rounding)."""
    p = constant_speed(6.0, 50_000.0, start_x_m=-12.0, end_x_m=L + 5.0)
    assert p.x_m[0] == pytest.approx(-12.0)
    assert p.x_m[-1] == pytest.approx(L + 5.0, abs=1e-9)
    assert p.duration_s == pytest.approx((L + 5.0 + 12.0) / 6.0)
    assert_allclose(p.v_m_s, 6.0)
    assert_allclose(p.a_m_s2, 0.0, atol=1e-9)
    assert_allclose(p.x_m, -12.0 + 6.0 * p.t_s, atol=1e-9)
    assert p.params['kind'] == 'constant_speed' and p.mass_kg == 50_000.0


def test_realistic_crossing_is_consistent_and_has_a_stop():
    """The realistic crossing: slow approach on the shore, |a| within the configured
    limits, v >= 0, x equals an independent integral of v, a standstill of the configured
    length at stop_x on the deck, and it ends 5 m past the right end."""
    p = realistic_crossing(50_000.0, accel_m_s2=1.2, decel_m_s2=2.5, stop_x_m=55.0,
                           stop_duration_s=10.0, cruise_speed_m_s=8.0, approach_speed_m_s=2.0,
                           start_x_m=-10.0)
    a = p.a_m_s2
    assert a.max() <= 1.2 + 1e-9 and a.min() >= -2.5 - 1e-9
    assert a.max() == pytest.approx(1.2) and a.min() == pytest.approx(-2.5)
    assert np.all(p.v_m_s >= 0.0)
    assert p.x_m[0] == -10.0 and p.v_m_s[0] == pytest.approx(2.0)
    assert p.x_m[-1] == pytest.approx(L + 5.0, abs=1e-9)
    assert p.v_m_s.max() == pytest.approx(8.0)
    assert_allclose(p.x_m, _independent_integral(p), atol=1e-9)
    # Central differences of x reproduce v (x really is the integral of v).
    assert_allclose(np.gradient(p.x_m, p.t_s)[1:-1], p.v_m_s[1:-1], atol=0.02)
    # Position is non-decreasing (v >= 0) and the approach is on the shore (x < 0).
    assert np.all(np.diff(p.x_m) >= -1e-12)
    assert np.all(p.v_m_s[p.x_m < 0.0] == pytest.approx(2.0))
    # The stop: one contiguous standstill on the deck at stop_x, of the configured length.
    still = p.v_m_s < 1e-9
    idx = np.flatnonzero(still)
    assert idx.size > 0 and np.all(np.diff(idx) == 1)
    assert p.t_s[idx[-1]] - p.t_s[idx[0]] == pytest.approx(10.0, abs=1e-6)
    assert_allclose(p.x_m[idx], 55.0, atol=1e-9)
    assert 0.0 < 55.0 < L


def test_state_at_is_exact_piecewise_quadratic():
    """state_at between samples follows constant acceleration exactly: in the first
    acceleration phase x = va*tau + a tau^2/2 from the bridge entry; queries outside the
    profile raise InputError."""
    p = realistic_crossing(approach_speed_m_s=2.0, accel_m_s2=1.2, start_x_m=-10.0, dt_s=0.1)
    t_enter = 5.0                      # 10 m at 2 m/s
    tau = np.array([0.013, 0.5, 1.77, 3.333])
    x, v = p.state_at(t_enter + tau)
    assert_allclose(v, 2.0 + 1.2 * tau, atol=1e-12)
    assert_allclose(x, 2.0 * tau + 0.6 * tau ** 2, atol=1e-9)
    assert p.time_at_position(0.0) == pytest.approx(t_enter)
    with pytest.raises(InputError, match='query times'):
        p.state_at(p.t_s[-1] + 1.0)


def test_realistic_crossing_lowers_peak_or_rejects_short_stop():
    """A stop close to the bridge start lowers the peak speed (still consistent, accel
    bounded); a stop too close to brake from the approach speed raises InputError naming
    stop_x_m; a stop off the deck raises too."""
    p = realistic_crossing(stop_x_m=15.0, cruise_speed_m_s=10.0)
    assert p.params['peak_speed_m_s'] < 10.0
    before_stop = p.t_s < p.time_at_position(15.0)
    assert p.v_m_s[before_stop].max() == pytest.approx(p.params['peak_speed_m_s'])
    assert_allclose(p.x_m, _independent_integral(p), atol=1e-9)
    assert p.a_m_s2.max() <= 1.2 + 1e-9 and p.a_m_s2.min() >= -2.5 - 1e-9
    with pytest.raises(InputError, match='stop_x_m'):
        realistic_crossing(stop_x_m=0.5, approach_speed_m_s=3.0)
    with pytest.raises(InputError, match='stop_x_m'):
        realistic_crossing(stop_x_m=L + 1.0)
    with pytest.raises(InputError, match='accel_m_s2'):
        realistic_crossing(accel_m_s2=-1.0)


def test_profile_is_immutable_and_validated():
    """VehicleProfile copies its arrays read-only, is frozen, and rejects inconsistent
    input with InputError naming the field (x not the integral of v, v < 0, t not
    increasing, mass <= 0)."""
    t = np.array([0.0, 1.0, 2.0])
    v = np.array([1.0, 1.0, 1.0])
    p = VehicleProfile(t, np.array([0.0, 1.0, 2.0]), v, 1000.0, 'ok')
    with pytest.raises(ValueError):
        p.x_m[0] = 5.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.mass_kg = 1.0
    with pytest.raises(TypeError):
        p.params['x'] = 1
    t[0] = -1.0
    assert p.t_s[0] == 0.0             # copied
    with pytest.raises(InputError, match='integral'):
        VehicleProfile([0.0, 1.0, 2.0], [0.0, 1.0, 3.0], [1.0, 1.0, 1.0], 1000.0, 'bad')
    with pytest.raises(InputError, match='v_m_s'):
        VehicleProfile.from_speed([0.0, 1.0], [1.0, -1.0], 0.0, 1000.0, 'bad')
    with pytest.raises(InputError, match='strictly increasing'):
        VehicleProfile.from_speed([0.0, 0.0], [1.0, 1.0], 0.0, 1000.0, 'bad')
    with pytest.raises(InputError, match='mass_kg'):
        VehicleProfile.from_speed([0.0, 1.0], [1.0, 1.0], 0.0, 0.0, 'bad')
    with pytest.raises(InputError, match='speed_m_s'):
        constant_speed(0.0, 1000.0, start_x_m=0.0, end_x_m=1.0)


def test_sample_sensors_rates_noise_jitter_latency():
    """On a long constant-speed profile the sampled messages have the configured rates
    (within 1 %), noise std (speed 0.02 m/s, position 0.05 m, within 6-10 %), jitter std
    (2 ms from the spread of stamp intervals, within 10 %) and latency (1..5 ms), with
    strictly increasing stamps and an exact mass published at the start."""
    p = constant_speed(3.0, 50_000.0, start_x_m=-6.0, end_x_m=600.0, dt_s=0.1)   # 202 s
    s = sample_sensors(p, seed=7, t0_ns=10**18)
    dur = p.duration_s
    assert len(s.speed) / dur == pytest.approx(50.0, rel=0.01)
    assert len(s.position) / dur == pytest.approx(10.0, rel=0.01)
    assert len(s.mass) / dur == pytest.approx(1.0, rel=0.01)
    for series in (s.speed, s.position, s.mass):
        assert series.stamp_ns.dtype == np.int64
        assert np.all(np.diff(series.stamp_ns) > 0)
        lat = (series.log_ns - series.stamp_ns) * 1e-9
        assert lat.min() >= 0.001 - 1e-9 and lat.max() <= 0.005 + 1e-9
        assert lat.mean() == pytest.approx(0.003, abs=2e-4)
    t_speed = (s.speed.stamp_ns - 10**18) * 1e-9
    _, v_true = p.state_at(t_speed)
    assert np.std(s.speed.value - v_true) == pytest.approx(0.02, rel=0.06)
    assert np.mean(s.speed.value - v_true) == pytest.approx(0.0, abs=0.002)
    t_pos = (s.position.stamp_ns - 10**18) * 1e-9
    x_true, _ = p.state_at(t_pos)
    assert np.std(s.position.value - x_true) == pytest.approx(0.05, rel=0.10)
    # Jitter: intervals between consecutive stamps have std sqrt(2) * jitter.
    jit = np.std(np.diff(s.speed.stamp_ns) * 1e-9) / np.sqrt(2.0)
    assert jit == pytest.approx(0.002, rel=0.10)
    assert_allclose(s.mass.value, 50_000.0)
    assert (s.mass.stamp_ns[0] - 10**18) * 1e-9 <= 4 * 0.002
    msgs = s.messages()
    assert len(msgs) == len(s.speed) + len(s.position) + len(s.mass)
    assert all(a.log_ns <= b.log_ns for a, b in zip(msgs, msgs[1:]))
    assert {m.topic for m in msgs} == {TOPIC_SPEED, TOPIC_POSITION, TOPIC_MASS}


def test_sample_sensors_is_reproducible_and_seeded():
    """The same seed gives identical messages; another seed different ones; the speed
    reading never goes negative, even at the realistic crossing's standstill."""
    p = realistic_crossing()
    a = sample_sensors(p, seed=3)
    b = sample_sensors(p, seed=3)
    c = sample_sensors(p, seed=4)
    for x, y in ((a.speed, b.speed), (a.position, b.position), (a.mass, b.mass)):
        assert np.array_equal(x.stamp_ns, y.stamp_ns) and np.array_equal(x.value, y.value)
        assert np.array_equal(x.log_ns, y.log_ns)
    assert not np.array_equal(a.position.value, c.position.value)
    assert np.all(a.speed.value >= 0.0)
    t = a.speed.stamp_ns * 1e-9
    _, v = p.state_at(t)
    assert np.any((v == 0.0) & (a.speed.value == 0.0))


def test_sample_sensors_rejects_bad_settings():
    """Bad sampler settings raise InputError naming the argument."""
    p = constant_speed(3.0, 1000.0, start_x_m=0.0, end_x_m=10.0)
    with pytest.raises(InputError, match='speed_rate_hz'):
        sample_sensors(p, speed_rate_hz=0.0)
    with pytest.raises(InputError, match='position_noise_m'):
        sample_sensors(p, position_noise_m=float('nan'))
    with pytest.raises(InputError, match='latency_s'):
        sample_sensors(p, latency_s=(0.005, 0.001))
