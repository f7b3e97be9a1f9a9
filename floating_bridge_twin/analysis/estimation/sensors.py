"""Pontoon sensors: their layout, and what they read for a state of the model (pure).

Two kinds of sensor, on chosen pontoons k = 0..N-1 (docs/physics.md section 2 for the
frames and coordinates ``q = (z1, th1, a2..aN)``):

- an **IMU** at the pontoon's centroid ``P_c = (l/2, 0, h_c - h_h)`` in frame k
  (:func:`imu_point`). ``linear_acceleration`` (m/s^2) is the *specific force* in the
  pontoon frame, as a real accelerometer reports it: ``f_k = R_0k^T (a_P - g_vec)``,
  ``g_vec = (0, 0, -9.81)`` m/s^2, so at rest it reads ``+9.81 m/s^2`` along the
  pontoon's up axis z_k (``(-g sin theta_k, 0, g cos theta_k)`` when the pontoon is
  pitched by theta_k). ``angular_velocity`` (rad/s) is the pitch rate about the
  pontoon's y axis, ``omega_k = d theta_k / dt``;
- a **GNSS** receiver at the deck point above the centroid ``(l/2, 0, D - h_h)`` in
  frame k (:func:`gnss_point`), reading its height z (m) in the frame ``bridge``
  (the still water at z = 0).

The model is planar (x-z plane, rotation about y only): ``linear_acceleration.y``,
``angular_velocity.x`` and ``angular_velocity.z`` are identically zero and are not rows
of y (:data:`ZERO_COMPONENTS`; a message carries them as 0). Each IMU gives three rows,
in pontoon order ``linear_acceleration.x`` (m/s^2), ``linear_acceleration.z`` (m/s^2),
``angular_velocity.y`` (rad/s); then each GNSS one row ``z`` (m) (:attr:`SensorLayout.rows`).

The acceleration of a material point P of pontoon k, in closed planar form from the
placements ``M_0k`` (``theta_k = sum_{i<=k+1} q[i]``, its rate omega_k and its
acceleration alpha_k, node k at ``(x_k, z_k)``)::

    a_node_k = (-l sum_{i<k} (cos th_i om_i^2 + sin th_i al_i),
                ddz1 + l sum_{i<k} (sin th_i om_i^2 - cos th_i al_i))
    a_P = a_node_k + al_k (r_z, -r_x) - om_k^2 (r_x, r_z),   r = R_0k p   (world x, z)

which is ``H_0k P`` of the homogeneous method (docs/physics.md section 3); the tests
check it against finite differences of ``M_0k P`` (core.kinematics) and the static case.

For a run of the engines, ``ddq`` is the mean acceleration of the step that ended at the
sample: ``(dq_after - dq_before) / dt`` (dt = ``solver.dt``). It includes the hinge-stop
impulses and the moving mass's kink impulse at a hinge (docs/physics.md sections 4-5): on
such a step the reading is the velocity jump divided by dt, a shock whose height depends
on dt (a point sample, not an anti-aliased average).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Mapping, NamedTuple

import numpy as np

from floating_bridge_twin.core.errors import ConfigError, InputError
from floating_bridge_twin.core.homogeneous import GRAVITY

__all__ = ['SENSORS_SECTION', 'SENSOR_KEYS', 'QOS_CHOICES', 'ZERO_COMPONENTS', 'IMU_ROWS',
           'ObservationRow', 'SensorLayout', 'Observation', 'ObservationOperator', 'observe',
           'observe_state', 'imu_point', 'gnss_point', 'load_sensor_layout']

#: Name of the section of the parameters file (under ``twin: ros__parameters:``).
SENSORS_SECTION = 'sensors'
#: Values of ``sensors.qos``: the QoS of the sensor subscriptions (io/contract.py).
QOS_CHOICES = ('reliable', 'sensor_data')
#: Message components the planar model gives as identically zero.
ZERO_COMPONENTS = ('linear_acceleration.y', 'angular_velocity.x', 'angular_velocity.z')
#: The rows of one IMU, in order: (component, unit).
IMU_ROWS = (('linear_acceleration.x', 'm/s^2'), ('linear_acceleration.z', 'm/s^2'),
            ('angular_velocity.y', 'rad/s'))

#: key -> (SensorLayout field, unit, default) of the ``sensors`` section.
SENSOR_KEYS: dict[str, tuple[str, str, Any]] = {
    'imu_pontoons': ('imu_pontoons', 'pontoon index', ()),
    'gnss_pontoons': ('gnss_pontoons', 'pontoon index', ()),
    'rate_hz': ('rate_hz', 'Hz', 100.0),
    'gnss_rate_hz': ('gnss_rate_hz', 'Hz', 10.0),
    'accel_noise_m_s2': ('accel_noise_m_s2', 'm/s^2', 0.02),
    'gyro_noise_rad_s': ('gyro_noise_rad_s', 'rad/s', 0.002),
    'gnss_noise_m': ('gnss_noise_m', 'm', 0.02),
    'accel_bias_m_s2': ('accel_bias_m_s2', 'm/s^2', 0.0),
    'gyro_bias_rad_s': ('gyro_bias_rad_s', 'rad/s', 0.0),
    'gnss_bias_m': ('gnss_bias_m', 'm', 0.0),
    'dropout_probability': ('dropout_probability', '1', 0.0),
    'timestamp_jitter_s': ('timestamp_jitter_s', 's', 0.0),
    'qos': ('qos', '', 'reliable'),
}


class ObservationRow(NamedTuple):
    """One row of y: ``name`` (``pontoon_<k>/<component>``), ``unit``, ``kind``
    (``imu`` | ``gnss``), ``pontoon`` k and ``component`` (``linear_acceleration.x``,
    ``linear_acceleration.z``, ``angular_velocity.y`` or ``z``)."""

    name: str
    unit: str
    kind: str
    pontoon: int
    component: str


def _num(value: Any, key: str, unit: str, *, lo: float, hi: float = math.inf,
         lo_open: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError(f'sensors.{key} must be a number ({unit}), got {value!r}')
    v = float(value)
    if not math.isfinite(v) or v < lo or (lo_open and v == lo) or v > hi:
        rng = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"
        raise ConfigError(f'sensors.{key} must be in {rng} {unit}, got {value!r} {unit}')
    return v


def _indices(value: Any, key: str) -> tuple[int, ...]:
    if value is None:
        return ()
    if isinstance(value, (str, bytes)) or not hasattr(value, '__iter__'):
        raise ConfigError(f'sensors.{key} must be a list of pontoon indices (0-based ints), '
                          f'got {value!r}')
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise ConfigError(f'sensors.{key} must hold pontoon indices (ints >= 0), got '
                              f'{v!r} in {list(value)!r}')
        out.append(int(v))
    if len(set(out)) != len(out):
        raise ConfigError(f'sensors.{key} lists a pontoon twice: {out}')
    return tuple(out)


@dataclass(frozen=True)
class SensorLayout:
    """Where the pontoon sensors are, how often they read and how noisy they are.

    imu_pontoons, gnss_pontoons: 0-based pontoon indices (each listed once; GNSS may be
    empty). rate_hz (Hz): IMU rate; gnss_rate_hz (Hz): GNSS rate. Noise: standard
    deviations of white Gaussian noise per reading, accelerometer ``accel_noise_m_s2``
    (m/s^2, each axis), gyro ``gyro_noise_rad_s`` (rad/s), GNSS ``gnss_noise_m`` (m).
    Biases: standard deviations of each sensor's constant (turn-on) bias per axis,
    ``accel_bias_m_s2``, ``gyro_bias_rad_s``, ``gnss_bias_m`` (0: unbiased).
    ``dropout_probability`` (1, in [0, 1)): chance that a reading is lost;
    ``timestamp_jitter_s`` (s): standard deviation of the error of the header stamp
    about the true sample time. ``qos``: ``reliable`` or ``sensor_data`` (best effort)
    for the node's subscriptions. Built from the ``sensors`` section of the parameters
    file with :meth:`from_mapping` / :func:`load_sensor_layout`; every value is checked
    (errors name the key, the value and the unit).
    """

    imu_pontoons: tuple[int, ...]
    gnss_pontoons: tuple[int, ...] = ()
    rate_hz: float = 100.0
    gnss_rate_hz: float = 10.0
    accel_noise_m_s2: float = 0.02
    gyro_noise_rad_s: float = 0.002
    gnss_noise_m: float = 0.02
    accel_bias_m_s2: float = 0.0
    gyro_bias_rad_s: float = 0.0
    gnss_bias_m: float = 0.0
    dropout_probability: float = 0.0
    timestamp_jitter_s: float = 0.0
    qos: str = 'reliable'
    _rows: tuple = field(default=(), init=False, repr=False, compare=False)

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, 'imu_pontoons', _indices(self.imu_pontoons, 'imu_pontoons'))
        set_(self, 'gnss_pontoons', _indices(self.gnss_pontoons, 'gnss_pontoons'))
        if not self.imu_pontoons and not self.gnss_pontoons:
            raise ConfigError('sensors: imu_pontoons and gnss_pontoons are both empty; give '
                              'at least one sensor (or leave the sensors section out)')
        for key in ('rate_hz', 'gnss_rate_hz'):
            set_(self, key, _num(getattr(self, key), key, 'Hz', lo=0.0, hi=10000.0,
                                 lo_open=True))
        for key in ('accel_noise_m_s2', 'gyro_noise_rad_s', 'gnss_noise_m', 'accel_bias_m_s2',
                    'gyro_bias_rad_s', 'gnss_bias_m'):
            set_(self, key, _num(getattr(self, key), key, SENSOR_KEYS[key][1], lo=0.0))
        set_(self, 'dropout_probability', _num(self.dropout_probability, 'dropout_probability',
                                               '1', lo=0.0, hi=0.99))
        jit = _num(self.timestamp_jitter_s, 'timestamp_jitter_s', 's', lo=0.0, hi=1.0)
        set_(self, 'timestamp_jitter_s', jit)
        if self.qos not in QOS_CHOICES:
            raise ConfigError(f'sensors.qos must be one of {list(QOS_CHOICES)}, got {self.qos!r}')
        rows = [ObservationRow(f'pontoon_{k}/{comp}', unit, 'imu', k, comp)
                for k in self.imu_pontoons for comp, unit in IMU_ROWS]
        rows += [ObservationRow(f'pontoon_{k}/z', 'm', 'gnss', k, 'z') for k in self.gnss_pontoons]
        set_(self, '_rows', tuple(rows))

    # ------------------------------------------------------------------ building
    @classmethod
    def from_mapping(cls, section: Mapping[str, Any], *, source: str = 'sensors',
                     **overrides) -> 'SensorLayout':
        """From the ``sensors`` mapping of the parameters file (keys of :data:`SENSOR_KEYS`;
        a missing key takes its default; an unknown key is an error listing the known
        ones). ``overrides`` (field names, None = not given) replace the file's values."""
        if not isinstance(section, Mapping):
            raise ConfigError(f'{source}: the sensors section must be a mapping, got '
                              f'{type(section).__name__}')
        unknown = sorted(set(section) - set(SENSOR_KEYS))
        if unknown:
            raise ConfigError(f'{source}: unknown key(s) sensors.{", sensors.".join(unknown)}; '
                              f'known: {sorted(SENSOR_KEYS)}')
        kw = {SENSOR_KEYS[k][0]: v for k, v in section.items()}
        bad = sorted(set(overrides) - {f for f, _, _ in SENSOR_KEYS.values()})
        if bad:
            raise InputError(f'SensorLayout.from_mapping: unknown override(s) {bad}')
        kw.update({k: v for k, v in overrides.items() if v is not None})
        kw.setdefault('imu_pontoons', ())
        return cls(**kw)

    def to_mapping(self) -> dict[str, Any]:
        """The ``sensors`` section form (round-trips through :meth:`from_mapping`)."""
        return {k: (list(getattr(self, f)) if isinstance(getattr(self, f), tuple)
                    else getattr(self, f)) for k, (f, _, _) in SENSOR_KEYS.items()}

    def check_bridge(self, n_pontoons: int) -> 'SensorLayout':
        """Raise ConfigError if a sensor is on a pontoon the bridge does not have; returns
        self."""
        for key, idx in (('imu_pontoons', self.imu_pontoons), ('gnss_pontoons',
                                                               self.gnss_pontoons)):
            bad = [k for k in idx if k >= n_pontoons]
            if bad:
                raise ConfigError(f'sensors.{key}: pontoon(s) {bad} do not exist on a bridge of '
                                  f'{n_pontoons} pontoons (indices 0..{n_pontoons - 1})')
        return self

    # ------------------------------------------------------------------ rows
    @property
    def rows(self) -> tuple[ObservationRow, ...]:
        """The rows of y, in order (3 per IMU, then 1 per GNSS)."""
        return self._rows

    @property
    def n_obs(self) -> int:
        return len(self._rows)

    @property
    def imu_slice(self) -> slice:
        """Rows of the IMUs: ``y[:, imu_slice].reshape(M, n_imu, 3)``."""
        return slice(0, 3 * len(self.imu_pontoons))

    @property
    def gnss_slice(self) -> slice:
        """Rows of the GNSS receivers."""
        return slice(3 * len(self.imu_pontoons), self.n_obs)

    def rows_of(self, pontoon: int, kind: str = 'imu') -> np.ndarray:
        """Indices (int, 3 for an IMU, 1 for a GNSS) of the rows of the ``kind`` sensor
        on ``pontoon``: the rows one message fills (e.g. to drop a lost one)."""
        idx = [i for i, r in enumerate(self._rows) if r.kind == kind and r.pontoon == pontoon]
        if not idx:
            raise InputError(f'no {kind} sensor on pontoon {pontoon!r}; {kind} pontoons: '
                             f'{list(self.imu_pontoons if kind == "imu" else self.gnss_pontoons)}')
        return np.asarray(idx, dtype=np.intp)

    def noise_std(self) -> np.ndarray:
        """Standard deviation (n_obs,) of each row's white noise (m/s^2, rad/s, m)."""
        per = np.array([self.accel_noise_m_s2, self.accel_noise_m_s2, self.gyro_noise_rad_s])
        return np.concatenate([np.tile(per, len(self.imu_pontoons)),
                               np.full(len(self.gnss_pontoons), self.gnss_noise_m)])

    def bias_std(self) -> np.ndarray:
        """Standard deviation (n_obs,) of each row's constant bias (m/s^2, rad/s, m)."""
        per = np.array([self.accel_bias_m_s2, self.accel_bias_m_s2, self.gyro_bias_rad_s])
        return np.concatenate([np.tile(per, len(self.imu_pontoons)),
                               np.full(len(self.gnss_pontoons), self.gnss_bias_m)])


