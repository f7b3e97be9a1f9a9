"""The twin estimator: the fast engine over an ensemble, corrected by the pontoon sensors.

Forecast: M members of the bridge, each with its own state, vehicle mass and slowly varying
parameters, advanced together by :func:`floating_bridge_twin.core.engines.ensemble.step_ensemble`
(one compiled call per step of ``solver.dt``) to each observation time; the IMU's
acceleration is the mean acceleration of the step just taken, ``(dq_after - dq_before) / dt``,
the same definition the truth runs and the sensor model use
(:mod:`~floating_bridge_twin.analysis.estimation.sensors`).

Analysis: the local ETKF of :mod:`~floating_bridge_twin.analysis.estimation.enkf` on the
vector, per member (n_a = 2 (N + 1) + 4):

    [u_0..u_N       node heights above the unloaded equilibrium (m), at node j
     w_0..w_N       node vertical velocities (m/s), at node j
     ln m_v         vehicle mass (kg), at the vehicle's place x_v / l
     ln alpha0      hinge play (rad), global
     ln s_d         damping scale (both damping ratios), global
     ln s_a]        added-mass scale (both coefficients), global

Locations are in pontoons along the chain (node j at j, pontoon k's sensors at k + 1/2).
Node heights, not the coordinates ``(z1, th1, a2..aN)``, are analysed: a node height is
local (an IMU's tilt and acceleration depend on the two nodes of its pontoon), while z1 and
th1 move the whole chain, so localising them would cut correlations the physics has. The
map is exact both ways (``z_{k+1} = z_k - l sin th_k``, ``w_{k+1} = w_k - l cos th_k om_k``);
after the analysis a member whose relative hinge angles exceed its play (a hinge cannot be
past its stop) is moved to the nearest state, in the node heights, that respects them
(:meth:`TwinEstimator._project_heights`, bounded least squares,
:mod:`~floating_bridge_twin.analysis.estimation.projection`): clipping the angles alone
rotates the whole chain beyond the hinge, and that made 0.1-1 m of spread per analysis
under model error (docs/estimation.md). The vehicle mass is localised at the vehicle, so before it
drives on (and far from it) the sensors do not change it through sampling noise. The
positive parameters are analysed as logarithms (log-normal priors, positive members) and
walk randomly between analyses (``ln p += N(0, walk^2 dt)``); the members' engine
parameters are rebuilt from them every ``param_refresh_s`` (:func:`member_params`; 0, the
default: at every analysis, so the play a member's hinges are held to is the play its
engine steps with).

Sensor health: a sensor with no reading for ``stale_after_s`` (at least 1.5 of its sample
periods) is reported stale, for ``dead_after_s`` dead (:data:`~floating_bridge_twin.analysis.estimation.enkf.OBS_STALE`,
``OBS_DEAD``); an outlier is gated by the filter.

The vehicle's position and speed come from outside (the vehicle topics) and are the same
for every member.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from floating_bridge_twin.analysis.estimation.enkf import (OBS_DEAD, OBS_STALE, Analysis,
                                                           FilterSettings, NisMonitor,
                                                           ObsErrorEstimator, analyse)
from floating_bridge_twin.analysis.estimation.projection import bounded_lstsq_batch
from floating_bridge_twin.analysis.estimation.sensors import ObservationOperator, SensorLayout
from floating_bridge_twin.analysis.estimation.forecast_water import choose_forecast
from floating_bridge_twin.core.engines.ensemble import raise_failed
from floating_bridge_twin.core.ensemble import EnsembleState
from floating_bridge_twin.core.errors import InputError
from floating_bridge_twin.core.state import equilibrium_node_height, equilibrium_state
from floating_bridge_twin.core.vehicle import VM, VV, VX

__all__ = ['EstimatorSettings', 'TwinEstimator', 'Posterior', 'PARAMETERS']

#: The augmented parameters, in the order of the analysis vector's tail.
PARAMETERS = ('vehicle_mass_kg', 'hinge_play_rad', 'damping_scale', 'added_mass_scale')


@dataclass(frozen=True)
class EstimatorSettings:
    """The estimator's tuning (immutable; defaults as validated in docs/estimation.md).

    members: M (>= 2); seed: the random streams (initial members, random walks);
    filter: the LETKF settings; mass_prior_kg: prior mean of the vehicle mass (kg; None:
    the model's ``vehicle.mass``); ``*_prior_rel``: prior standard deviation of each
    parameter's logarithm (about a relative standard deviation); ``*_walk``: its random
    walk (1/sqrt(s)); state_spread_m: initial spread of the node heights (m);
    velocity_noise_m_s: additive noise on the node velocities at each analysis (m/s per
    sqrt(s)), the model error the parameters do not cover; param_spread_floor: the least
    spread of each log-parameter, as a fraction of its prior's; param_refresh_s (s, >= 0;
    0: at every analysis);
    stale_after_s, dead_after_s (s): sensor health thresholds; analysis_every: analyse
    every so many sample times (the others are forecast only: consecutive IMU readings
    share their representation error, and analysing each over-counts it); accel_window: the predicted
    IMU acceleration is the mean over the last step (``step``, the sensor model's own
    definition) or over the interval since the last analysis (``interval``: a hinge stop's
    impulse, one step of ``solver.dt`` long, then does not dominate the members' spread;
    the instant truth differs from it by a representation error, ``accel_repr_m_s2``
    (m/s^2) added in quadrature to the accelerometer noise); gyro_repr_rad_s (rad/s): the
    same for the gyros (the model error a wrong play or damping makes in the pitch rates).
    adaptive_r: replace the prescribed observation-error variances, per component, by
    Desroziers et al.'s (2005) estimate from the filter's own residuals
    (:class:`~floating_bridge_twin.analysis.estimation.enkf.ObsErrorEstimator`, memory
    ``adaptive_r_memory`` analyses), between the sensor noise plus ``adaptive_r_floor``^2
    times the representation variance and the prescribed variance;
    mass_floor_decay_s (s): the mass's spread floor decays as exp(-(t - t_entry) / tau)
    from the vehicle's entry (inf: held; before the entry it is held). docs/estimation.md
    "Calibrating the spread" gives what each did.
    """

    members: int = 32
    seed: int = 0
    filter: FilterSettings = field(default_factory=lambda: FilterSettings(
        inflation=1.0, rtps=0.5, localisation_pontoons=4.0, gate_sigma=6.0))
    mass_prior_kg: float | None = None
    mass_prior_rel: float = 0.35
    mass_walk: float = 0.01
    play_prior_rel: float = 0.4
    play_walk: float = 0.01
    damping_prior_rel: float = 0.5
    damping_walk: float = 0.01
    added_mass_prior_rel: float = 0.2
    added_mass_walk: float = 0.005
    state_spread_m: float = 0.002
    velocity_noise_m_s: float = 0.005
    param_refresh_s: float = 0.0
    stale_after_s: float = 0.1
    dead_after_s: float = 1.0
    accel_window: str = 'interval'
    param_spread_floor: float = 0.15
    analysis_every: int = 5
    accel_repr_m_s2: float = 0.5
    gyro_repr_rad_s: float = 0.01
    adaptive_r: bool = False
    adaptive_r_memory: float = 50.0
    adaptive_r_floor: float = 0.0
    mass_floor_decay_s: float = 5.0

    def __post_init__(self):
        if isinstance(self.members, bool) or not isinstance(self.members, int) \
                or self.members < 2:
            raise InputError(f'members must be an integer >= 2, got {self.members!r}')
        if self.mass_prior_kg is not None and not (math.isfinite(self.mass_prior_kg)
                                                   and self.mass_prior_kg > 0):
            raise InputError(f'mass_prior_kg must be > 0 kg, got {self.mass_prior_kg!r} kg')
        for name in ('mass_prior_rel', 'mass_walk', 'play_prior_rel', 'play_walk',
                     'damping_prior_rel', 'damping_walk', 'added_mass_prior_rel',
                     'added_mass_walk', 'state_spread_m', 'velocity_noise_m_s',
                     'accel_repr_m_s2', 'gyro_repr_rad_s', 'param_spread_floor',
                     'adaptive_r_floor'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise InputError(f'{name} must be a finite number >= 0, got {v!r}')
        if isinstance(self.analysis_every, bool) or not isinstance(self.analysis_every, int) \
                or self.analysis_every < 1:
            raise InputError(f'analysis_every must be an integer >= 1 (readings), got '
                             f'{self.analysis_every!r}')
        if self.accel_window not in ('step', 'interval'):
            raise InputError(f"accel_window must be 'step' or 'interval', got "
                             f"{self.accel_window!r}")
        if not (isinstance(self.param_refresh_s, (int, float))
                and math.isfinite(self.param_refresh_s) and self.param_refresh_s >= 0):
            raise InputError(f'param_refresh_s must be >= 0 s, got {self.param_refresh_s!r} s')
        if not isinstance(self.adaptive_r, bool):
            raise InputError(f'adaptive_r must be True or False, got {self.adaptive_r!r}')
        if not (isinstance(self.adaptive_r_memory, (int, float))
                and math.isfinite(self.adaptive_r_memory) and self.adaptive_r_memory >= 1):
            raise InputError(f'adaptive_r_memory must be >= 1 (analyses), got '
                             f'{self.adaptive_r_memory!r}')
        for name in ('mass_floor_decay_s', 'stale_after_s', 'dead_after_s'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and not math.isnan(v) and v > 0
                    and (math.isfinite(v) or name.endswith('decay_s'))):
                raise InputError(f'{name} must be > 0 s, got {v!r} s')


@dataclass(frozen=True)
class Posterior:
    """The ensemble's summary at time t (s): node displacements ``mean_m``, ``std_m``
    (N+1,) m; ``params_mean``, ``params_std`` (4,) in :data:`PARAMETERS` order and units;
    ``members_m`` (M, N+1) every member's node displacements."""

    t: float
    mean_m: np.ndarray
    std_m: np.ndarray
    params_mean: np.ndarray
    params_std: np.ndarray
    members_m: np.ndarray


