"""Predictions at several speeds as members of one ensemble (the speed advice's candidates).

The candidate speeds of one advice start from the same state and differ only in the lead
vehicle's speed; each is a member of an
:class:`~floating_bridge_twin.core.ensemble.EnsembleState`, and the compiled
:func:`~floating_bridge_twin.core.engines.fast_ensemble.predict_kernel` steps them all and
measures, after every step, what :func:`floating_bridge_twin.analysis.prediction.predict`
measures (deck uplift ahead, per-node accumulation, hinge-stop impacts). The crossing-class
check (every ``check_every`` steps, :func:`~floating_bridge_twin.analysis.crossing.assess`)
runs here, vectorised over the members: pitches, node heights, freeboard, keel immersion
and grade as (M, N) arrays; the dynamic excess from the kernel's uplift minus the static
table's; ``classify`` only for the members whose class text changes.

A member whose outcome is decided (the accumulation already at the limit, or its class
above normal: neither can come back, they are running maxima) stops being stepped unless
it is in ``keep``; its prediction then covers the steps it ran (``steps``). Only
``engine: fast`` with ``hydro.model: coefficients`` (:func:`supported`); other models take
the one-prediction-at-a-time path of prediction.py.
"""

from __future__ import annotations

import math
from typing import Generator

import numpy as np

from floating_bridge_twin.analysis.crossing import _QUANTITIES, Quantities, classify
from floating_bridge_twin.core.engines import fast
from floating_bridge_twin.core.engines.ensemble import (EnsembleState, _checked_par,
                                                        raise_failed)
from floating_bridge_twin.core.engines.fast_ensemble import predict_kernel
from floating_bridge_twin.core.state import equilibrium_node_height

__all__ = ['supported', 'predict_members']


def supported(model) -> bool:
    """True when the ensemble kernel can step this model (fast engine, coefficients)."""
    return model.engine == 'fast' and model.hydro_model == 'coefficients'


#: Ensemble steps per compiled call (a slice of an AdviceJob): a multiple of check_every.
CHUNK_CHECKS = 5


def _limits_arrays(limits):
    """(thresholds (5, 3), signs (5,)) of ClassLimits in the order of ``crossing``'s
    quantities."""
    lim = np.array([getattr(limits, q) for q in _QUANTITIES], dtype=float)
    sign = np.array([_QUANTITIES[q][1] for q in _QUANTITIES], dtype=float)
    return lim, sign


def predict_members(model, state, speeds, horizon_s: float, lookahead_m: float, dt_s: float,
                    table=None, limits=None, check_every: int = 10, limit_m: float = math.inf,
                    keep=(), allow=None) -> Generator[int, None, list]:
    """Predict from ``state`` at each of ``speeds`` (m/s, constant, acceleration 0) over
    ``n = prediction_steps(horizon_s, dt_s)`` steps, all members in one ensemble; yields the
    number of ensemble steps taken after every compiled call (``CHUNK_CHECKS`` class checks
    of ``check_every`` steps), returns one dict of
    :class:`~floating_bridge_twin.analysis.prediction.Prediction` fields per speed.

    A member is decided bad and stops (unless its index is in ``keep``) once its
    accumulation reaches ``limit_m`` (m) or, with ``limits``, its class is above normal.
    ``allow`` (a one-item list, set by :class:`~floating_bridge_twin.analysis.prediction.
    AdviceJob`): at most that many steps in the next call."""
    speeds = [float(v) for v in speeds]
    M = len(speeds)
    n = max(int(round(horizon_s / dt_s)), 1)
    members = []
    for v in speeds:
        s = state.copy()
        s.vehicle_speed = v
        s.vehicle_accel = 0.0
        members.append(s)
    ens = EnsembleState.from_states(members, model)
    par = _checked_par(model, None, M)
    N1 = model.pontoons + 1
    acc = np.zeros((M, N1))
    best = np.zeros(M)
    best_x = np.full(M, math.nan)
    best_t = np.full(M, math.nan)
    status = np.zeros(M, dtype=np.int8)
    active = np.ones(M, dtype=np.bool_)
    keep_arr = np.zeros(M, dtype=np.bool_)
    keep_arr[list(keep)] = True
    peak = np.zeros(M)
    worst = np.zeros(M, dtype=np.int64)
    qsave = np.full((M, 5), math.nan)
    has_reason = np.zeros(M, dtype=np.bool_)
    im = np.zeros(M, dtype=np.int64)
    tm = np.zeros(M)
    tbl_x, tbl_nz, tbl_th = np.zeros(0), np.zeros((1, 1, N1)), np.zeros((1, 1, N1 - 1))
    cls = np.array([0.0, 0.5 * model.vehicle_footprint, check_every, model.bridge_length,
                    model.keel_z_in_pontoon])
    lim, sign = np.zeros((5, 3)), np.ones(5)
    if limits is not None:
        cls[0] = 1.0
        lim, sign = _limits_arrays(limits)
        if table is not None:
            tbl_x = np.ascontiguousarray(table.x_m, dtype=float)
            tbl_nz = np.ascontiguousarray(table.node_z, dtype=float)
            tbl_th = np.ascontiguousarray(table.theta, dtype=float)
            for m in range(M):      # the table's mass cell (its InputError when too heavy)
                im[m], tm[m] = table._weights(table.mass_kg, float(ens.vehicles[m, 0, 3]),
                                              'mass', 'kg')
    z_eq, e = equilibrium_node_height(model), model.deck_z_in_pontoon
    chunk = CHUNK_CHECKS * int(check_every)
    i = 0
    while i < n and active.any():
        k = min(chunk, n - i, max(int(allow[0]), 1) if allow is not None else chunk)
        predict_kernel(par, ens.q, ens.dq, ens.stop_side, ens.stop_impulse, ens.vehicles,
                       ens.n_vehicles, ens.t, ens.steps, dt_s, k, i, n, active, keep_arr,
                       lookahead_m, z_eq, e, float(limit_m), acc, best, best_x, best_t, cls,
                       lim, sign, tbl_x, tbl_nz, tbl_th, im, tm, peak, worst, qsave,
                       has_reason, status, fast.QP_SWEEPS)
        i += k
        if status.any():
            raise_failed(status, ens)
        yield k
    reason = [classify(Quantities(*(float(v) for v in qsave[m])), limits)[2]
              if limits is not None and has_reason[m] else '' for m in range(M)]
    return [dict(speed_m_s=speeds[m], horizon_s=n * dt_s, dt_s=dt_s,
                 accumulation_m=float(best[m]), x_m=float(best_x[m]), in_s=float(best_t[m]),
                 node_accumulation_m=acc[m].copy(), steps=int(ens.steps[m] - state.steps),
                 vehicle_x_end_m=float(ens.vehicles[m, 0, 0]), crossing_class=int(worst[m]),
                 reason=reason[m]) for m in range(M)]
