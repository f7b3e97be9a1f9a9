"""Ground-truth vehicle crossings and the sensor messages they would produce.

Pure numpy. A :class:`VehicleProfile` is the *true* motion of one vehicle along
the bridge axis: times ``t_s``, position ``x_m`` (distance along the deck from
the bridge's left end; negative = still on the left shore approach) and speed
``v_m_s``. Between samples the speed is linear (constant acceleration), and the
position is *exactly* its integral (trapezoidal rule), which the constructor
checks. :meth:`VehicleProfile.state_at` evaluates the same piecewise-quadratic
motion at any time, so sensors sampled off the grid see a consistent truth.

Generators:

- :func:`constant_speed` - the source paper's cases (one speed, start to end).
- :func:`realistic_crossing` - slow shore approach, bounded acceleration on the
  bridge, cruise, bounded braking, a stop on the deck, move off, leave.

:func:`sample_sensors` turns a profile into the messages of the topic contract
(``vehicle/speed``, ``vehicle/position``, ``vehicle/mass``; io/contract.py) with realistic rates,
Gaussian noise, timestamp jitter and transport latency, reproducibly (seeded).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping, NamedTuple

import numpy as np

from floating_bridge_twin.core.errors import InputError
from floating_bridge_twin.io.contract import TOPIC_MASS, TOPIC_POSITION, TOPIC_SPEED

__all__ = ['DEFAULT_BRIDGE_LENGTH_M', 'VehicleProfile', 'constant_speed', 'realistic_crossing',
           'SensorSeries', 'SensorMessage', 'SensorMessages', 'sample_sensors', 'check_finite']

#: Default bridge: 15 ribbon pontoons x 6.7 m.
DEFAULT_BRIDGE_LENGTH_M = 15 * 6.7

# Tolerance of the "x is the integral of v" check (absolute m + relative).
_X_ABS_TOL_M = 1e-6
_X_REL_TOL = 1e-9


def _finite_positive(name: str, value: float, unit: str, *, allow_zero: bool = False) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError) as err:
        raise InputError(f'{name} must be a number in {unit}, got {value!r}') from err
    if not math.isfinite(out) or out < 0.0 or (out == 0.0 and not allow_zero):
        bound = '>= 0' if allow_zero else '> 0'
        raise InputError(f'{name} must be finite and {bound} {unit}, got {value!r}')
    return out


def check_finite(name: str, value: float, unit: str) -> float:
    """``value`` as a finite float; else InputError naming ``name``, the value and ``unit``
    (the check of every number the vehicle inputs take, here and in :mod:`bag_input`)."""
    try:
        out = float(value)
    except (TypeError, ValueError) as err:
        raise InputError(f'{name} must be a number ({unit}), got {value!r}') from err
    if not math.isfinite(out):
        raise InputError(f'{name} must be finite ({unit}), got {value!r}')
    return out


def _frozen_array(name: str, value, unit: str) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64, copy=True)
    except (TypeError, ValueError) as err:
        raise InputError(f'{name} must be a 1-D array of numbers ({unit})') from err
    if arr.ndim != 1:
        raise InputError(f'{name} must be 1-D ({unit}), got shape {arr.shape}')
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise InputError(f'{name}[{bad}] is not finite ({unit}): {arr[bad]!r}')
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class VehicleProfile:
    """True 1-D motion of a vehicle along the bridge (immutable).

    Attributes:
        t_s: (K,) strictly increasing times, s (K >= 2).
        x_m: (K,) position along the deck from the left end, m.
        v_m_s: (K,) speed along the bridge axis, m/s, >= 0.
        mass_kg: vehicle mass, kg (> 0).
        name: short identifier (used for bag file names).
        description: one line for humans.
        params: the generator's parameters (for bag metadata), str -> float/str
            (a read-only mapping).

    Between samples the speed is linear in time and ``x_m`` must equal
    ``x_m[0] + cumulative trapezoid of v_m_s`` (checked to 1e-6 m), i.e. x is
    the integral of v. Build one from speeds alone with :meth:`from_speed`.
    Arrays are copied and made read-only.
    """

    t_s: np.ndarray
    x_m: np.ndarray
    v_m_s: np.ndarray
    mass_kg: float
    name: str
    description: str = ''
    params: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        t = _frozen_array('t_s', self.t_s, 's')
        x = _frozen_array('x_m', self.x_m, 'm')
        v = _frozen_array('v_m_s', self.v_m_s, 'm/s')
        if t.size < 2:
            raise InputError(f't_s needs at least 2 samples, got {t.size}')
        if x.shape != t.shape or v.shape != t.shape:
            raise InputError(
                f'x_m {x.shape} and v_m_s {v.shape} must have the shape of t_s {t.shape}')
        dt = np.diff(t)
        if np.any(dt <= 0.0):
            bad = int(np.flatnonzero(dt <= 0.0)[0])
            raise InputError(
                f't_s must be strictly increasing (s): t_s[{bad}]={t[bad]!r}, '
                f't_s[{bad + 1}]={t[bad + 1]!r}')
        if np.any(v < 0.0):
            bad = int(np.flatnonzero(v < 0.0)[0])
            raise InputError(f'v_m_s[{bad}] must be >= 0 m/s, got {v[bad]!r}')
        integral = _integrate_speed(t, v, x[0])
        err = np.abs(integral - x)
        tol = _X_ABS_TOL_M + _X_REL_TOL * float(np.max(np.abs(x)))
        if float(np.max(err)) > tol:
            bad = int(np.argmax(err))
            raise InputError(
                f'x_m is not the integral of v_m_s: at t_s[{bad}]={t[bad]:.6g} s, '
                f'x_m={x[bad]:.9g} m but x_m[0] + integral(v) = {integral[bad]:.9g} m '
                f'(tolerance {tol:.1e} m); build the profile with VehicleProfile.from_speed')
        mass = _finite_positive('mass_kg', self.mass_kg, 'kg')
        if not isinstance(self.name, str) or not self.name:
            raise InputError(f'name must be a non-empty string, got {self.name!r}')
        object.__setattr__(self, 't_s', t)
        object.__setattr__(self, 'x_m', x)
        object.__setattr__(self, 'v_m_s', v)
        object.__setattr__(self, 'mass_kg', mass)
        object.__setattr__(self, 'description', str(self.description))
        object.__setattr__(self, 'params', MappingProxyType(dict(self.params)))

    @classmethod
    def from_speed(cls, t_s, v_m_s, x0_m: float, mass_kg: float, name: str,
                   description: str = '', params: Mapping[str, object] | None = None,
                   ) -> VehicleProfile:
        """Profile whose position is ``x0_m`` plus the trapezoidal integral of ``v_m_s``."""
        t = _frozen_array('t_s', t_s, 's')
        v = _frozen_array('v_m_s', v_m_s, 'm/s')
        if v.shape != t.shape:
            raise InputError(f'v_m_s {v.shape} must have the shape of t_s {t.shape}')
        x = _integrate_speed(t, v, check_finite('x0_m', x0_m, 'm'))
        return cls(t, x, v, mass_kg, name, description, params or {})

    @property
    def duration_s(self) -> float:
        """Time from the first to the last sample, s."""
        return float(self.t_s[-1] - self.t_s[0])

    @property
    def a_m_s2(self) -> np.ndarray:
        """(K-1,) constant acceleration of each interval [t_k, t_k+1], m/s^2."""
        return np.diff(self.v_m_s) / np.diff(self.t_s)

    def state_at(self, t_s) -> tuple[np.ndarray, np.ndarray]:
        """True (position m, speed m/s) at times ``t_s`` (scalar or array).

        Exact for the piecewise-constant-acceleration motion the samples
        describe. Raises InputError for times outside [t_s[0], t_s[-1]].
        """
        tq = np.asarray(t_s, dtype=np.float64)
        t = self.t_s
        if tq.size and (not np.all(np.isfinite(tq)) or tq.min() < t[0] or tq.max() > t[-1]):
            raise InputError(
                f'query times must lie in the profile [{t[0]:.6g}, {t[-1]:.6g}] s, '
                f'got [{np.min(tq):.6g}, {np.max(tq):.6g}] s')
        idx = np.clip(np.searchsorted(t, tq, side='right') - 1, 0, t.size - 2)
        tau = tq - t[idx]
        a = (self.v_m_s[idx + 1] - self.v_m_s[idx]) / (t[idx + 1] - t[idx])
        v = self.v_m_s[idx] + a * tau
        x = self.x_m[idx] + self.v_m_s[idx] * tau + 0.5 * a * tau * tau
        return x, v

    def time_at_position(self, x_m: float) -> float:
        """First time the vehicle reaches ``x_m`` (m); InputError if never."""
        xq = check_finite('x_m', x_m, 'm')
        if xq < self.x_m[0] or xq > self.x_m[-1]:
            raise InputError(
                f'x_m={xq!r} m is outside the profile range '
                f'[{self.x_m[0]:.6g}, {self.x_m[-1]:.6g}] m')
        k = int(np.searchsorted(self.x_m, xq, side='left'))
        if k == 0:
            return float(self.t_s[0])
        # Solve x_k-1 + v tau + a tau^2 / 2 = xq on the interval [k-1, k].
        i = k - 1
        dt = self.t_s[k] - self.t_s[i]
        v0 = self.v_m_s[i]
        a = (self.v_m_s[k] - v0) / dt
        dx = xq - self.x_m[i]
        if abs(a) < 1e-12:
            tau = dx / v0 if v0 > 0 else 0.0
        else:
            tau = (-v0 + math.sqrt(max(v0 * v0 + 2.0 * a * dx, 0.0))) / a
        return float(self.t_s[i] + min(max(tau, 0.0), dt))


def _integrate_speed(t: np.ndarray, v: np.ndarray, x0: float) -> np.ndarray:
    out = np.empty_like(t)
    out[0] = x0
    out[1:] = x0 + np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))
    return out


class _Phase(NamedTuple):
    duration_s: float
    accel_m_s2: float


def _from_phases(phases: list[_Phase], *, x0_m: float, v0_m_s: float, dt_s: float,
                 mass_kg: float, name: str, description: str,
                 params: Mapping[str, object]) -> VehicleProfile:
    """Sample a piecewise-constant-acceleration motion on a grid of step ``dt_s``.

    Phase boundaries are included in the grid, so the linear-speed profile is
    exact and its trapezoidal integral equals the analytic position.
    """
    ts, xs, vs = [np.array([0.0])], [np.array([x0_m])], [np.array([v0_m_s])]
    t0, x0, v0 = 0.0, x0_m, v0_m_s
    for duration, a in phases:
        if duration <= 1e-9:
            continue
        n = max(1, int(math.ceil(duration / dt_s - 1e-9)))
        tau = np.linspace(0.0, duration, n + 1)[1:]
        ts.append(t0 + tau)
        vs.append(np.maximum(v0 + a * tau, 0.0))
        xs.append(x0 + v0 * tau + 0.5 * a * tau * tau)
        t0, x0, v0 = t0 + duration, xs[-1][-1], max(v0 + a * duration, 0.0)
    t = np.concatenate(ts)
    v = np.concatenate(vs)
    # Re-integrate to remove rounding drift (exact up to float rounding anyway).
    return VehicleProfile.from_speed(t, v, x0_m, mass_kg, name, description, params)


def constant_speed(speed_m_s: float, mass_kg: float, *, start_x_m: float, end_x_m: float,
                   dt_s: float = 0.01, name: str | None = None,
                   description: str | None = None) -> VehicleProfile:
    """Vehicle at one constant speed from ``start_x_m`` (t = 0) to ``end_x_m``.

    Args:
        speed_m_s: speed, m/s (> 0).
        mass_kg: mass, kg (> 0).
        start_x_m: position at t = 0, m (negative = on the left shore approach).
        end_x_m: position at the end, m (> start_x_m; e.g. bridge length + 5 m).
        dt_s: sampling step of the profile arrays, s.
        name: identifier; default ``crossing_<t>t_<v>ms``.
        description: one line; a default names mass and speed.
    """
    v = _finite_positive('speed_m_s', speed_m_s, 'm/s')
    m = _finite_positive('mass_kg', mass_kg, 'kg')
    x0 = check_finite('start_x_m', start_x_m, 'm')
    x1 = check_finite('end_x_m', end_x_m, 'm')
    dt = _finite_positive('dt_s', dt_s, 's')
    if x1 <= x0:
        raise InputError(f'end_x_m={x1!r} m must be greater than start_x_m={x0!r} m')
    duration = (x1 - x0) / v
    name = name or f'crossing_{m / 1000:g}t_{v:g}ms'
    description = description if description is not None else (
        f'{m / 1000:g} t at constant {v:g} m/s from x={x0:g} m to x={x1:g} m')
    params = {'kind': 'constant_speed', 'speed_m_s': v, 'mass_kg': m,
              'start_x_m': x0, 'end_x_m': x1, 'duration_s': duration, 'dt_s': dt}
    return _from_phases([_Phase(duration, 0.0)], x0_m=x0, v0_m_s=v, dt_s=dt, mass_kg=m,
                        name=name, description=description, params=params)


def realistic_crossing(mass_kg: float = 50_000.0, *,
                       bridge_length_m: float = DEFAULT_BRIDGE_LENGTH_M,
                       start_x_m: float = -10.0,
                       approach_speed_m_s: float = 2.0,
                       cruise_speed_m_s: float = 8.0,
                       accel_m_s2: float = 1.2,
                       decel_m_s2: float = 2.5,
                       stop_x_m: float = 55.0,
                       stop_duration_s: float = 10.0,
                       exit_speed_m_s: float | None = None,
                       end_margin_m: float = 5.0,
                       dt_s: float = 0.01,
                       name: str | None = None,
                       description: str | None = None) -> VehicleProfile:
    """A heavy truck's crossing with a stop on the deck (piecewise-constant acceleration).

    Phases: (1) approach from ``start_x_m`` (< 0, on the shore) at
    ``approach_speed_m_s`` up to x = 0; (2) accelerate at ``accel_m_s2`` towards
    ``cruise_speed_m_s``; (3) cruise; (4) brake at ``decel_m_s2`` to stand still
    exactly at ``stop_x_m``; (5) stand for ``stop_duration_s``; (6) move off at
    ``accel_m_s2`` up to ``exit_speed_m_s`` (default: the cruise speed) and drive
    on until ``bridge_length_m + end_margin_m``. If the deck before the stop is
    too short to reach the cruise speed and brake, the peak speed is lowered
    (recorded in ``params['peak_speed_m_s']``); if it is too short even to brake
    from the approach speed, InputError. |acceleration| never exceeds
    max(accel_m_s2, decel_m_s2); speed is never negative.
    """
    m = _finite_positive('mass_kg', mass_kg, 'kg')
    length = _finite_positive('bridge_length_m', bridge_length_m, 'm')
    x0 = check_finite('start_x_m', start_x_m, 'm')
    va = _finite_positive('approach_speed_m_s', approach_speed_m_s, 'm/s')
    vc = _finite_positive('cruise_speed_m_s', cruise_speed_m_s, 'm/s')
    acc = _finite_positive('accel_m_s2', accel_m_s2, 'm/s^2')
    dec = _finite_positive('decel_m_s2', decel_m_s2, 'm/s^2')
    xs = check_finite('stop_x_m', stop_x_m, 'm')
    t_stop = _finite_positive('stop_duration_s', stop_duration_s, 's', allow_zero=True)
    ve = vc if exit_speed_m_s is None else _finite_positive(
        'exit_speed_m_s', exit_speed_m_s, 'm/s')
    margin = _finite_positive('end_margin_m', end_margin_m, 'm', allow_zero=True)
    dt = _finite_positive('dt_s', dt_s, 's')
    if x0 >= 0.0:
        raise InputError(f'start_x_m must be < 0 m (on the left shore approach), got {x0!r}')
    if not 0.0 < xs < length:
        raise InputError(f'stop_x_m must lie on the deck (0, {length:g}) m, got {xs!r}')
    if vc < va:
        raise InputError(
            f'cruise_speed_m_s={vc!r} m/s must be >= approach_speed_m_s={va!r} m/s')
    # Peak speed that fits: accel distance from va plus braking distance to 0 = xs.
    v_fit = math.sqrt((xs + va * va / (2.0 * acc)) / (1.0 / (2.0 * acc) + 1.0 / (2.0 * dec)))
    if v_fit < va:
        raise InputError(
            f'stop_x_m={xs!r} m is too close to the bridge start to brake from '
            f'approach_speed_m_s={va!r} m/s at decel_m_s2={dec!r} m/s^2 '
            f'(needs {va * va / (2 * dec):.3g} m)')
    vp = min(vc, v_fit)
    d_acc = (vp * vp - va * va) / (2.0 * acc)
    d_brake = vp * vp / (2.0 * dec)
    d_cruise = max(xs - d_acc - d_brake, 0.0)
    x_end = length + margin
    d_exit = x_end - xs
    d_moveoff = ve * ve / (2.0 * acc)
    if d_moveoff >= d_exit:  # never reaches the exit speed: accelerate to the end
        ve = math.sqrt(2.0 * acc * d_exit)
        d_moveoff = d_exit
    phases = [
        _Phase(-x0 / va, 0.0),
        _Phase((vp - va) / acc, acc),
        _Phase(d_cruise / vp, 0.0),
        _Phase(vp / dec, -dec),
        _Phase(t_stop, 0.0),
        _Phase(ve / acc, acc),
        _Phase((d_exit - d_moveoff) / ve, 0.0),
    ]
    name = name or f'realistic_crossing_{m / 1000:g}t'
    description = description if description is not None else (
        f'{m / 1000:g} t: approach at {va:g} m/s from x={x0:g} m, accelerate at {acc:g} '
        f'm/s^2 to {vp:.3g} m/s, brake at {dec:g} m/s^2 to stop at x={xs:g} m for '
        f'{t_stop:g} s, move off to {ve:.3g} m/s, leave at x={x_end:g} m')
    params = {'kind': 'realistic_crossing', 'mass_kg': m, 'bridge_length_m': length,
              'start_x_m': x0, 'approach_speed_m_s': va, 'cruise_speed_m_s': vc,
              'peak_speed_m_s': vp, 'accel_m_s2': acc, 'decel_m_s2': dec,
              'stop_x_m': xs, 'stop_duration_s': t_stop, 'exit_speed_m_s': ve,
              'end_x_m': x_end, 'dt_s': dt,
              'duration_s': sum(p.duration_s for p in phases if p.duration_s > 1e-9)}
    return _from_phases(phases, x0_m=x0, v0_m_s=va, dt_s=dt, mass_kg=m, name=name,
                        description=description, params=params)


# --------------------------------------------------------------------------- sensors

@dataclass(frozen=True)
class SensorSeries:
    """Messages of one topic (arrays of equal length, sorted by measurement time).

    Attributes:
        topic: topic name of the contract.
        stamp_ns: (M,) int64 measurement time, ns. For ``vehicle/position`` this is
            ``header.stamp``; Float64 topics carry no stamp, so there it is only
            the time the value was true.
        log_ns: (M,) int64 time the recorder received it, ns (stamp + latency).
        value: (M,) float64 measured value (m/s, m or kg).
    """

    topic: str
    stamp_ns: np.ndarray
    log_ns: np.ndarray
    value: np.ndarray

    def __len__(self) -> int:
        return int(self.value.size)


class SensorMessage(NamedTuple):
    """One message: topic, measurement time (ns), log time (ns), value."""

    topic: str
    stamp_ns: int
    log_ns: int
    value: float


@dataclass(frozen=True)
class SensorMessages:
    """What the vehicle's sensors publish during a profile (see :func:`sample_sensors`)."""

    speed: SensorSeries
    position: SensorSeries
    mass: SensorSeries
    params: Mapping[str, object]

    def by_topic(self) -> dict[str, SensorSeries]:
        return {s.topic: s for s in (self.speed, self.position, self.mass)}

    def messages(self) -> list[SensorMessage]:
        """All messages sorted by log time (ties: mass, position, speed)."""
        rank = {TOPIC_MASS: 0, TOPIC_POSITION: 1, TOPIC_SPEED: 2}
        out = [SensorMessage(s.topic, int(a), int(b), float(c))
               for s in (self.speed, self.position, self.mass)
               for a, b, c in zip(s.stamp_ns, s.log_ns, s.value)]
        out.sort(key=lambda m: (m.log_ns, rank[m.topic], m.stamp_ns))
        return out


