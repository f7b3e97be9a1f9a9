"""A ground-truth crossing and what the pontoon sensors read during it (pure, seeded).

:func:`truth_model` applies ``KEY=VALUE`` perturbations, keys the YAML paths of the
scenario (``bridge.hinge_play``, ``hydro.heave_damping_ratio``, ``vehicle.mass`` ...), to
a :class:`~floating_bridge_twin.core.model.BridgeModel`. :func:`run_truth` runs the
crossing as ``simulate`` does (t = 0, the unloaded equilibrium, the vehicle at
``vehicle.start_x`` at ``vehicle.speed``, fixed steps of ``solver.dt``): it *is*
``simulate``'s loop, with the sensor sampler as its per-step observer, so the history is
the one ``simulate --csv`` writes; it samples the sensors of a :class:`SensorLayout`:

- sample times: the steps nearest ``i / rate_hz`` (i = 1, 2, ...), the IMU at
  ``rate_hz``, the GNSS at ``gnss_rate_hz``; at each, the observation operator of
  :mod:`~floating_bridge_twin.analysis.estimation.sensors` on (q, dq, ddq) with
  ``ddq = (dq_after - dq_before) / dt`` of the step that ended there (hinge-stop impulses
  included);
- errors: a constant bias per sensor and axis drawn once from N(0, bias std), white
  Gaussian noise N(0, noise std) per reading, each message (an IMU's three rows, or a
  GNSS reading) lost with ``dropout_probability``, and a header stamp off the true sample
  time by N(0, timestamp_jitter_s) clipped to +-min(4 std, period / 4) (stamps stay
  increasing). Each error has its own random stream spawned from ``seed``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any, Callable, Mapping

import numpy as np
import yaml

from floating_bridge_twin.analysis.estimation.sensors import ObservationOperator, SensorLayout
from floating_bridge_twin.analysis.simulate import (SimulationResult, default_duration,
                                                    simulate)
from floating_bridge_twin.core.errors import ConfigError, InputError
from floating_bridge_twin.core.model import _SECTIONS, BridgeModel

__all__ = ['TRUTH_KEYS', 'parse_truth', 'truth_model', 'SensorReadings', 'TruthRun', 'run_truth']

#: Every ``section.key`` of the scenario YAML (the keys ``--truth`` accepts).
TRUTH_KEYS = tuple(f'{sec}.{key}' for sec, keys in _SECTIONS.items() for key in keys)
_ITEM_START = re.compile(r',\s*(?=[A-Za-z_]+\.[A-Za-z_]+\s*=)')


def parse_truth(text: str) -> dict[str, Any]:
    """``'bridge.hinge_play=0.047,vehicle.mass=65000'`` -> ``{key: value}``; values are
    read as YAML scalars or flow mappings (``null``, ``pinned``,
    ``{stiffness: 1e7, damping: 2e5}``); a comma splits items only before ``key=``."""
    out: dict[str, Any] = {}
    if not text or not text.strip():
        return out
    for item in _ITEM_START.split(text.strip()):
        key, sep, value = item.partition('=')
        key = key.strip()
        if not sep or not key:
            raise InputError(f'--truth item {item!r} is not KEY=VALUE (e.g. '
                             f'bridge.hinge_play=0.047)')
        if key not in TRUTH_KEYS:
            raise InputError(f'--truth: unknown key {key!r}; known: {", ".join(TRUTH_KEYS)}')
        if key in out:
            raise InputError(f'--truth: key {key!r} given twice')
        try:
            out[key] = yaml.safe_load(value) if value.strip() else None
        except yaml.YAMLError as err:
            raise InputError(f'--truth {key}: cannot read value {value!r} ({err})') from err
    return out


def truth_model(model: BridgeModel, truth: Mapping[str, Any] | str) -> BridgeModel:
    """``model`` with the ``section.key`` values of ``truth`` (a mapping or the
    ``--truth`` text) replaced; validated like a scenario file (ConfigError naming the key)."""
    items = parse_truth(truth) if isinstance(truth, str) else dict(truth)
    cfg = model.to_dict()
    for key, value in items.items():
        if key not in TRUTH_KEYS:
            raise InputError(f'truth: unknown key {key!r}; known: {", ".join(TRUTH_KEYS)}')
        sec, k = key.split('.', 1)
        cfg.setdefault(sec, {})[k] = value
    try:
        return BridgeModel.from_dict(cfg, source='--truth')
    except ConfigError as err:
        raise ConfigError(f'{err} (after --truth {", ".join(f"{k}={v}" for k, v in items.items())})'
                          ) from err


@dataclass(frozen=True)
class SensorReadings:
    """One sensor kind's readings: ``t_s`` (K,) true sample times (s from the run's
    start), ``stamp_s`` (K, S) header stamps (s, with jitter), ``value`` (K, S, c)
    readings with bias and noise (c = 3 for an IMU: accel x, accel z (m/s^2), gyro y
    (rad/s); c = 1 for a GNSS: z m), ``clean`` (K, S, c) the same without errors,
    ``valid`` (K, S) bool, False for a lost message; ``bias`` (S, c) the drawn biases;
    ``pontoons`` (S,) the sensors' pontoons."""

    t_s: np.ndarray
    stamp_s: np.ndarray
    value: np.ndarray
    clean: np.ndarray
    valid: np.ndarray
    bias: np.ndarray
    pontoons: tuple[int, ...]


@dataclass
class TruthRun:
    """The truth's history (``result``: the SimulationResult that ``write_csv`` writes),
    its model, the layout and the sensor readings (``imu``, ``gnss``: None without
    sensors of that kind), the seed and the wall time (s)."""

    model: BridgeModel
    layout: SensorLayout
    result: SimulationResult
    imu: SensorReadings | None
    gnss: SensorReadings | None
    seed: int
    wall_time_s: float


