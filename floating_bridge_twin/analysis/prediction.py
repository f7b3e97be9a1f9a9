"""Prediction of the wave the vehicle will meet, and speed advice (pure core).

**Prediction.** From a copy of the current state, the core step
(:func:`floating_bridge_twin.core.engines.step`, nothing else) runs on faster than real time for
``horizon_s`` at a constant speed (acceleration 0), with a step ``dt_s`` (default
the model's; the node uses a coarser one, see docs/validation.md for its
convergence). The predicted accumulation is the largest deck uplift ahead of the
vehicle (:func:`detector.deck_uplift_ahead`, the quantity the warning levels are
set on) over the horizon's steps, with where and when it happens; the per-node
accumulation over the horizon comes with it. On the fast engine with coefficient water
the steps and these measurements run compiled, the prediction a one-member ensemble
(:mod:`floating_bridge_twin.analysis.prediction_ensemble`, the same core step bit for
bit; the measurements equal this module's Python ones to 1e-12 m).

**Advice.** The highest speed in ``[floor, top]`` (``top`` the current speed unless
given) whose predicted accumulation stays below ``threshold_m - margin_m`` (the
margin covers the prediction's own error, see test_predict): the top speed
itself when it does; otherwise a search by ensembles: the floor and
``ADVICE_MEMBERS - 1`` equally spaced speeds above it are members of one ensemble
(:mod:`floating_bridge_twin.analysis.prediction_ensemble`, one compiled kernel steps
and measures them all), then ``ADVICE_MEMBERS`` speeds inside the highest interval
whose lower end is good and upper end bad, again one ensemble, until that interval is
within ``tol_m_s``. The advice is the interval's lower end, a speed that was
*simulated* below the threshold (never an interpolation), with a simulated bad speed
at most tol above it: the guarantee of the bisection it replaces (``_bisect_gen``, kept
as its check; one member per level is that bisection). The floor with ``feasible =
False`` when even the floor is predicted above the threshold (the wave is already
there: slowing down cannot undo it within the horizon). A candidate decided bad
(its accumulation, a running maximum, at the limit; or its class above normal)
stops being stepped, so its prediction covers fewer steps; the top and the floor
always run the whole horizon. Models the ensemble kernel cannot step (``engine:
reference``, ``hydro.model: bem``) take the same search one prediction at a time.

**Crossing classes.** With ``limits`` (a
:class:`~floating_bridge_twin.analysis.crossing.ClassLimits`) the criterion is the
crossing class instead: each prediction also assesses, every ``check_every`` steps, the
quantities of :mod:`floating_bridge_twin.analysis.crossing` (the dynamic excess ahead
from ``table``, the static table of the vehicle's mass (None: the excess is unknown
and only the other quantities count; :func:`table_for` builds one); deck grade, freeboard, keel immersion; hinge-stop impacts from every step) and
the advice is the highest speed whose predicted class stays ``normal``;
``feasible = False`` only when even the floor is predicted above normal, and
``reason`` then says which quantity and by how much.

Every computation is a generator that yields after each core step (one prediction at a
time) or after each compiled call of the ensemble (``CHUNK_CHECKS`` class checks,
50 steps of every member), reporting the steps taken, so a real-time caller can spread
it over its ticks (:class:`AdviceJob`; the twin's scheduler is
:class:`floating_bridge_twin.runtime.advisor.SpeedAdvisor`);
:func:`predict` and :func:`advise` simply run it to the end.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Generator

import numpy as np

from floating_bridge_twin.analysis.crossing import NORMAL, ImpactMonitor, assess, classify
from floating_bridge_twin.analysis.detector import deck_uplift_ahead
from floating_bridge_twin.core.errors import InputError
from floating_bridge_twin.core.engines import step
from floating_bridge_twin.analysis.accumulation import AccumulationTracker
from floating_bridge_twin.core.state import State, equilibrium_node_height

__all__ = ['Prediction', 'Advice', 'predict', 'advise', 'AdviceJob', 'prediction_steps',
           'table_for', 'cached_table', 'run_to_end']


@dataclass(frozen=True)
class Prediction:
    """Predicted accumulation over the horizon at one constant speed (SI units).

    accumulation_m: largest deck uplift ahead of the vehicle (>= 0); x_m where,
    in_s when (after the start); node_accumulation_m (N+1,) per-node accumulation over
    the horizon; steps taken; vehicle_x_end_m the vehicle's position at the end.
    """

    speed_m_s: float
    horizon_s: float
    dt_s: float
    accumulation_m: float
    x_m: float
    in_s: float
    node_accumulation_m: np.ndarray
    steps: int
    vehicle_x_end_m: float
    crossing_class: int = 0
    reason: str = ''


@dataclass(frozen=True)
class Advice:
    """Speed advice: advised and current speed (m/s), predicted accumulations (m)."""

    advised_speed_m_s: float
    current_speed_m_s: float
    predicted_at_current_m: float
    predicted_at_advised_m: float
    threshold_m: float
    floor_m_s: float
    feasible: bool
    evaluations: int
    steps: int
    state_t_s: float
    predictions: tuple
    crossing_class: int = 0
    reason: str = ''
    #: the static table the advice worker built (handed to the node once), else None
    static_table: object = field(default=None, repr=False, compare=False)


def _positive(value, name, unit, allow_zero=False):
    v = float(value)
    if not math.isfinite(v) or v < 0.0 or (v == 0.0 and not allow_zero):
        rel = '>=' if allow_zero else '>'
        raise InputError(f'{name} must be finite and {rel} 0 {unit}, got {value!r}')
    return v


def prediction_steps(horizon_s: float, dt_s: float) -> int:
    """Number of core steps of one prediction."""
    return max(int(round(horizon_s / dt_s)), 1)


def _predict_gen(model, state: State, speed_m_s: float, horizon_s: float, lookahead_m: float,
                 dt_s: float, table=None, limits=None,
                 check_every: int = 10) -> Generator[None, None, Prediction]:
    st = state.copy()
    st.vehicle_speed = speed_m_s
    st.vehicle_accel = 0.0
    N1 = model.pontoons + 1
    tracker = AccumulationTracker(N1, model.pontoon_length, model.vehicle_footprint)
    half = 0.5 * model.vehicle_footprint
    best, best_x, best_t = 0.0, math.nan, math.nan
    n = prediction_steps(horizon_s, dt_s)
    l, z_eq = model.pontoon_length, equilibrium_node_height(model)
    node_z = np.empty(N1)
    mon = ImpactMonitor() if limits is not None else None
    worst, reason = NORMAL, ''
    for i in range(1, n + 1):
        if mon is not None:
            mon.before(st)
        step(model, st, dt_s)
        if mon is not None:
            mon.after(st)
            if i % check_every == 0 or i == n:
                if st.vehicle_x <= model.bridge_length:
                    qs = assess(model, table, st.q, st.stop_side, st.vehicle_x,
                                st.vehicle_mass, lookahead_m, mon.take())
                    c, _, why = classify(qs, limits)
                    if c > worst or not reason:
                        worst, reason = max(c, worst), why
        theta = np.cumsum(st.q[1:])
        node_z[0] = st.q[0]
        np.cumsum(-l * np.sin(theta), out=node_z[1:])
        node_z[1:] += st.q[0]
        up, x, _ = deck_uplift_ahead(model, theta, node_z, st.vehicle_x + half,
                                     st.vehicle_x + lookahead_m)
        if up > best:
            best, best_x, best_t = up, x, i * dt_s
        tracker.update(node_z - z_eq, st.vehicle_x, i * dt_s)
        yield None
    return Prediction(speed_m_s, n * dt_s, dt_s, best, best_x, best_t,
                      tracker.accumulation.copy(), n, st.vehicle_x, worst, reason)


def _check_common(model, state, horizon_s, lookahead_m, dt_s):
    if not isinstance(state, State) or not state.is_finite():
        raise InputError('state must be a finite floating_bridge_twin.core.state.State')
    horizon_s = _positive(horizon_s, 'horizon_s', 's')
    if horizon_s > 600.0:
        raise InputError(f'horizon_s must be <= 600 s, got {horizon_s:g} s')
    lookahead_m = _positive(lookahead_m, 'lookahead_m', 'm')
    dt_s = model.dt if dt_s is None else _positive(dt_s, 'dt_s', 's')
    if dt_s > 0.05:
        raise InputError(f'dt_s must be <= 0.05 s for a stable step, got {dt_s:g} s')
    return horizon_s, lookahead_m, dt_s


def predict(model, state: State, *, speed_m_s: float | None = None, horizon_s: float = 3.0,
            lookahead_m: float = 30.0, dt_s: float | None = None) -> Prediction:
    """Predict from ``state`` (not modified) at a constant speed (default: the state's);
    a model the ensemble kernel steps (fast engine, coefficient water) runs it as a
    one-member ensemble (the compiled measurements, test_prediction_ensemble), any
    other one step by step."""
    from floating_bridge_twin.analysis.prediction_ensemble import predict_members, supported
    horizon_s, lookahead_m, dt_s = _check_common(model, state, horizon_s, lookahead_m, dt_s)
    v = state.vehicle_speed if speed_m_s is None else _positive(speed_m_s, 'speed_m_s', 'm/s',
                                                                 True)
    if supported(model):
        gen = predict_members(model, state, [v], horizon_s, lookahead_m, dt_s, keep=(0,))
    else:
        gen = _predict_gen(model, state, v, horizon_s, lookahead_m, dt_s)
    res = run_to_end(gen)
    return Prediction(**res[0]) if isinstance(res, list) else res


def run_to_end(gen: Generator):
    """Run a prediction or advice generator (``_predict_gen``, ``_advise_gen``, ...) to its
    end in one go and return its value (what :class:`AdviceJob` does in time slices)."""
    try:
        while True:
            next(gen)
    except StopIteration as done:
        return done.value


def _advice_result(model, state, threshold_m, floor_m_s, preds, p_top, ok, adv, p_adv,
                   limits) -> Advice:
    if limits is None:
        reason = '' if ok else (f'predicted accumulation {p_adv.accumulation_m * 100:.1f} cm '
                                f'at the floor {floor_m_s:g} m/s')
    else:
        reason = p_adv.reason if ok else (f'at the floor {floor_m_s:g} m/s: {p_adv.reason}')
    return Advice(adv, float(state.vehicle_speed), p_top.accumulation_m, p_adv.accumulation_m,
                  threshold_m, floor_m_s, ok, len(preds), sum(p.steps for p in preds),
                  float(state.t), tuple(preds), p_adv.crossing_class, reason)


def _good(limits, limit_m):
    if limits is not None:
        return lambda p: p.crossing_class == NORMAL
    return lambda p: p.accumulation_m < limit_m


def _transition(speeds, flags) -> int:
    """The highest i with flags[i] good and flags[i + 1] bad (flags[0] good, flags[-1] bad)."""
    return max(i for i in range(len(flags) - 1) if flags[i] and not flags[i + 1])


#: Candidate speeds per ensemble of the advice (members per level, benchmarks/README.md
#: "ensemble advice" for the choice): the first level is the floor and ADVICE_MEMBERS - 1
#: speeds above it, every later one ADVICE_MEMBERS speeds inside the interval kept.
ADVICE_MEMBERS = 3


def _advise_gen(model, state, threshold_m, floor_m_s, top_m_s, horizon_s, lookahead_m, dt_s,
                tol_m_s, margin_m, table=None, limits=None,
                members: int | None = None, allow=None) -> Generator[int, None, Advice]:
    """The advice by candidate speeds as ensemble members (module doc): the top alone;
    if it is not good, the floor and ``members - 1`` equally spaced speeds above it in one
    ensemble, then ``members`` speeds inside the highest interval whose lower end is good
    and upper end bad, in one ensemble, until that interval is within tol. Same guarantee
    as the bisection (``members = 1`` is the bisection): the advice is a simulated good
    speed and a simulated bad speed lies at most tol above it."""
    from floating_bridge_twin.analysis.prediction_ensemble import predict_members, supported
    k = ADVICE_MEMBERS if members is None else max(int(members), 1)
    preds = []
    limit = threshold_m - margin_m
    good = _good(limits, limit)
    ensemble = supported(model)

    def run(speeds, keep=()):
        if ensemble:
            ds = yield from predict_members(model, state, speeds, horizon_s, lookahead_m,
                                            dt_s, table, limits, limit_m=limit, keep=keep,
                                            allow=allow)
            ps = [Prediction(**d) for d in ds]
        else:
            ps = []
            for v in speeds:
                p = yield from _predict_gen(model, state, v, horizon_s, lookahead_m, dt_s,
                                            table, limits)
                ps.append(p)
        preds.extend(ps)
        return ps

    (p_top,) = yield from run([top_m_s], keep=(0,))      # the top runs its whole horizon
    if good(p_top) or top_m_s <= floor_m_s:
        ok, adv, p_adv = good(p_top), top_m_s, p_top
    else:
        span = top_m_s - floor_m_s
        grid = [floor_m_s + span * i / k for i in range(k)]
        ps = yield from run(grid, keep=(0,))             # the floor too (it may be the answer)
        if not good(ps[0]):
            ok, adv, p_adv = False, floor_m_s, ps[0]
        else:
            ok = True
            speeds, cands = grid + [top_m_s], ps + [p_top]
            while True:
                i = _transition(speeds, [good(p) for p in cands])
                lo, hi, p_adv, p_hi = speeds[i], speeds[i + 1], cands[i], cands[i + 1]
                if hi - lo <= tol_m_s:
                    break
                fine = [0.5 * (lo + hi)] if k == 1 else \
                    [lo + (hi - lo) * j / (k + 1) for j in range(1, k + 1)]
                ps = yield from run(fine)
                speeds, cands = [lo] + fine + [hi], [p_adv] + ps + [p_hi]
            adv = lo
    return _advice_result(model, state, threshold_m, floor_m_s, preds, p_top, ok, adv, p_adv,
                          limits)


def _bisect_gen(model, state, threshold_m, floor_m_s, top_m_s, horizon_s, lookahead_m, dt_s,
                tol_m_s, margin_m, table=None, limits=None) -> Generator[None, None, Advice]:
    """The advice by bisection, one prediction at a time (the previous algorithm: top,
    floor, then halving [floor, top] to tol); kept as the check of the ensemble advice
    (test_prediction_ensemble)."""
    preds = []
    good = _good(limits, threshold_m - margin_m)

    def run(v):
        p = yield from _predict_gen(model, state, v, horizon_s, lookahead_m, dt_s, table,
                                    limits)
        preds.append(p)
        return p

    p_top = yield from run(top_m_s)
    if good(p_top) or top_m_s <= floor_m_s:
        ok = good(p_top)
        adv, p_adv = top_m_s, p_top
    else:
        p_lo = yield from run(floor_m_s)
        if not good(p_lo):
            ok, adv, p_adv = False, floor_m_s, p_lo
        else:
            ok, lo, hi, p_adv = True, floor_m_s, top_m_s, p_lo
            while hi - lo > tol_m_s:
                mid = 0.5 * (lo + hi)
                p = yield from run(mid)
                if good(p):
                    lo, p_adv = mid, p
                else:
                    hi = mid
            adv = lo
    return _advice_result(model, state, threshold_m, floor_m_s, preds, p_top, ok, adv, p_adv,
                          limits)


_TABLES: dict = {}


def cached_table(model, mass_kg: float):
    """The table :func:`table_for` made for this model and mass, or None."""
    hit = _TABLES.get((id(model), float(mass_kg)))
    return hit[1] if hit is not None and hit[0] is model and hit[1].complete else None


def table_for(model, mass_kg: float, *, build: bool = True):
    """The static table of the model for exactly this mass (built on first use, ~1.6 s
    of CPU at N = 15; kept for the process's life, a few per model). ``build=False``
    returns it unfilled (the caller runs ``fill()``; it is kept once complete)."""
    from floating_bridge_twin.analysis.static_table import StaticTable
    hit = cached_table(model, mass_kg)
    if hit is not None:
        return hit
    if len(_TABLES) > 16:
        _TABLES.clear()
    tbl = StaticTable.for_model(model, [max(float(mass_kg), 1.0)], build=build)
    _TABLES[(id(model), float(mass_kg))] = (model, tbl)
    return tbl


def _advice_args(model, state, threshold_m, floor_m_s, top_m_s, horizon_s, lookahead_m, dt_s,
                 tol_m_s, margin_m, table=None, limits=None):
    horizon_s, lookahead_m, dt_s = _check_common(model, state, horizon_s, lookahead_m, dt_s)
    threshold_m = _positive(threshold_m, 'threshold_m', 'm')
    floor_m_s = _positive(floor_m_s, 'floor_m_s', 'm/s', True)
    tol_m_s = _positive(tol_m_s, 'tol_m_s', 'm/s')
    margin_m = _positive(margin_m, 'margin_m', 'm', True)
    if margin_m >= threshold_m:
        raise InputError(f'margin_m ({margin_m:g} m) must be < threshold_m ({threshold_m:g} m)')
    top = abs(state.vehicle_speed) if top_m_s is None else _positive(top_m_s, 'top_m_s', 'm/s',
                                                                      True)
    return (model, state.copy(), threshold_m, floor_m_s, max(top, floor_m_s), horizon_s,
            lookahead_m, dt_s, tol_m_s, margin_m, table, limits)


def advise(model, state: State, *, threshold_m: float, floor_m_s: float = 1.0,
           top_m_s: float | None = None, horizon_s: float = 3.0, lookahead_m: float = 30.0,
           dt_s: float | None = None, tol_m_s: float = 0.25, margin_m: float = 0.002,
           table=None, limits=None) -> Advice:
    """The highest speed in [floor, top] predicted to keep the accumulation below threshold
    (with ``limits``: the crossing class normal, module doc)."""
    job = AdviceJob(model, state, threshold_m=threshold_m, floor_m_s=floor_m_s, top_m_s=top_m_s,
                    horizon_s=horizon_s, lookahead_m=lookahead_m, dt_s=dt_s, tol_m_s=tol_m_s,
                    margin_m=margin_m, table=table, limits=limits)
    while job.result is None:
        job.run(1 << 30)
    return job.result


class AdviceJob:
    """An :func:`advise` computation that can be run a few core steps at a time.

    ``step_s_sum`` / ``step_s_n``: wall time (s) and count of the steps timed so far
    (their mean is :attr:`mean_step_s`); a :class:`SpeedAdvisor` carries them from one
    job to the next, so a new job knows the step cost from its first step on.
    """

    def __init__(self, model, state: State, **kw):
        args = _advice_args(model, state, kw.pop('threshold_m'), kw.pop('floor_m_s', 1.0),
                            kw.pop('top_m_s', None), kw.pop('horizon_s', 3.0),
                            kw.pop('lookahead_m', 30.0), kw.pop('dt_s', None),
                            kw.pop('tol_m_s', 0.25), kw.pop('margin_m', 0.002),
                            kw.pop('table', None), kw.pop('limits', None))
        if kw:
            raise InputError(f'AdviceJob: unknown argument(s) {sorted(kw)}')
        self._allow = [1 << 30]       # steps the next slice may take (run() sets it)
        self._gen = _advise_gen(*args, allow=self._allow)
        self.result: Advice | None = None
        self.steps = 0
        self.step_s_sum = 0.0
        self.step_s_n = 0

    @property
    def mean_step_s(self) -> float:
        """Running mean wall time of one step (s); nan before the first."""
        return self.step_s_sum / self.step_s_n if self.step_s_n else math.nan

    def run(self, max_steps: int, wall_budget_s: float | None = None) -> Advice | None:
        """Advance by at most max_steps steps within wall_budget_s (s) of wall time (a
        step: one core step of a one-at-a-time prediction, or one step of every member of
        the ensemble, taken by the compiled call in slices of up to 50).

        No step is started that the running mean step time says would end past the
        budget (so a budget below one mean step runs none; before any step has been
        timed one slice is taken); the budget is also checked after each slice."""
        if self.result is not None:
            return self.result
        perf = time.perf_counter
        t_end = None if wall_budget_s is None else perf() + wall_budget_s
        max_steps, taken = max(int(max_steps), 1), 0
        while taken < max_steps:
            t = perf()
            allow = max_steps - taken
            if t_end is not None and self.step_s_n:
                fit = (t_end - t) / max(self.mean_step_s, 1e-12)   # steps that fit (inf ok)
                if fit < 1.0:
                    break
                if fit < allow:
                    allow = int(fit)
            self._allow[0] = allow
            try:
                k = next(self._gen)
            except StopIteration as done:
                self.result = done.value
                return self.result
            t1 = perf()
            k = 1 if k is None else int(k)
            self.step_s_sum += t1 - t
            self.step_s_n += k
            self.steps += k
            taken += k
            if t_end is not None and t1 >= t_end:
                break
        return None

