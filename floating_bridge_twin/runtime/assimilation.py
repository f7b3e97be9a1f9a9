"""Streaming assimilation for the node: sensor messages in, ensemble posterior out (ROS-free).

:class:`SensorAssimilator` is what the twin node runs when a ``sensors`` section is
configured (through :mod:`floating_bridge_twin.runtime.sensor_fusion`, which checks the
messages and runs it in the tick or in a child process: docs/estimation.md, "The node"). Messages are added as they arrive
(:meth:`add_imu`, :meth:`add_gnss`; stamps in s on the twin's time base) and binned into
sample slots by stamp, as :mod:`floating_bridge_twin.io.sensor_input` bins a bag's: slot i
of a kind is the stamp nearest ``i / rate``. :meth:`advance` to the clock time t then
forecasts the ensemble to, and analyses, every slot older than ``t - latency_s`` in time
order (``latency_s`` is how long a late message may still join its slot; the posterior
lags the clock by it), so that fed the same readings the stream gives exactly what the
offline ``run_estimator`` gives (``test/test_assimilation.py``).

Outputs (:meth:`snapshot`): the posterior mean and spread of the node displacements, the
chain coordinates of the mean (for poses and the deterministic warning), the vehicle
mass' mean and standard deviation, ``probability_exceed_warn`` (the fraction of members
whose deck uplift ahead of the vehicle is at least the warning level, by the wave
detector's own measure, :func:`floating_bridge_twin.analysis.detector.measure_deck`) and
the NIS statistics and excluded sensors for diagnostics.

Catch-up (:class:`CatchUp`): when the machine is slower than its data (the node's child
process needs more than 1 CPU s per s of data, e.g. on a loaded machine), each request
carries more data than the last and the posterior falls behind the clock. A request
whose backlog -- the data time from the posterior to its newest ready sample time, s --
exceeds :data:`CATCH_UP_ENTER_S` doubles the analysis interval (every ``analysis_every``
x 2, x 4 ... readings, at most :data:`CATCH_UP_MAX_GAP_S` apart; rows with a GNSS height
are analysed still); one whose backlog is under :data:`CATCH_UP_LEAVE_S` halves it
again, down to the configured ``analysis_every``. The decision uses only the request's
stamps, never wall time: the inline path and the child give the same posterior for the
same requests, and a request without backlog is analysed exactly as without catch-up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from floating_bridge_twin.analysis.detector import members_uplift_ahead
from floating_bridge_twin.analysis.estimation.enkf import OBS_REASONS, OBS_USED
from floating_bridge_twin.analysis.estimation.estimator import EstimatorSettings, TwinEstimator
from floating_bridge_twin.core.errors import InputError

__all__ = ['SensorAssimilator', 'AssimilationSnapshot', 'CatchUp', 'CATCH_UP_ENTER_S',
           'CATCH_UP_LEAVE_S', 'CATCH_UP_MAX_GAP_S']

#: A request with more backlog than this (s of data from the posterior to its newest
#: reading) thins the analyses. The node's child gets in each request the data that came
#: while it ran the previous one, so the posterior lags by about twice the backlog: at
#: 0.4 s, 2 x 0.4 + the 0.02 s latency window stays under the 1 s after which the node
#: stops publishing the posterior (sensor_fusion.MAX_POSTERIOR_LAG_S). A child keeping
#: up sees 0.01-0.1 s.
CATCH_UP_ENTER_S = 0.4
#: A request with less backlog than this (s) returns one step towards the configured
#: rate (hysteresis: between the two bounds the interval is held).
CATCH_UP_LEAVE_S = 0.1
#: The longest interval between analyses catch-up makes (s): at 0.2 s (every 20th
#: reading at 100 Hz) the analyses are under 10 % of the filter's CPU (the forecast is
#: the rest), so longer intervals gain no speed, and they cost accuracy: the
#: model_error+20 study's unmeasured RMS is 0.27 of the open loop's at 0.2 s, 0.41 at
#: 0.4 s, 0.69 at 0.8 s (benchmarks/README.md, bench_catch_up.py).
CATCH_UP_MAX_GAP_S = 0.2


class CatchUp:
    """The catch-up policy (mutable; module doc): ``every`` (readings) is
    ``analysis_every * 2**level``, level 0..``max_level`` (the largest with ``every`` /
    ``rate_hz`` <= CATCH_UP_MAX_GAP_S); :meth:`update` with each request's backlog (s).
    ``enabled`` False: always the configured rate."""

    def __init__(self, analysis_every: int, rate_hz: float, enabled: bool = True):
        if not isinstance(enabled, bool):
            raise InputError(f'catch_up must be True or False, got {enabled!r}')
        self.base, self.enabled = int(analysis_every), enabled
        self.level = self.max_level = 0
        while self.base * 2 ** (self.max_level + 1) <= CATCH_UP_MAX_GAP_S * rate_hz + 1e-9:
            self.max_level += 1

    @property
    def every(self) -> int:
        """Analyse every so many readings now."""
        return self.base * 2 ** self.level

    def update(self, backlog_s: float) -> int:
        """A request with ``backlog_s`` (s) of data behind its newest reading: one level
        up above CATCH_UP_ENTER_S, one down under CATCH_UP_LEAVE_S; returns ``every``."""
        if self.enabled:
            if backlog_s > CATCH_UP_ENTER_S:
                self.level = min(self.level + 1, self.max_level)
            elif backlog_s < CATCH_UP_LEAVE_S:
                self.level = max(self.level - 1, 0)
        return self.every


@dataclass(frozen=True)
class AssimilationSnapshot:
    """The ensemble at time t (s): node displacements ``mean_m``, ``std_m`` (N+1,) m;
    ``q_mean`` (n,) chain coordinates of the mean; ``stop_side`` (N-1,) int8 the stops
    the hinges of most members are held at (+1 upper, -1 lower, 0 none: the detector's
    ``hinges_at_stops`` for the mean); ``mass_kg``, ``mass_std_kg``;
    ``probability_exceed_warn`` (0..1); ``nis``, ``nis_dof`` of the last analysis and
    ``nis_ratio`` (sum NIS / sum dof so far); ``excluded`` row name -> reason at the last
    analysis; ``analyses`` so far; ``analysis_every`` (readings) the catch-up's interval
    now and ``thinned`` the analyses it left out so far (:class:`CatchUp`)."""

    t: float
    mean_m: np.ndarray
    std_m: np.ndarray
    q_mean: np.ndarray
    stop_side: np.ndarray
    mass_kg: float
    mass_std_kg: float
    probability_exceed_warn: float
    nis: float
    nis_dof: int
    nis_ratio: float
    excluded: dict
    analyses: int
    analysis_every: int
    thinned: int


class SensorAssimilator:
    """The node's ensemble twin (mutable; module doc). model, layout as
    :class:`TwinEstimator`; vehicle_x_m, vehicle_speed_m_s: the vehicle at t = 0 (m, m/s);
    latency_s (s, >= 0): how long a slot waits for late messages; warn_m (m) and
    lookahead_m (m): the wave warning's level and window; catch_up: thin the analyses
    of a request with a backlog (:class:`CatchUp`; False: always ``analysis_every``)."""

    def __init__(self, model, layout, settings: EstimatorSettings | None = None, *,
                 vehicle_x_m: float | None = None, vehicle_speed_m_s: float | None = None,
                 latency_s: float = 0.02, warn_m: float = 0.05, lookahead_m: float = 30.0,
                 catch_up: bool = True):
        if not (math.isfinite(latency_s) and latency_s >= 0):
            raise InputError(f'latency_s must be >= 0 s, got {latency_s!r} s')
        self.est = TwinEstimator(model, layout, settings, vehicle_x_m=vehicle_x_m,
                                 vehicle_speed_m_s=vehicle_speed_m_s)
        self.catch_up = CatchUp(self.est.settings.analysis_every, layout.rate_hz, catch_up)
        self.thinned = 0                  # analyses the catch-up left out
        self.model, self.layout = model, layout
        self.latency_s, self.warn_m, self.lookahead_m = latency_s, warn_m, lookahead_m
        self._slots: dict[tuple[str, int], np.ndarray] = {}
        self._imu_col = {k: layout.imu_slice.start + 3 * j
                         for j, k in enumerate(layout.imu_pontoons)}
        self._gnss_col = {k: layout.gnss_slice.start + j
                          for j, k in enumerate(layout.gnss_pontoons)}
        self._done_t = -math.inf
        self._next_imu = 1
        self._count = 0
        self._last = None
        self._p_exceed = None
        self.rejected = 0

    # ------------------------------------------------------------------ input
    def _slot(self, kind: str, stamp_s: float, rate: float) -> np.ndarray | None:
        i = int(round(stamp_s * rate))
        t = i / rate
        if not math.isfinite(stamp_s) or t <= self._done_t or i < 0:
            self.rejected += 1            # too late (its slot is analysed) or bad stamp
            return None
        key = (kind, i)
        row = self._slots.get(key)
        if row is None:
            row = self._slots[key] = np.full(self.layout.n_obs, np.nan)
        return row

    def add_imu(self, stamp_s: float, pontoon: int, accel_x: float, accel_z: float,
                gyro_y: float) -> bool:
        """One IMU message (stamp s, pontoon k, m/s^2, m/s^2, rad/s); False if not taken
        (not a configured IMU, a stamp whose slot is analysed, a non-finite value)."""
        col = self._imu_col.get(int(pontoon))
        vals = (accel_x, accel_z, gyro_y)
        if col is None or not all(math.isfinite(v) for v in vals):
            self.rejected += 1
            return False
        row = self._slot('imu', stamp_s, self.layout.rate_hz)
        if row is None:
            return False
        row[col:col + 3] = vals
        return True

    def add_gnss(self, stamp_s: float, x_m: float, z_m: float) -> bool:
        """One GNSS fix (stamp s, deck x m naming the pontoon, height z m); False if not
        taken."""
        if not (math.isfinite(x_m) and math.isfinite(z_m)):
            self.rejected += 1
            return False
        col = self._gnss_col.get(int(math.floor(x_m / self.model.pontoon_length)))
        if col is None:
            self.rejected += 1
            return False
        row = self._slot('gnss', stamp_s, self.layout.gnss_rate_hz)
        if row is None:
            return False
        row[col] = z_m
        return True

    # ------------------------------------------------------------------ stepping
    def advance(self, t_s: float, vehicle) -> int:
        """Analyse every slot older than ``t_s - latency_s`` (s) in time order, the vehicle
        from ``vehicle(t) -> (x m, speed m/s)``; returns the analyses made."""
        horizon = t_s - self.latency_s
        if self.layout.imu_pontoons:
            # every IMU sample time gets its analysis, even if all its messages are lost
            # (a missing reading is news too: stale and dead sensors, the random walks)
            rate = self.layout.rate_hz
            for i in range(self._next_imu, int(math.floor(horizon * rate + 1e-9)) + 1):
                self._slots.setdefault(('imu', i), np.full(self.layout.n_obs, np.nan))
                self._next_imu = i + 1
        ready = {}
        for (kind, i), row in list(self._slots.items()):
            rate = self.layout.rate_hz if kind == 'imu' else self.layout.gnss_rate_hz
            t = i / rate
            if t <= horizon:
                key = round(t * 1e9)
                merged = ready.get(key)
                ready[key] = row if merged is None else np.where(np.isnan(merged), row, merged)
                del self._slots[(kind, i)]
        n = 0
        est = self.est
        keys = sorted(ready)
        # the backlog this request brings: its data time from the posterior on (s)
        every = self.catch_up.update(keys[-1] * 1e-9 - est.t) if keys else self.catch_up.every
        for key in keys:
            t = key * 1e-9
            x, v = vehicle(float(est.t))
            est.forecast_to(t, vehicle_x_m=x, vehicle_speed_m_s=v)
            row = ready[key]
            if est.analysis_due(self._count, row, every):
                self._last = est.assimilate(row)
                n += 1
            elif est.analysis_due(self._count, row):
                # left out by the catch-up: its sensors count as seen (not stale) as if
                # analysed (every is a multiple of analysis_every: the rest is unchanged)
                est.mark_seen(row)
                self.thinned += 1
            self._count += 1
            self._done_t = t
        return n

    # ------------------------------------------------------------------ output
    def snapshot(self, vehicle_x_m: float, probability: bool = True) -> AssimilationSnapshot:
        """The posterior now (module doc); ``vehicle_x_m`` (m) places the warning window.
        ``probability`` False reuses the last ``probability_exceed_warn`` (the M detector
        measures are most of a snapshot's cost: the node recomputes it after analyses)."""
        est = self.est
        post = est.posterior()
        u = post.members_m                        # est.node_state()'s heights, as computed
        play = est._engine_play[:1] if self.model.has_stops else None   # member 0's, as before
        q_mean = est.coordinates_of(u.mean(axis=0)[None], play)[0]
        if probability or self._p_exceed is None:
            # every member's measure_deck uplift, in one pass (bit for bit; test_assimilation)
            up = members_uplift_ahead(self.model, est.ens.q, vehicle_x_m, self.lookahead_m)
            self._p_exceed = int(np.count_nonzero(up >= self.warn_m)) / est.M
        side = est.ens.stop_side.astype(float).mean(axis=0)
        stop_side = np.where(side > 0.5, 1, np.where(side < -0.5, -1, 0)).astype(np.int8)
        an = self._last
        excluded = {} if an is None else {
            self.layout.rows[j].name: OBS_REASONS[int(s)] for j, s in enumerate(an.status)
            if s != OBS_USED}
        return AssimilationSnapshot(
            post.t, post.mean_m, post.std_m, q_mean, stop_side, float(post.params_mean[0]),
            float(post.params_std[0]), self._p_exceed,
            math.nan if an is None else an.nis, 0 if an is None else an.dof,
            est.nis.ratio(), excluded, est.nis.count, self.catch_up.every, self.thinned)