def _sample_steps(rate_hz: float, dt: float, n_steps: int) -> np.ndarray:
    """Step indices nearest i / rate_hz, i >= 1, within the run (int, increasing)."""
    n = int(math.floor(n_steps * dt * rate_hz + 1e-9))
    idx = np.rint(np.arange(1, n + 1) / rate_hz / dt).astype(np.int64)
    idx = idx[(idx >= 1) & (idx <= n_steps)]
    return np.unique(idx)


def _errors(clean: np.ndarray, t_s: np.ndarray, noise_std: np.ndarray, bias_std: np.ndarray,
            layout: SensorLayout, rate_hz: float, rngs) -> tuple:
    """Bias, noise, dropout and stamp jitter on clean (K, S, c) readings."""
    K, S, c = clean.shape
    bias = rngs[0].standard_normal((S, c)) * bias_std
    value = clean + bias + rngs[1].standard_normal((K, S, c)) * noise_std
    valid = rngs[2].random((K, S)) >= layout.dropout_probability
    sd = layout.timestamp_jitter_s
    jit = rngs[3].standard_normal((K, S)) * sd
    lim = min(4.0 * sd, 0.25 / rate_hz)
    stamp = t_s[:, None] + np.clip(jit, -lim, lim)
    return value, valid, stamp, bias


def run_truth(model: BridgeModel, layout: SensorLayout, *, seed: int = 0,
              duration_s: float | None = None,
              progress: Callable[[float], None] | None = None) -> TruthRun:
    """Run the truth crossing of ``model`` and sample ``layout``'s sensors (module doc).
    duration_s (s) defaults to the crossing time plus 5 s (``simulate``'s default);
    ``progress(dt_s)`` is told every ``simulate.PROGRESS_EVERY_STEPS`` steps how much simulated
    time (s) has passed since its last call (a progress bar).

    The crossing is :func:`~floating_bridge_twin.analysis.simulate.simulate`'s own loop
    (its Python loop, which the per-step observer needs; bit for bit the compiled one's):
    the sampler is its observer and keeps (q, dq, ddq) at the sample steps."""
    op = ObservationOperator(layout, model)
    v, x0 = model.vehicle_speed, model.vehicle_start_x
    if v <= 0.0:
        raise InputError(f'vehicle.speed must be > 0 m/s for a crossing, got {v!r} m/s')
    dur = default_duration(model, v, x0) if duration_s is None else float(duration_s)
    if not math.isfinite(dur) or not 0.0 < dur <= 86400.0:
        raise InputError(f'duration must be in (0, 86400] s, got {duration_s!r}')
    dt = model.dt
    n_steps = int(round(dur / dt))
    i_imu = _sample_steps(layout.rate_hz, dt, n_steps) if layout.imu_pontoons else np.zeros(0, int)
    i_gnss = (_sample_steps(layout.gnss_rate_hz, dt, n_steps) if layout.gnss_pontoons
              else np.zeros(0, int))
    sampler = _Sampler(np.union1d(i_imu, i_gnss), model.n_coordinates)
    result = simulate(model, duration_s=dur, progress=progress, observer=sampler)
    wanted, Q, DQ, DDQ = sampler.wanted, sampler.q, sampler.dq, sampler.ddq
    Y = op(Q, DQ, DDQ) if wanted.size else np.zeros((0, op.n_obs))
    streams = [np.random.default_rng(s) for s in np.random.SeedSequence(int(seed)).spawn(8)]
    noise, bias_sd = layout.noise_std(), layout.bias_std()
    imu = gnss = None
    if layout.imu_pontoons:
        rows = np.searchsorted(wanted, i_imu)
        S = len(layout.imu_pontoons)
        clean = Y[rows][:, layout.imu_slice].reshape(rows.size, S, 3)
        t = i_imu * dt
        value, valid, stamp, bias = _errors(clean, t, noise[:3], bias_sd[:3], layout,
                                            layout.rate_hz, streams[:4])
        imu = SensorReadings(t, stamp, value, clean, valid, bias, layout.imu_pontoons)
    if layout.gnss_pontoons:
        rows = np.searchsorted(wanted, i_gnss)
        S = len(layout.gnss_pontoons)
        clean = Y[rows][:, layout.gnss_slice].reshape(rows.size, S, 1)
        t = i_gnss * dt
        value, valid, stamp, bias = _errors(clean, t, noise[-1:], bias_sd[-1:], layout,
                                            layout.gnss_rate_hz, streams[4:])
        gnss = SensorReadings(t, stamp, value, clean, valid, bias, layout.gnss_pontoons)
    return TruthRun(model, layout, result, imu, gnss, int(seed),
                    float(result.summary['run']['wall_time_s']))


class _Sampler:
    """The sensor sampler as a :data:`~floating_bridge_twin.analysis.simulate.StepObserver`:
    keeps q, dq, ddq (K, n) at the steps ``wanted`` (K,) (increasing step indices)."""

    def __init__(self, wanted: np.ndarray, n: int):
        self.wanted = wanted
        self.q, self.dq, self.ddq = (np.empty((wanted.size, n)) for _ in range(3))
        self.j = 0

    def __call__(self, i: int, state, ddq: np.ndarray) -> None:
        j = self.j
        if j < self.wanted.size and self.wanted[j] == i:
            self.q[j], self.dq[j], self.ddq[j] = state.q, state.dq, ddq
            self.j = j + 1
