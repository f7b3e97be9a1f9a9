"""Wave-accumulation detector: what the vehicle is about to meet (docs/physics.md section 8).

Pure core (numpy only). From (model, state) it measures, in SI units:

- ``uplift_m``: the highest uplift of the **deck** above its unloaded equilibrium
  within the look-ahead window ``(x_v + l_v/2, x_v + lookahead]`` (deck abscissa,
  m; l_v the footprint), and where it is (``uplift_x_m``, nearest node
  ``uplift_node``). Each pontoon's deck is a straight segment, so the maximum over
  the window is at a deck end or a window boundary: those points are evaluated.
- ``grade_percent``: the deck grade under the vehicle, ``-100 tan(theta_k)``,
  positive when the deck rises in the direction of travel (+x);
  ``max_grade_ahead_percent``: the steepest ``|grade|`` over the pontoons in the window.
- pontoons with a keel end out of the water (``emerged``) and with a deck end under
  it (``awash``); hinges at their stops (from ``state.stop_side``);
- the per-node accumulation of section 8 (largest upward node displacement while
  the vehicle has not reached the node), kept by a
  :class:`~floating_bridge_twin.analysis.accumulation.AccumulationTracker` across updates.

Warning levels (OK < WARN < ERROR) from ``warn_m`` and ``error_m`` with this rule,
which does not flicker on an oscillating wave:

- **rise at once**: the level goes up as soon as the uplift reaches a threshold;
- **fall after a hold**: it goes down only after the uplift has stayed below
  ``release_fraction`` times the threshold of the current level for ``hold_s``
  seconds without interruption (any sample back above restarts the hold). With a
  hold longer than the bridge's longest natural period (about 1 s for the
  reference bridge, see :mod:`linear`), an oscillating wave whose peaks reach the
  threshold keeps the level; ``hold_s = 0`` gives plain two-threshold hysteresis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from floating_bridge_twin.core.errors import ConfigError, InputError
from floating_bridge_twin.core.kinematics import Kinematics, kinematics
from floating_bridge_twin.analysis.accumulation import AccumulationTracker
from floating_bridge_twin.core.state import equilibrium_node_height

__all__ = ['OK', 'WARN', 'ERROR', 'LEVEL_NAMES', 'DetectorConfig', 'DeckMeasure',
           'Assessment', 'WaveDetector', 'measure_deck', 'assess_pontoons', 'deck_uplift_ahead',
           'members_uplift_ahead', 'level_rule']

OK, WARN, ERROR = 0, 1, 2
LEVEL_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR'}


def _check(value, name: str, unit: str, minimum: float = 0.0, exclusive: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as err:
        raise ConfigError(f'{name} must be a number ({unit}), got {value!r}') from err
    if not math.isfinite(v) or v < minimum or (exclusive and v == minimum):
        rel = '>' if exclusive else '>='
        raise ConfigError(f'{name} must be finite and {rel} {minimum:g} {unit}, got {value!r}')
    return v


@dataclass(frozen=True)
class DetectorConfig:
    """Thresholds (m), look-ahead (m), hold time (s) and release fraction (1)."""

    warn_m: float = 0.05
    error_m: float = 0.15
    lookahead_m: float = 30.0
    hold_s: float = 2.0
    release_fraction: float = 0.8

    def __post_init__(self):
        for key, unit, lo, ex in (('warn_m', 'm', 0.0, False), ('error_m', 'm', 0.0, True),
                                  ('lookahead_m', 'm', 0.0, True), ('hold_s', 's', 0.0, False),
                                  ('release_fraction', '1', 0.0, True)):
            object.__setattr__(self, key, _check(getattr(self, key), f'detector.{key}',
                                                 unit, lo, ex))
        if self.warn_m >= self.error_m:
            raise ConfigError(f'detector.warn_m ({self.warn_m:g} m) must be < '
                              f'detector.error_m ({self.error_m:g} m)')
        if self.release_fraction > 1.0:
            raise ConfigError(f'detector.release_fraction must be <= 1, got '
                              f'{self.release_fraction:g}')


@dataclass(frozen=True)
class DeckMeasure:
    """Instantaneous deck measures ahead of the vehicle (SI units; see module doc)."""

    uplift_m: float
    uplift_x_m: float
    uplift_node: int
    grade_percent: float
    max_grade_ahead_percent: float
    emerged: np.ndarray
    awash: np.ndarray
    hinges_at_stops: np.ndarray


@dataclass
class Assessment:
    """One detector update. Field names match the warning message's keys (units in names).

    ``accumulation_m`` is the live uplift ahead (the warned quantity),
    ``node_accumulation_m`` (N+1,) the per-node accumulation so far;
    ``wave_speed_ratio`` vehicle speed / deflection-wave speed when the caller knows both.
    """

    level: int
    accumulation_m: float
    accumulation_x_m: float
    accumulation_node: int
    deck_grade_percent: float
    max_grade_ahead_percent: float
    hinges_at_stops: int
    pontoons_emerged: int
    pontoons_awash: int
    vehicle_x_m: float
    lookahead_m: float
    message: str
    node_accumulation_m: np.ndarray = field(default=None, repr=False)
    measure: DeckMeasure | None = field(default=None, repr=False)
    wave_speed_ratio: float = math.nan


def assess_pontoons(model, kin: Kinematics) -> tuple[np.ndarray, np.ndarray]:
    """Per pontoon (N,) bool: ``emerged`` (a keel end above z = 0), ``awash`` (a deck end below)."""
    idx = np.arange(model.pontoons)
    l = model.pontoon_length
    # core.kinematics.point_world's z, term for term, with the pitches' cos and sin taken
    # once for the four points (the same bits; a third of the cost)
    th = kin.theta[idx]
    c, sn, nz = np.cos(th), np.sin(th), kin.node_z[idx]
    keel = [nz - sn * s + c * model.keel_z_in_pontoon for s in (0.0, l)]
    deck = [nz - sn * s + c * model.deck_z_in_pontoon for s in (0.0, l)]
    return (keel[0] > 0.0) | (keel[1] > 0.0), (deck[0] < 0.0) | (deck[1] < 0.0)


def deck_uplift_ahead(model, theta: np.ndarray, node_z: np.ndarray, lo_m: float, hi_m: float):
    """Highest deck uplift (m) over deck abscissae in (lo, hi] and where: (uplift, x, pontoon).

    theta (N,) rad pontoon pitches, node_z (N+1,) m node heights (a
    :class:`~floating_bridge_twin.core.kinematics.Kinematics` has both). The deck of pontoon
    k at material abscissa s is ``node_z[k] - s sin(theta_k) + e cos(theta_k)`` (e the
    deck above the hinge line), straight, so only its ends inside the window and the
    window's ends are candidates. Returns (-inf, nan, -1) when the window misses the
    bridge. The unloaded deck height is ``hinge_height - draft + e``.
    """
    N, l = model.pontoons, model.pontoon_length
    lo, hi = max(lo_m, 0.0), min(hi_m, N * l)
    if not hi > lo:
        return -math.inf, math.nan, -1
    k0 = min(int(lo // l), N - 1)
    k1 = min(int(hi // l), N - 1)
    e = model.deck_z_in_pontoon
    z_eq = equilibrium_node_height(model) + e
    best, best_x, best_k = -math.inf, math.nan, -1
    if k1 > k0:                 # nodes k0+1..k1 inside (lo, hi]: two deck ends each
        c = e * np.cos(theta[k0:k1 + 1])
        z = node_z[k0 + 1:k1 + 1] + np.maximum(c[:-1], c[1:])
        i = int(z.argmax())
        best, best_x = float(z[i]), (k0 + 1 + i) * l
        best_k = k0 + i if c[i] >= c[i + 1] else k0 + 1 + i
    # the window's ends, on their pontoons: the upper one, then the lower one (a limit
    # point of the open interval) last, so ties go to points inside
    for x, k in ((hi, k1), (lo, k0)):
        th = float(theta[k])
        z = float(node_z[k]) - math.sin(th) * (x - k * l) + e * math.cos(th)
        if z > best:
            best, best_x, best_k = z, x, k
    return best - z_eq, float(best_x), int(best_k)


def members_uplift_ahead(model, q: np.ndarray, vehicle_x_m: float,
                         lookahead_m: float) -> np.ndarray:
    """The deck uplift ahead (m, >= 0) of each of M coordinate rows q (M, n): what
    :func:`measure_deck` reports as ``uplift_m`` for each row (with positions from
    :func:`~floating_bridge_twin.core.kinematics.chain_geometry`), to the bit, for an
    ensemble's exceedance probability: the pitches, node heights and interior deck ends of
    all rows in one numpy pass (the same operations along each row), the window's two
    ends per row with ``math`` as :func:`deck_uplift_ahead` takes them; none of the other
    measures. A tenth of M ``measure_deck`` calls at M = 32."""
    q = np.asarray(q, dtype=float)
    M, N, l = q.shape[0], model.pontoons, model.pontoon_length
    if math.isfinite(vehicle_x_m):
        lo, hi = vehicle_x_m + 0.5 * model.vehicle_footprint, vehicle_x_m + lookahead_m
    else:
        lo, hi = -1.0, N * l
    lo, hi = max(lo, 0.0), min(hi, N * l)
    if not hi > lo:
        return np.zeros(M)
    theta = np.cumsum(q[:, 1:], axis=1)
    node_z = np.empty((M, N + 1))
    node_z[:, 0] = q[:, 0]
    np.cumsum(-l * np.sin(theta), axis=1, out=node_z[:, 1:])
    node_z[:, 1:] += q[:, :1]
    k0 = min(int(lo // l), N - 1)
    k1 = min(int(hi // l), N - 1)
    e = model.deck_z_in_pontoon
    z_eq = equilibrium_node_height(model) + e
    best = np.full(M, -math.inf)
    if k1 > k0:
        c = e * np.cos(theta[:, k0:k1 + 1])
        best = (node_z[:, k0 + 1:k1 + 1] + np.maximum(c[:, :-1], c[:, 1:])).max(axis=1)
    for x, k in ((hi, k1), (lo, k0)):
        for i in range(M):
            th = float(theta[i, k])
            z = float(node_z[i, k]) - math.sin(th) * (x - k * l) + e * math.cos(th)
            if z > best[i]:
                best[i] = z
    return np.maximum(best - z_eq, 0.0)


def measure_deck(model, q: np.ndarray, stop_side: np.ndarray, vehicle_x_m: float,
                 lookahead_m: float, kin: Kinematics | None = None) -> DeckMeasure:
    """Deck measures for coordinates q (n,) and a vehicle at deck abscissa x (m).

    ``vehicle_x_m = nan`` (position unknown) searches the whole bridge and reports
    grade 0 under the vehicle.
    """
    kin = kinematics(q, np.zeros_like(q), model.pontoon_length) if kin is None else kin
    N, l = model.pontoons, model.pontoon_length
    known = math.isfinite(vehicle_x_m)
    if known:
        lo = vehicle_x_m + 0.5 * model.vehicle_footprint
        hi = vehicle_x_m + lookahead_m
    else:
        lo, hi = -1.0, N * l
    up, x_up, k_up = deck_uplift_ahead(model, kin.theta, kin.node_z, lo, hi)
    if k_up >= 0:
        node = min(max(int(round(x_up / l)), 0), N)     # (np.clip costs ~5 us)
        k0 = min(int(math.floor(max(lo, 0.0) / l)), N - 1)
        k1 = min(int(math.floor(min(hi, N * l) / l)), N - 1)
        gmax = float(np.abs(100.0 * np.tan(kin.theta[k0:k1 + 1])).max())
    else:
        node, gmax, up = -1, 0.0, 0.0
    if known and 0.0 <= vehicle_x_m <= N * l:
        kv = min(int(math.floor(vehicle_x_m / l)), N - 1)
        grade = float(-100.0 * math.tan(kin.theta[kv]))
    else:
        grade = 0.0
    emerged, awash = assess_pontoons(model, kin)
    stops = np.flatnonzero(np.asarray(stop_side) != 0) + 1   # node index of each hinge
    return DeckMeasure(max(up, 0.0), x_up, node, grade, gmax, np.flatnonzero(emerged),
                       np.flatnonzero(awash), stops)


def level_rule(level: int, value_m: float, below_since_s: float | None, t_s: float,
               cfg: DetectorConfig) -> tuple[int, float | None]:
    """One step of the warning rule (module doc): returns (new level, new below-since time)."""
    raw = ERROR if value_m >= cfg.error_m else WARN if value_m >= cfg.warn_m else OK
    if raw >= level:
        return raw, None
    r = cfg.release_fraction
    target = ERROR if value_m >= r * cfg.error_m else WARN if value_m >= r * cfg.warn_m else OK
    if target >= level:
        return level, None
    since = t_s if below_since_s is None else below_since_s
    if t_s - since >= cfg.hold_s:
        return target, None
    return level, since


class WaveDetector:
    """Stateful detector: deck measures, per-node accumulation and the warning level.

    ``warn_m``, ``error_m``, ``lookahead_m`` may be changed between updates (the node's
    parameters); they are checked together at each update.
    """

    def __init__(self, config: DetectorConfig | None = None):
        cfg = DetectorConfig() if config is None else config
        self.warn_m, self.error_m = cfg.warn_m, cfg.error_m
        self.lookahead_m, self.hold_s = cfg.lookahead_m, cfg.hold_s
        self.release_fraction = cfg.release_fraction
        self.level = OK
        self._below_since = None
        self._tracker: AccumulationTracker | None = None
        self._config = cfg

    @property
    def config(self) -> DetectorConfig:
        """The current values as a checked DetectorConfig (built, and so checked, again
        only when one of them changed: an update at 100 Hz need not re-validate)."""
        c = self._config
        now = (self.warn_m, self.error_m, self.lookahead_m, self.hold_s, self.release_fraction)
        if (c.warn_m, c.error_m, c.lookahead_m, c.hold_s, c.release_fraction) != now:
            c = self._config = DetectorConfig(*now)
        return c

    def reset(self) -> None:
        """Forget the level, the hold timer and the per-node accumulation (new crossing)."""
        self.level, self._below_since, self._tracker = OK, None, None

    def update(self, model, q: np.ndarray, stop_side: np.ndarray, vehicle_x_m: float,
               t_s: float, kin: Kinematics | None = None) -> Assessment:
        """Assess coordinates q (n,) at time t (s) with the vehicle at x (m; nan = unknown)."""
        cfg = self.config
        if not math.isfinite(t_s):
            raise InputError(f't_s must be finite (s), got {t_s!r}')
        kin = kinematics(q, np.zeros_like(q), model.pontoon_length) if kin is None else kin
        m = measure_deck(model, q, stop_side, vehicle_x_m, cfg.lookahead_m, kin)
        if self._tracker is None or self._tracker.accumulation.size != model.pontoons + 1:
            self._tracker = AccumulationTracker(model.pontoons + 1, model.pontoon_length,
                                                model.vehicle_footprint)
        disp = kin.node_z - equilibrium_node_height(model)
        if math.isfinite(vehicle_x_m):
            self._tracker.update(disp, vehicle_x_m, t_s)
        self.level, self._below_since = level_rule(self.level, m.uplift_m, self._below_since,
                                                   t_s, cfg)
        known = math.isfinite(vehicle_x_m)
        if self.level == OK:
            text = f'no wave accumulation ahead ({m.uplift_m * 100:.1f} cm)'
        elif known:
            text = (f'wave accumulation {m.uplift_m * 100:.1f} cm at x = {m.uplift_x_m:.1f} m, '
                    f'{m.uplift_x_m - vehicle_x_m:.1f} m ahead of the vehicle')
        else:
            text = f'wave accumulation {m.uplift_m * 100:.1f} cm at x = {m.uplift_x_m:.1f} m'
        if self.level != OK and m.uplift_m < cfg.warn_m:
            text += f' (held: peaks within the last {cfg.hold_s:g} s)'
        return Assessment(self.level, m.uplift_m, m.uplift_x_m, m.uplift_node, m.grade_percent,
                          m.max_grade_ahead_percent, int(m.hinges_at_stops.size),
                          int(m.emerged.size), int(m.awash.size), float(vehicle_x_m),
                          cfg.lookahead_m, text, self._tracker.accumulation.copy(), m)
