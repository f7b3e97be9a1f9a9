"""A crossing run with its crossing class: one vehicle or a column, at a constant speed.

The full-step run (the core step at ``model.dt`` or a given dt) of a vehicle, or of a
column of K vehicles ``spacing_m`` apart (front to front, the lead entering at x = 0),
at constant speed over the bridge; every ``every`` steps the quantities of
:mod:`floating_bridge_twin.analysis.crossing` are assessed ahead of each vehicle on the
bridge and the worst class over the run is reported with its reason, against the
bridge's own thresholds (``model.crossing_limits``) unless others are given.

For a column, the static part of each vehicle's uplift ahead is that vehicle's own
(the table is per vehicle): the other vehicles' static lever is counted as dynamic,
so the excess of a column is an upper bound (conservative for spacing advice).
"""

from __future__ import annotations

import math

import numpy as np

from floating_bridge_twin.analysis.crossing import (CLASS_NAMES, NORMAL, ClassLimits,
                                                    ImpactMonitor, Quantities, assess, classify)
from floating_bridge_twin.core.engines import step
from floating_bridge_twin.core.errors import InputError
from floating_bridge_twin.core.state import equilibrium_state

__all__ = ['column_state', 'run_crossing', 'advise_speed', 'spacing_table', 'SPACINGS_M']


def column_state(model, speed_m_s: float, masses_kg, spacing_m: float, lead_x_m: float = 0.0):
    """The unloaded equilibrium with a column: vehicle i at ``lead_x - i spacing`` (m),
    all at speed (m/s); vehicle 0 is the state's own, the others ``extra_vehicles``."""
    ms = [float(m) for m in masses_kg]
    if not ms:
        raise InputError('masses_kg: give at least one vehicle mass (kg)')
    if len(ms) > 1 and not (math.isfinite(spacing_m) and spacing_m > 0.0):
        raise InputError(f'spacing_m must be finite and > 0 m for a column, got {spacing_m!r}')
    st = equilibrium_state(model, vehicle_x=lead_x_m, vehicle_speed=speed_m_s,
                           vehicle_mass=ms[0])
    rows = [[lead_x_m - i * spacing_m, speed_m_s, 0.0, m, model.vehicle_footprint]
            for i, m in enumerate(ms[1:], start=1)]
    st.extra_vehicles = np.array(rows, dtype=float).reshape(-1, 5)
    return st


def run_crossing(model, table, speed_m_s: float, masses_kg, *, spacing_m: float = math.nan,
                 limits: ClassLimits | None = None, dt_s: float | None = None,
                 every: int = 10, lookahead_m: float = 30.0, stop_at_class: int | None = None
                 ) -> dict:
    """Run the crossing until the last vehicle has left the bridge; return the worst
    class (``crossing_class`` name and ``class`` int), its ``reason``, the largest
    value of each quantity (``max``), steps and simulated time. ``stop_at_class``:
    stop as soon as that class is reached (a search needs no more). ``limits``: the
    class thresholds, by default the bridge's own (``model.crossing_limits``, the
    scenario's ``crossing:`` section)."""
    lim = model.crossing_limits if limits is None else limits
    dt = model.dt if dt_s is None else float(dt_s)
    masses = [float(m) for m in np.atleast_1d(masses_kg)]
    st = column_state(model, speed_m_s, masses, spacing_m)
    L = model.bridge_length
    mon = ImpactMonitor()
    worst, reason = NORMAL, ''
    peak = {q: -math.inf for q in ('excess_ahead_m', 'grade_percent', 'impact_rad_s')}
    low = {q: math.inf for q in ('freeboard_m', 'keel_depth_m')}
    i = 0
    while True:
        xs = np.concatenate([[st.vehicle_x], st.extra_vehicles[:, 0]])
        if np.min(xs) > L:
            break
        mon.before(st)
        step(model, st, dt)
        mon.after(st)
        i += 1
        if i % every:
            continue
        xs = np.concatenate([[st.vehicle_x], st.extra_vehicles[:, 0]])
        impact = mon.take()
        for k, (x, m) in enumerate(zip(xs, masses)):
            if not 0.0 <= x <= L:
                continue
            qs = assess(model, table, st.q, st.stop_side, float(x), m, lookahead_m,
                        impact if k == 0 else 0.0)
            for key in peak:
                v = getattr(qs, key)
                if math.isfinite(v):
                    peak[key] = max(peak[key], v)
            for key in low:
                low[key] = min(low[key], getattr(qs, key))
            c, _which, why = classify(qs, lim)
            if c > worst:
                worst, reason = c, f'vehicle {k} at x = {x:.1f} m: {why}'
        if stop_at_class is not None and worst >= stop_at_class:
            break
    if not reason:
        reason = 'normal throughout'
    mx = {**peak, **low}
    return {'class': worst, 'crossing_class': CLASS_NAMES[worst], 'reason': reason,
            'max': mx, 'steps': i, 'simulated_s': i * dt, 'speed_m_s': float(speed_m_s),
            'masses_kg': masses, 'spacing_m': float(spacing_m),
            'quantities': Quantities(**{k: float(v) for k, v in mx.items()})}