def _sample_times(rng: np.random.Generator, t_start: float, t_end: float, rate_hz: float,
                  jitter_s: float, random_phase: bool) -> np.ndarray:
    period = 1.0 / rate_hz
    phase = rng.uniform(0.0, period) if random_phase else 0.0
    n = int(math.floor((t_end - t_start - phase) / period + 1e-9)) + 1
    nominal = t_start + phase + period * np.arange(max(n, 0))
    clip = min(4.0 * jitter_s, 0.25 * period)
    jitter = np.clip(rng.normal(0.0, jitter_s, nominal.size), -clip, clip) if jitter_s > 0 \
        else np.zeros(nominal.size)
    return np.clip(nominal + jitter, t_start, t_end)


def sample_sensors(profile: VehicleProfile, *, speed_rate_hz: float = 50.0,
                   position_rate_hz: float = 10.0, mass_rate_hz: float = 1.0,
                   position_noise_m: float = 0.05, speed_noise_m_s: float = 0.02,
                   timestamp_jitter_s: float = 0.002,
                   latency_s: tuple[float, float] = (0.001, 0.005),
                   t0_ns: int = 0, seed: int = 0) -> SensorMessages:
    """Sensor messages a vehicle driving ``profile`` would publish.

    Model (each topic has its own random stream spawned from ``seed``, so
    changing one topic's settings does not change the others):

    - Measurement times: nominal ``1/rate`` grid with a random phase in
      [0, period) (the first mass message is at the profile start, "once at
      the start"), plus Gaussian jitter of std ``timestamp_jitter_s`` clipped to
      +-min(4 std, period/4) (so times stay strictly increasing), clipped into
      the profile's time span.
    - Values: speed = true speed + N(0, speed_noise_m_s), then clipped at 0 (a
      wheel-speed sensor does not read negative at a standstill); position =
      true position + N(0, position_noise_m) (GNSS/odometer-like); mass = the
      profile's mass (no noise).
    - ``stamp_ns`` = ``t0_ns`` + measurement time; ``log_ns`` = stamp + a
      latency uniform in ``latency_s`` (transport delay to the recorder).

    Returns:
        SensorMessages with one SensorSeries per topic.
    """
    rates = {
        TOPIC_SPEED: _finite_positive('speed_rate_hz', speed_rate_hz, 'Hz'),
        TOPIC_POSITION: _finite_positive('position_rate_hz', position_rate_hz, 'Hz'),
        TOPIC_MASS: _finite_positive('mass_rate_hz', mass_rate_hz, 'Hz'),
    }
    sx = _finite_positive('position_noise_m', position_noise_m, 'm', allow_zero=True)
    sv = _finite_positive('speed_noise_m_s', speed_noise_m_s, 'm/s', allow_zero=True)
    sj = _finite_positive('timestamp_jitter_s', timestamp_jitter_s, 's', allow_zero=True)
    try:
        lat_lo, lat_hi = (float(v) for v in latency_s)
    except (TypeError, ValueError) as err:
        raise InputError(f'latency_s must be a (min, max) pair in s, got {latency_s!r}') from err
    if not (math.isfinite(lat_lo) and math.isfinite(lat_hi) and 0.0 <= lat_lo <= lat_hi):
        raise InputError(f'latency_s must satisfy 0 <= min <= max (s), got {latency_s!r}')
    if not isinstance(t0_ns, (int, np.integer)) or t0_ns < 0:
        raise InputError(f't0_ns must be a non-negative integer (ns), got {t0_ns!r}')
    if not isinstance(profile, VehicleProfile):
        raise InputError(f'profile must be a VehicleProfile, got {type(profile).__name__}')

    children = np.random.SeedSequence(int(seed)).spawn(3)
    t_start, t_end = float(profile.t_s[0]), float(profile.t_s[-1])
    series = {}
    for child, topic in zip(children, (TOPIC_SPEED, TOPIC_POSITION, TOPIC_MASS)):
        rng = np.random.default_rng(child)
        t = _sample_times(rng, t_start, t_end, rates[topic], sj,
                          random_phase=topic != TOPIC_MASS)
        x, v = profile.state_at(t)
        if topic == TOPIC_SPEED:
            value = np.maximum(v + rng.normal(0.0, sv, t.size), 0.0) if sv > 0 else v.copy()
        elif topic == TOPIC_POSITION:
            value = x + rng.normal(0.0, sx, t.size) if sx > 0 else x.copy()
        else:
            value = np.full(t.size, profile.mass_kg)
        stamp = int(t0_ns) + np.round((t - t_start) * 1e9).astype(np.int64)
        log = stamp + np.round(rng.uniform(lat_lo, lat_hi, t.size) * 1e9).astype(np.int64)
        for arr in (stamp, log, value):
            arr.setflags(write=False)
        series[topic] = SensorSeries(topic, stamp, log, value)
    params = {'speed_rate_hz': rates[TOPIC_SPEED], 'position_rate_hz': rates[TOPIC_POSITION],
              'mass_rate_hz': rates[TOPIC_MASS], 'position_noise_m': sx,
              'speed_noise_m_s': sv, 'timestamp_jitter_s': sj,
              'latency_min_s': lat_lo, 'latency_max_s': lat_hi, 't0_ns': int(t0_ns),
              'seed': int(seed)}
    return SensorMessages(series[TOPIC_SPEED], series[TOPIC_POSITION], series[TOPIC_MASS],
                          params)