def load_sensor_layout(path: str | Path, *, node: str = 'twin') -> SensorLayout | None:
    """The layout in ``<node>: ros__parameters: sensors:`` of a parameters file, or None
    when the file has no sensors section (the twin without sensors)."""
    from floating_bridge_twin.core.config import load_yaml_mapping
    data = load_yaml_mapping(path)
    params = data.get(node, {})
    params = params.get('ros__parameters', {}) if isinstance(params, Mapping) else {}
    if not isinstance(params, Mapping) or SENSORS_SECTION not in params:
        return None
    return SensorLayout.from_mapping(params[SENSORS_SECTION], source=str(path))


def imu_point(model) -> np.ndarray:
    """Where an IMU sits in its pontoon's frame: the centroid ``(l/2, 0, h_c - h_h)`` (3,) m."""
    return np.asarray(model.centroid_in_pontoon, dtype=float)


def gnss_point(model) -> np.ndarray:
    """Where a GNSS antenna sits in its pontoon's frame: the deck above the centroid,
    ``(l/2, 0, D - h_h)`` (3,) m."""
    return np.array([0.5 * model.pontoon_length, 0.0, model.deck_z_in_pontoon])


class Observation(NamedTuple):
    """``y`` (M, n_obs) readings and ``rows`` (n_obs,) describing them."""

    y: np.ndarray
    rows: tuple[ObservationRow, ...]