class TwinEstimator:
    """The ensemble twin (mutable): :meth:`forecast_to` then :meth:`assimilate`, repeated.

    model: the bridge (``solver.engine: fast``); forecast_water, realtime: the members'
    water (:func:`forecast_water.choose_forecast`; ``forecast_water`` the one-line
    description, ``model`` the model the members step); layout: its
    sensors; vehicle_x_m, vehicle_speed_m_s: the vehicle at t = 0 (m, m/s; default the
    model's ``vehicle.start_x``, ``vehicle.speed``). Every member starts in the unloaded
    equilibrium at t = 0, as ``simulate`` and the truth runs do.
    """

    def __init__(self, model, layout: SensorLayout, settings: EstimatorSettings | None = None,
                 *, vehicle_x_m: float | None = None, vehicle_speed_m_s: float | None = None,
                 forecast_water: str = 'auto', realtime: bool = True):
        # the members' water (forecast_water.choose_forecast): the configured coefficient
        # model, or under bem the bem ensemble (offline) or a fitted coefficient surrogate
        self.forecast = choose_forecast(model, forecast_water, realtime=realtime)
        self.forecast_water = self.forecast.line
        self.model = model = self.forecast.model
        self.settings = s = settings or EstimatorSettings()
        self.op = ObservationOperator(layout, model)
        self.layout = layout
        M = s.members
        self.M, self.N = M, model.pontoons
        self.l = float(model.pontoon_length)
        self.dt = float(model.dt)
        self.z_eq = equilibrium_node_height(model)
        self._rng = np.random.default_rng(np.random.SeedSequence(int(s.seed)))
        st = equilibrium_state(model, vehicle_x=vehicle_x_m, vehicle_speed=vehicle_speed_m_s)
        self.ens = EnsembleState.from_states([st] * M, model)
        mass0 = model.vehicle_mass if s.mass_prior_kg is None else s.mass_prior_kg
        play0 = model.hinge_play if model.has_stops else math.nan
        prior = np.array([mass0, play0, 1.0, 1.0])
        rel = np.array([s.mass_prior_rel, s.play_prior_rel, s.damping_prior_rel,
                        s.added_mass_prior_rel])
        self._prior_rel = rel * np.array([True, model.has_stops, True, True])
        self._walk = np.array([s.mass_walk, s.play_walk, s.damping_walk, s.added_mass_walk])
        self._estimated = np.array([True, model.has_stops, self.forecast.estimates_damping,
                                    self.forecast.estimates_added_mass])
        self._prior_rel *= self._estimated
        lnp = np.log(np.where(np.isfinite(prior), prior, 1.0))
        self.log_params = lnp[None, :] + self._rng.standard_normal((M, 4)) * rel * self._estimated
        u = self._rng.standard_normal((M, self.N + 1)) * s.state_spread_m
        self.t = 0.0
        self._t_params = -math.inf
        self._t_analysis = 0.0
        self._refresh_params()
        self._set_nodes(u, np.zeros_like(u))
        self.ens.vehicles[:, 0, VM] = np.exp(self.log_params[:, 0])
        self.ddq = np.zeros_like(self.ens.dq)
        self.nis = NisMonitor()
        n_sensors = len(layout.imu_pontoons) + len(layout.gnss_pontoons)
        self._last_seen = np.zeros(n_sensors)
        self._row_sensor = np.array([i // 3 for i in range(3 * len(layout.imu_pontoons))]
                                    + [len(layout.imu_pontoons) + g
                                       for g in range(len(layout.gnss_pontoons))], dtype=int)
        # a sensor is not stale between its own samples (1.5 periods: GNSS at 10 Hz)
        self._period = np.array([1.5 / (layout.rate_hz if r.kind == 'imu' else layout.gnss_rate_hz)
                                 for r in layout.rows])
        self.obs_loc = np.array([r.pontoon + 0.5 for r in layout.rows])
        accel = np.array([r.component.startswith('linear_acceleration') for r in layout.rows])
        gyro = np.array([r.component.startswith('angular_velocity') for r in layout.rows])
        self.r_nominal = (self.op.noise_std ** 2 + np.where(accel, s.accel_repr_m_s2 ** 2, 0.0)
                          + np.where(gyro, s.gyro_repr_rad_s ** 2, 0.0))
        self.r = self.r_nominal.copy()
        # the observation classes of the adaptive R: one per component (accelerometer x,
        # accelerometer z, gyro, GNSS), bounded to [sensor noise^2, prescribed r]
        names = [r.component for r in layout.rows]
        kinds = sorted(set(names))
        self.obs_class = np.array([kinds.index(c) for c in names], dtype=int)
        # the least: the sensor noise plus adaptive_r_floor^2 of the representation error
        lo_row = (self.op.noise_std ** 2
                  + s.adaptive_r_floor ** 2 * (self.r_nominal - self.op.noise_std ** 2))
        lo = np.array([np.min(lo_row[self.obs_class == c]) for c in range(len(kinds))])
        hi = np.array([np.max(self.r_nominal[self.obs_class == c]) for c in range(len(kinds))])
        per = np.bincount(self.obs_class)
        self.r_estimator = ObsErrorEstimator(self.obs_class, memory=s.adaptive_r_memory,
                                             min_count=10.0 * per.max(), lower=lo, upper=hi)
        self._t_entry = math.nan

    # ------------------------------------------------------------------ coordinates
    def node_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Node displacements u (M, N+1) m and vertical velocities w (M, N+1) m/s."""
        q, dq, l = self.ens.q, self.ens.dq, self.l
        th = np.cumsum(q[:, 1:], axis=1)
        om = np.cumsum(dq[:, 1:], axis=1)
        z = np.concatenate([q[:, :1], q[:, :1] - l * np.cumsum(np.sin(th), axis=1)], axis=1)
        w = np.concatenate([dq[:, :1], dq[:, :1] - l * np.cumsum(np.cos(th) * om, axis=1)],
                           axis=1)
        return z - self.z_eq, w

    def _rates(self, dq) -> np.ndarray:
        """(w_0 m/s, om_0..om_{N-1} rad/s) (M, N+1) of rates dq (M, n)."""
        return np.concatenate([dq[:, :1], np.cumsum(dq[:, 1:], axis=1)], axis=1)

    @staticmethod
    def _dq_of(rates) -> np.ndarray:
        """dq (M, n) of (w_0, om_0..om_{N-1}) (M, N+1): the inverse of :meth:`_rates`."""
        dq = np.empty_like(rates)
        dq[:, :2] = rates[:, :2]
        dq[:, 2:] = np.diff(rates[:, 1:], axis=1)
        return dq

    def _set_nodes(self, u, rates):
        """Members' q from node displacements u (M, N+1) m (:meth:`coordinates_of`, with
        each member's engine play) and dq from the rates (w_0, om_k) (M, N+1)."""
        self.ens.q[:] = self.coordinates_of(u, self._engine_play if self.model.has_stops
                                            else None)
        self.ens.dq[:] = self._dq_of(rates)

    def coordinates_of(self, u, play):
        """Coordinates q (R, n) of node displacements u (R, N+1) m: the exact inverse of the
        heights of :meth:`node_state`, a row whose relative angles pass its play (R,) rad
        moved by :meth:`_project_heights` and clipped (``play`` None: no stops)."""
        l = self.l
        z = u + self.z_eq
        th = np.arcsin(np.clip(-(z[:, 1:] - z[:, :-1]) / l, -0.999, 0.999))
        q = np.empty_like(z)
        q[:, 0] = z[:, 0]
        q[:, 1] = th[:, 0]
        q[:, 2:] = np.diff(th, axis=1)
        if play is not None:
            # the play the engine steps with (not the analysed log-parameter, which reaches
            # the engine only at the next refresh): a hinge past its engine stop is hit by
            # a spurious impulse at the next step
            out = np.flatnonzero(np.any(np.abs(q[:, 2:]) > play[:, None], axis=1))
            if out.size:
                q[out] = self._project_rows(q[out], play[out])
            q[:, 2:] = np.clip(q[:, 2:], -play[:, None], play[:, None])
        return q

    def _project_heights(self, q, play):
        """The coordinates q (n,) moved to the nearest state (in the node heights, least
        squares, linearised at q) whose relative hinge angles are within +-play (rad).

        Clipping an angle alone would move every node beyond that hinge by up to
        ``l * excess`` (a rigid rotation of the rest of the chain): 0.1-1 m of spread
        made by one analysis in the model-error experiments of docs/estimation.md. The
        projection instead spreads the correction over the unbounded z1, th1 and the free
        hinges, moving the analysed heights as little as the stops allow. One row of
        :meth:`_project_rows`."""
        return self._project_rows(np.asarray(q, dtype=float)[None], np.array([play]))[0]

    def _project_rows(self, q, play):
        """:meth:`_project_heights` of R members at once: q (R, n), play (R,) rad; the R
        bounded least squares in one :func:`projection.bounded_lstsq_batch` (the active-set
        solve of scipy's BVLS problem, to round-off; 1 ms per member in ``lsq_linear``)."""
        l, N = self.l, self.N
        R, n = q.shape
        th = np.cumsum(q[:, 1:], axis=1)                        # (R, N) pontoon pitch
        # J[j, m] = dz_j / dq_m: z_j = z1 - l sum_{k<j} sin th_k, th_k = th1 + sum a_{2..k+1};
        c = np.cos(th)
        dth = np.tril(np.ones((N, N)))                           # dth_k / dq_{m+1}
        J = np.zeros((R, N + 1, n))
        J[:, :, 0] = 1.0
        J[:, 1:, 1:] = -l * np.cumsum(c[:, :, None] * dth[None], axis=1)
        inf = np.full((R, 2), np.inf)
        lo = np.concatenate([-inf, -play[:, None] - q[:, 2:]], axis=1)
        hi = np.concatenate([inf, play[:, None] - q[:, 2:]], axis=1)
        return q + bounded_lstsq_batch(J, np.zeros((R, N + 1)), lo, hi)

    def _floor_spread(self, lp):
        """Members' log-parameters (M, 4) with each spread held at least
        ``param_spread_floor`` times its prior's (perturbations scaled up, mean kept): the
        parameters are observed by every sensor at every analysis, and without a floor
        their spread collapses long before their error does."""
        s = self.settings
        floor = s.param_spread_floor * self._prior_rel
        # the mass's floor decays from the vehicle's entry (before it, nothing observes it)
        t_mass = self.t - self._t_entry if math.isfinite(self._t_entry) else 0.0
        floor = floor * np.array([math.exp(-t_mass / s.mass_floor_decay_s), 1.0, 1.0, 1.0])
        mean = lp.mean(axis=0)
        dev = lp - mean
        sd = dev.std(axis=0, ddof=1)
        scale = np.where((sd > 0) & (sd < floor), floor / np.where(sd > 0, sd, 1.0), 1.0)
        return mean + dev * scale

    def _refresh_params(self):
        p = np.exp(self.log_params)
        kw = {'damping_scale': np.clip(p[:, 2], 1e-3, 1e3),
              'added_mass_scale': np.clip(p[:, 3], 1e-3, 1e3)}
        if self.model.has_stops:
            kw['hinge_play_m'] = self._engine_play = np.clip(p[:, 1], 1e-5, math.pi / 4)
        self.par = self.forecast.member_params(self.M, **kw)
        self._t_params = self.t

    # ------------------------------------------------------------------ forecast
    def forecast_to(self, t_s: float, *, vehicle_x_m: float | None = None,
                    vehicle_speed_m_s: float | None = None) -> int:
        """Step every member to the step nearest ``t_s`` (s from the start); the vehicle,
        if given, is placed at x (m) with speed (m/s) first. Returns the steps taken."""
        if not math.isfinite(t_s):
            raise InputError(f't_s must be finite (s), got {t_s!r}')
        if vehicle_x_m is not None:
            self.ens.vehicles[:, 0, VX] = float(vehicle_x_m)
        if vehicle_speed_m_s is not None:
            self.ens.vehicles[:, 0, VV] = float(vehicle_speed_m_s)
        n = int(round((t_s - self.t) / self.dt))
        dq0 = self.ens.dq.copy()
        for _ in range(n):
            if self.settings.accel_window == 'step':
                dq0 = self.ens.dq.copy()
            status = self.forecast.step(self.ens, self.dt, self.par)
            if status.any():         # (raise_failed's own checks cost ~5 % of a step)
                raise_failed(status, self.ens)
            self.t += self.dt
        if n > 0:
            span = self.dt if self.settings.accel_window == 'step' else n * self.dt
            self.ddq = (self.ens.dq - dq0) / span
        return max(n, 0)

    # ------------------------------------------------------------------ analysis
    def analysis_due(self, count: int, y, every: int | None = None) -> bool:
        """Whether the reading row y (n_obs,) at sample count ``count`` (0-based, every
        sample time counted) is analysed: every ``every``-th (default ``analysis_every``;
        the node's catch-up passes a multiple of it, runtime/assimilation.py), and any row
        that carries a GNSS height (GNSS comes at a few Hz, off the IMU analysis slots,
        and is the only direct height measurement: forecasting past it would discard it)."""
        if count % (self.settings.analysis_every if every is None else every) == 0:
            return True
        g = self.layout.gnss_slice
        return g.stop > g.start and bool(np.isfinite(np.asarray(y, dtype=float)[g]).any())

    def mark_seen(self, y) -> np.ndarray:
        """The sensors with a reading in y (n_obs,) are seen now (their stale and dead age
        restarts), without an analysis: :meth:`assimilate` does it, and the node's
        catch-up for a row it does not analyse (a sensor is not stale because the filter
        did not look). Returns the rows with a reading (n_obs,) bool."""
        seen = np.isfinite(np.asarray(y, dtype=float))
        self._last_seen[np.unique(self._row_sensor[seen])] = self.t
        return seen

    def predicted(self) -> np.ndarray:
        """The observation operator on every member now: (M, n_obs)."""
        return self.op(self.ens.q, self.ens.dq, self.ddq)

    def assimilate(self, y) -> Analysis:
        """Analyse the readings y (n_obs,) (rows as ``layout.rows``; NaN: no reading)
        taken now; returns the filter's :class:`Analysis` (also added to ``nis``)."""
        s = self.settings
        y = np.asarray(y, dtype=float)
        if y.shape != (self.op.n_obs,):
            raise InputError(f'y must have shape ({self.op.n_obs},) (one value per sensor '
                             f'row), got {y.shape}')
        seen = self.mark_seen(y)
        age = self.t - self._last_seen[self._row_sensor]
        exclude = np.zeros(y.size, dtype=np.int8)
        exclude[~seen & (age > np.maximum(s.stale_after_s, self._period))] = OBS_STALE
        exclude[~seen & (age > np.maximum(s.dead_after_s, 2 * self._period))] = OBS_DEAD
        # parameters' random walk and the model-error noise over the time since the last
        gap = max(self.t - self._t_analysis, 0.0)
        self._t_analysis = self.t
        self.log_params += (self._rng.standard_normal(self.log_params.shape)
                            * self._walk * self._estimated * math.sqrt(gap))
        u, _ = self.node_state()
        rates = self._rates(self.ens.dq)
        sd = s.velocity_noise_m_s * math.sqrt(gap)
        rates = rates + self._rng.standard_normal(rates.shape) * np.r_[sd, np.full(self.N, sd / self.l)]
        # the forecast's own state, analysed with the rest, localised at its pontoons
        # (none by default: forecast_water.Forecast.analysis_state)
        extra, extra_loc = self.forecast.analysis_state(self.M)
        X = np.concatenate([u, rates, self.log_params, extra], axis=1)
        n1 = self.N + 1
        x_v = float(self.ens.vehicles[0, 0, VX]) / self.l
        loc = np.concatenate([np.arange(n1), [0.0], np.arange(self.N) + 0.5, [x_v],
                              [np.nan] * 3, extra_loc]).astype(float)
        if math.isnan(self._t_entry) and (x_v + 0.5 * self.model.vehicle_footprint / self.l
                                          >= 0.0):
            self._t_entry = self.t
        Y = self.op(self.ens.q, self._dq_of(rates), self.ddq)
        Xa, an = analyse(X, Y, y, self.r, settings=s.filter, state_loc=loc,
                         obs_loc=self.obs_loc, exclude=exclude)
        # Desroziers' estimate of R is kept as a diagnostic (``r_diagnosed``); with
        # adaptive_r the next analysis uses it
        self.r_estimator.update(an)
        if s.adaptive_r:
            est = self.r_estimator.variances()[self.obs_class]
            self.r = np.where(np.isnan(est), self.r_nominal, est)
        fixed = ~self._estimated
        Xa[:, 2 * n1:2 * n1 + 4][:, fixed] = X[:, 2 * n1:2 * n1 + 4][:, fixed]
        self.log_params = self._floor_spread(Xa[:, 2 * n1:2 * n1 + 4])
        self.forecast.set_analysis_state(Xa[:, 2 * n1 + 4:])
        if self._estimated[1:].any() and self.t - self._t_params >= s.param_refresh_s:
            self._refresh_params()
        self._set_nodes(Xa[:, :n1], Xa[:, n1:2 * n1])
        self.ens.vehicles[:, 0, VM] = np.exp(self.log_params[:, 0])
        self._dq_analysis = self.ens.dq.copy()
        self.nis.update(an)
        return an

    def r_diagnosed(self) -> np.ndarray:
        """Desroziers et al.'s (2005) estimate of the observation-error variances (n_obs,)
        from this run's residuals (unit^2; NaN before enough analyses; bounded to [sensor
        noise^2 (+ ``adaptive_r_floor``), prescribed r]): what the innovations say R is,
        beside the ``r`` the filter analyses with."""
        return self.r_estimator.variances()[self.obs_class]

    # ------------------------------------------------------------------ output
    def posterior(self) -> Posterior:
        u, _ = self.node_state()
        p = np.exp(self.log_params)
        return Posterior(self.t, u.mean(axis=0), u.std(axis=0, ddof=1), p.mean(axis=0),
                         p.std(axis=0, ddof=1), u)