#: Spacings (m) the spacing table tries by default: the doctrine's 30.5 and 45.7 m,
#: their halves and quarter, and two longer ones.
SPACINGS_M = (7.6, 15.25, 22.9, 30.5, 45.7, 61.0, 91.5)


def advise_speed(model, table, mass_kg: float, *, floor_m_s: float = 1.0,
                 top_m_s: float = 15.0, tol_m_s: float = 0.25,
                 limits: ClassLimits | None = None, dt_s: float | None = None,
                 every: int = 10) -> dict:
    """Offline advice for one vehicle: the highest speed in [floor, top] (m/s) whose
    whole full-step crossing stays in the normal class, by bisection to ``tol_m_s``
    (each trial stops at its first caution). ``feasible`` is False only when the floor
    itself is not normal; ``reason`` is the limiting run's reason."""
    for name, v in (('floor_m_s', floor_m_s), ('top_m_s', top_m_s), ('tol_m_s', tol_m_s)):
        if not (math.isfinite(v) and v > 0.0):
            raise InputError(f'{name} must be finite and > 0 m/s, got {v!r}')
    if top_m_s < floor_m_s:
        raise InputError(f'top_m_s ({top_m_s:g} m/s) must be >= floor_m_s ({floor_m_s:g} m/s)')

    def run(v):
        return run_crossing(model, table, v, [mass_kg], limits=limits, dt_s=dt_s,
                            every=every, stop_at_class=NORMAL + 1)

    runs = [run(top_m_s)]
    if runs[-1]['class'] == NORMAL:
        return {'advised_speed_m_s': top_m_s, 'feasible': True, 'runs': runs,
                'reason': runs[-1]['reason']}
    runs.append(run(floor_m_s))
    if runs[-1]['class'] != NORMAL:
        return {'advised_speed_m_s': floor_m_s, 'feasible': False, 'runs': runs,
                'reason': f'at the floor {floor_m_s:g} m/s: {runs[-1]["reason"]}'}
    lo, hi, best = floor_m_s, top_m_s, runs[-1]
    while hi - lo > tol_m_s:
        mid = 0.5 * (lo + hi)
        r = run(mid)
        runs.append(r)
        if r['class'] == NORMAL:
            lo, best = mid, r
        else:
            hi = mid
    return {'advised_speed_m_s': lo, 'feasible': True, 'runs': runs,
            'reason': f'{hi:g} m/s is not normal: {runs[-1]["reason"]}' if lo < hi else
            best['reason']}


def spacing_table(model, table, speed_m_s: float, mass_kg: float, vehicles: int,
                  spacings_m=SPACINGS_M, *, limits: ClassLimits | None = None,
                  dt_s: float | None = None, every: int = 10) -> dict:
    """A column of ``vehicles`` of mass_kg at speed (m/s) for each spacing (m): the class
    of each run, and ``min_spacing_m``, the smallest spacing from which on (this and
    every larger one tried) the column stays normal (nan: none does). A run stops at its
    first class above normal (its row's maxima are then up to that point)."""
    if isinstance(vehicles, bool) or not isinstance(vehicles, int) or vehicles < 1:
        raise InputError(f'vehicles must be an integer >= 1, got {vehicles!r}')
    rows = []
    for sp in sorted(float(s) for s in spacings_m):
        r = run_crossing(model, table, speed_m_s, [mass_kg] * vehicles, spacing_m=sp,
                         limits=limits, dt_s=dt_s, every=every, stop_at_class=NORMAL + 1)
        rows.append({'spacing_m': sp, 'crossing_class': r['crossing_class'],
                     'class': r['class'], 'reason': r['reason'],
                     'max_excess_ahead_m': r['max']['excess_ahead_m'],
                     'min_freeboard_m': r['max']['freeboard_m'],
                     'max_grade_percent': r['max']['grade_percent']})
    min_sp = math.nan
    for row in reversed(rows):
        if row['class'] != NORMAL:
            break
        min_sp = row['spacing_m']
    return {'speed_m_s': float(speed_m_s), 'mass_kg': float(mass_kg), 'vehicles': vehicles,
            'rows': rows, 'min_spacing_m': min_sp}