class ObservationOperator:
    """The observation operator h(q, dq, ddq) of a layout on a bridge model (immutable).

    ``op(q, dq, ddq)`` with q, dq, ddq (M, n) (rad, m and their rates; n = N + 1) gives y
    (M, n_obs): the readings of the layout's sensors for each of M states (ensemble
    members), rows as :attr:`SensorLayout.rows`; no noise, no bias. Cost O(M N).
    """

    def __init__(self, layout: SensorLayout, model):
        layout.check_bridge(model.pontoons)
        self.layout = layout
        self.n = model.n_coordinates
        self.pontoon_length_m = float(model.pontoon_length)
        self._imu = np.asarray(layout.imu_pontoons, dtype=np.intp)
        self._gnss = np.asarray(layout.gnss_pontoons, dtype=np.intp)
        self._p_imu = imu_point(model)[[0, 2]]
        self._p_gnss = gnss_point(model)[[0, 2]]

    @property
    def rows(self) -> tuple[ObservationRow, ...]:
        return self.layout.rows

    @property
    def n_obs(self) -> int:
        return self.layout.n_obs

    @cached_property
    def noise_std(self) -> np.ndarray:
        """(n_obs,) white-noise standard deviations of the rows."""
        return self.layout.noise_std()

    def _check(self, name: str, a) -> np.ndarray:
        a = np.asarray(a, dtype=float)
        if a.ndim != 2 or a.shape[1] != self.n:
            raise InputError(f'{name} must have shape (M, {self.n}) (members, coordinates), '
                             f'got {a.shape}')
        return a

    def __call__(self, q, dq, ddq) -> np.ndarray:
        q = self._check('q', q)
        dq = self._check('dq', dq)
        ddq = self._check('ddq', ddq)
        if not q.shape == dq.shape == ddq.shape:
            raise InputError(f'q, dq and ddq must have one shape, got {q.shape}, {dq.shape}, '
                             f'{ddq.shape}')
        M = q.shape[0]
        l = self.pontoon_length_m
        th = np.cumsum(q[:, 1:], axis=1)                 # (M, N) rad
        c, s = np.cos(th), np.sin(th)
        y = np.empty((M, self.n_obs))
        ni = self._imu.size
        if ni:
            om = np.cumsum(dq[:, 1:], axis=1)            # (M, N) rad/s
            al = np.cumsum(ddq[:, 1:], axis=1)           # (M, N) rad/s^2
            om2 = om * om
            # node accelerations (exclusive prefix sums over the pontoons before k)
            ax_i = -l * (c * om2 + s * al)
            az_i = l * (s * om2 - c * al)
            ax = np.cumsum(ax_i, axis=1) - ax_i
            az = np.cumsum(az_i, axis=1) - az_i + ddq[:, :1]
            k = self._imu
            ck, sk, omk, alk = c[:, k], s[:, k], om[:, k], al[:, k]
            px, pz = self._p_imu
            rx = ck * px + sk * pz
            rz = -sk * px + ck * pz
            fx = ax[:, k] + alk * rz - om2[:, k] * rx
            fz = az[:, k] - alk * rx - om2[:, k] * rz + GRAVITY
            out = y[:, :3 * ni].reshape(M, ni, 3)
            out[:, :, 0] = ck * fx - sk * fz
            out[:, :, 1] = sk * fx + ck * fz
            out[:, :, 2] = omk
        if self._gnss.size:
            k = self._gnss
            zi = -l * s
            z_node = np.cumsum(zi, axis=1) - zi + q[:, :1]
            px, pz = self._p_gnss
            y[:, 3 * ni:] = z_node[:, k] - s[:, k] * px + c[:, k] * pz
        return y

    def one(self, q, dq, ddq) -> np.ndarray:
        """The readings (n_obs,) for a single state q, dq, ddq (n,)."""
        return self(np.asarray(q, dtype=float)[None], np.asarray(dq, dtype=float)[None],
                    np.asarray(ddq, dtype=float)[None])[0]


def observe(layout: SensorLayout, model, q, dq, ddq) -> Observation:
    """``Observation(y (M, n_obs), rows)`` of ``layout`` on ``model`` for q, dq, ddq (M, n).
    Build an :class:`ObservationOperator` once to observe many times."""
    op = ObservationOperator(layout, model)
    return Observation(op(q, dq, ddq), op.rows)


def observe_state(layout: SensorLayout, model, q, dq, ddq) -> Observation:
    """The single-state wrapper: q, dq, ddq (n,) give ``Observation(y (n_obs,), rows)``."""
    op = ObservationOperator(layout, model)
    return Observation(op.one(q, dq, ddq), op.rows)
