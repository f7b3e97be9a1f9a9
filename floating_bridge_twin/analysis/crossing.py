"""Crossing classes from the quantities that matter for a crossing (pure core).

Ribbon-bridge doctrine works with crossing classes; their spacing and speed rules
are the table of README.md "Crossing classes" (normal: 30.5 m between vehicles;
caution: 45.7 m, at most 3.6 m/s, on the centreline; risk: one vehicle at a time,
below 3 mph = 1.34 m/s; halt: nobody on). The twin puts a crossing in a class from
four measured quantities, each against thresholds (caution, risk, halt) that are
parameters of the bridge (:class:`ClassLimits`, the scenario's ``crossing:`` section,
carried as ``model.crossing_limits``: core/crossing_limits.py; the README gives the
reasoning of each default):

- ``excess_ahead_m``: the dynamic excess ahead (m, dynamic minus static deck uplift
  ahead of the vehicle, :mod:`floating_bridge_twin.analysis.split`): what speed adds;
- ``grade_percent``: the steepest deck grade (%) under the vehicle and over the
  pontoons ahead of it, against the vehicle's grade limit;
- ``freeboard_m``: the lowest deck end above the water (m; <= 0: a deck awash), and
  ``keel_depth_m``: the least keel-end immersion (m; < 0: a bottom out of the water);
- ``impact_rad_s``: the relative angular velocity of a hinge at lock-up (rad/s),
  the largest since the last assessment (:class:`ImpactMonitor`).

Each quantity is mapped to "worse is bigger" (freeboard and keel depth negated), and
its class is the highest threshold it reaches. The crossing's class is the worst of
them, with the detector's hysteresis (:func:`floating_bridge_twin.analysis.detector.level_rule`
in spirit): a class rises at once; it falls only after every quantity has stayed below
its current threshold minus the quantity's hysteresis band for ``hold_s`` seconds. The
diagnostic level follows the class: normal OK, caution and risk WARN, halt ERROR.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from floating_bridge_twin.analysis.detector import ERROR, OK, WARN
from floating_bridge_twin.core.crossing_limits import QUANTITIES, ClassLimits

__all__ = ['NORMAL', 'CAUTION', 'RISK', 'HALT', 'CLASS_NAMES', 'CLASS_LEVEL', 'DOCTRINE',
           'ClassLimits', 'Quantities', 'ClassRule', 'classify', 'ImpactMonitor',
           'quantities_from_state', 'assess']

NORMAL, CAUTION, RISK, HALT = 0, 1, 2, 3
CLASS_NAMES = {NORMAL: 'normal', CAUTION: 'caution', RISK: 'risk', HALT: 'halt'}
#: diagnostic level of each class
CLASS_LEVEL = {NORMAL: OK, CAUTION: WARN, RISK: WARN, HALT: ERROR}
#: the doctrine of each class: minimum spacing between vehicles (m; inf = one at a time,
#: nan = nobody) and speed limit (m/s; inf = none stated)
DOCTRINE = {NORMAL: (30.5, math.inf), CAUTION: (45.7, 3.6), RISK: (math.inf, 1.34),
            HALT: (math.nan, 0.0)}

#: quantity -> (unit, sign: +1 worse when bigger, -1 worse when smaller)
_QUANTITIES = QUANTITIES
_TEXT = {'excess_ahead_m': 'dynamic excess ahead', 'grade_percent': 'deck grade',
         'freeboard_m': 'freeboard', 'keel_depth_m': 'keel immersion',
         'impact_rad_s': 'hinge-stop impact'}


@dataclass(frozen=True)
class Quantities:
    """The measured quantities of one assessment (SI units in the names; nan = unknown)."""

    excess_ahead_m: float = math.nan
    grade_percent: float = math.nan
    freeboard_m: float = math.nan
    keel_depth_m: float = math.nan
    impact_rad_s: float = math.nan


def _class_of(q: str, value: float, limits: ClassLimits, shift: float = 0.0) -> int:
    """Highest threshold reached by value (thresholds moved by shift toward the safe side)."""
    if not math.isfinite(value):
        return NORMAL
    _, sign = _QUANTITIES[q]
    c = NORMAL
    for k, t in enumerate(getattr(limits, q), start=1):
        if sign * (value - t) >= -shift:
            c = k
    return c


def classify(qs: Quantities, limits: ClassLimits) -> tuple[int, str, str]:
    """The raw class of these quantities, the quantity that sets it and why (text)."""
    worst, which = NORMAL, ''
    for q in _QUANTITIES:
        c = _class_of(q, getattr(qs, q), limits)
        if c > worst:
            worst, which = c, q
    return worst, which, _why(qs, limits, worst, which)


def _why(qs, limits, c, which) -> str:
    if c == NORMAL:
        return ('normal: ' + ', '.join(f'{_TEXT[q]} {_fmt(q, getattr(qs, q))}'
                                       for q in _QUANTITIES if math.isfinite(getattr(qs, q)))
                + ' (within the caution thresholds)')
    t = getattr(limits, which)[c - 1]
    rel = '>=' if _QUANTITIES[which][1] > 0 else '<='
    return (f'{CLASS_NAMES[c]}: {_TEXT[which]} {_fmt(which, getattr(qs, which))} '
            f'{rel} {_fmt(which, t)} ({CLASS_NAMES[c]} threshold)')


def _fmt(q, v) -> str:
    unit = _QUANTITIES[q][0]
    if unit == 'm':
        return f'{v * 100:.1f} cm'
    return f'{v:.2f} {unit}' if unit != '%' else f'{v:.1f} %'


class ClassRule:
    """The crossing class over time, with hysteresis (module doc)."""

    def __init__(self, limits: ClassLimits):
        self.limits = limits
        self.cls = NORMAL
        self._below_since: float | None = None
        self.reason = ''
        self.which = ''

    def reset(self) -> None:
        self.cls, self._below_since, self.reason, self.which = NORMAL, None, '', ''

    def update(self, qs: Quantities, t_s: float) -> int:
        """The class at time t (s) for these quantities; ``reason`` says why."""
        lim = self.limits
        raw, which, why = classify(qs, lim)
        if raw >= self.cls:
            self.cls, self._below_since, self.reason, self.which = raw, None, why, which
            return self.cls
        # falling: only when every quantity is below the current class minus its band
        released = max(_class_of(q, getattr(qs, q), lim, lim.bands.get(q, 0.0))
                       for q in _QUANTITIES)
        if released >= self.cls:
            self._below_since = None
            self.reason = why + f' (held at {CLASS_NAMES[self.cls]}: within the hysteresis band)'
            return self.cls
        since = t_s if self._below_since is None else self._below_since
        if t_s - since >= lim.hold_s:
            self.cls, self._below_since, self.reason, self.which = max(raw, released), None, \
                why, which
        else:
            self._below_since = since
            self.reason = why + (f' (held at {CLASS_NAMES[self.cls]} for {lim.hold_s:g} s '
                                 'after the last exceedance)')
        return self.cls


class ImpactMonitor:
    """Hinge-stop impacts: the relative angular velocity (rad/s) of each hinge that came
    onto a stop in a step, taken from the coordinate rates before that step.

    Call :meth:`before` with the state before a step and :meth:`after` after it; ``peak``
    is the largest impact rate since the last :meth:`take`."""

    def __init__(self):
        self._rate = None
        self._side = None
        self.peak = 0.0

    def before(self, state) -> None:
        self._rate = state.dq[2:].copy()
        self._side = state.stop_side.copy()

    def after(self, state) -> None:
        side = state.stop_side
        if self._rate is None or self._side.shape != side.shape:
            return
        if self._side.tobytes() == side.tobytes():
            return                  # no hinge changed side (most steps: ~0.3 us, no numpy)
        new = (self._side == 0) & (side != 0)
        if new.any():
            self.peak = max(self.peak, float(np.max(np.abs(self._rate[new]))))

    def take(self) -> float:
        p, self.peak = self.peak, 0.0
        return p


def quantities_from_state(model, kin, measure, excess_ahead_m: float,
                          impact_rad_s: float) -> Quantities:
    """Quantities from a chain geometry ``kin`` (pitches, nodes), the detector's
    :class:`~floating_bridge_twin.analysis.detector.DeckMeasure`, the excess (m) and the
    impact rate (rad/s)."""
    from floating_bridge_twin.core.kinematics import point_world
    idx = np.arange(model.pontoons)
    l = model.pontoon_length
    deck = min(float(point_world(kin, idx, s, model.deck_z_in_pontoon)[1].min())
               for s in (0.0, l))
    keel = min(float((-point_world(kin, idx, s, model.keel_z_in_pontoon)[1]).min())
               for s in (0.0, l))
    grade = max(abs(measure.grade_percent), measure.max_grade_ahead_percent)
    return Quantities(float(excess_ahead_m), float(grade), deck, keel, float(impact_rad_s))


def assess(model, table, q: np.ndarray, stop_side: np.ndarray, vehicle_x_m: float,
           mass_kg: float, lookahead_m: float, impact_rad_s: float = 0.0) -> Quantities:
    """The quantities of the coordinates q (n,) with the vehicle (mass kg) at x (m):
    the excess from ``table`` (a :class:`~floating_bridge_twin.analysis.static_table.
    StaticTable`; None or a vehicle off the bridge: nan), the rest from the deck: the
    steepest grade over the pontoons from under the vehicle to ``lookahead_m`` ahead
    (the whole bridge when x is nan), and the deck / keel ends of every pontoon (the
    same points as :func:`~floating_bridge_twin.analysis.detector.assess_pontoons`).
    ``stop_side`` is unused (impacts come from :class:`ImpactMonitor`)."""
    from floating_bridge_twin.analysis.split import split
    N, l = model.pontoons, model.pontoon_length
    theta = np.cumsum(q[1:])
    c, sn = np.cos(theta), np.sin(theta)
    node_z = np.empty(N + 1)
    node_z[0] = q[0]
    node_z[1:] = q[0] + np.cumsum(-l * sn)
    zl = node_z[:-1]
    e, kz = model.deck_z_in_pontoon, model.keel_z_in_pontoon
    # array methods, not np.min/np.max (their dispatch is most of the cost at N = 15)
    deck = min(float((zl + e * c).min()), float((zl - l * sn + e * c).min()))
    keel = -max(float((zl + kz * c).max()), float((zl - l * sn + kz * c).max()))
    known = math.isfinite(vehicle_x_m)
    if known:
        k0 = min(max(int(vehicle_x_m // l), 0), N - 1)
        k1 = min(max(int((vehicle_x_m + lookahead_m) // l), 0), N - 1)
    else:
        k0, k1 = 0, N - 1
    grade = float(np.abs(100.0 * np.tan(theta[k0:k1 + 1])).max())
    excess = math.nan
    if table is not None and known and -lookahead_m < vehicle_x_m <= model.bridge_length:
        excess = split(model, table, q, vehicle_x_m, mass_kg, lookahead_m).excess_ahead_m
    return Quantities(float(excess), grade, deck, keel, float(impact_rad_s))
