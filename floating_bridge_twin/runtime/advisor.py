"""Speed-advice scheduling for the running twin: one advice job kept going on the live state.

The computation is :func:`floating_bridge_twin.analysis.prediction.advise`; this module
decides when it runs: in time slices of the twin's ticks (:class:`AdviceJob`), or whole
in a worker process (:class:`~floating_bridge_twin.runtime.advice_worker.AdviceWorker`).
"""

from __future__ import annotations

import math
import time

from floating_bridge_twin.analysis.prediction import Advice, AdviceJob
from floating_bridge_twin.core.state import State

__all__ = ['SpeedAdvisor']


class SpeedAdvisor:
    """Keeps one advice job running on the live state, a time slice per call.

    ``tick(model, state, wall_budget_s)`` advances the running job (starting a new
    one from a copy of ``state`` when none is running; the job starts no step that its
    mean step time, carried across jobs, says would end past ``wall_budget_s``;
    ``wall_budget_s <= 0`` runs none) and returns the latest
    finished :class:`Advice` (or None before the first). ``age_s(t)`` is how old the
    state that advice was computed from is.

    With ``worker`` (an :class:`~floating_bridge_twin.runtime.advice_worker.AdviceWorker`) the
    same :func:`advise` runs whole in that process instead: ``tick`` only collects a
    finished advice and hands the worker a copy of ``state`` when it is idle and the
    last request is at least ``min_interval_s`` (s) old and at least its own duration
    divided by ``max_duty`` (so the child computes at most that fraction of the time;
    budget and step arguments unused, never blocking). A failed request is counted in
    ``errors`` and its message kept in ``last_error``.
    """

    def __init__(self, *, threshold_m: float, floor_m_s: float = 1.0, horizon_s: float = 3.0,
                 lookahead_m: float = 30.0, dt_s: float | None = 0.004, tol_m_s: float = 0.25,
                 margin_m: float = 0.002, worker=None, min_interval_s: float = 0.0,
                 max_duty: float = 1.0, limits=None):
        self.threshold_m, self.floor_m_s, self.horizon_s = threshold_m, floor_m_s, horizon_s
        self.lookahead_m, self.dt_s, self.tol_m_s = lookahead_m, dt_s, tol_m_s
        self.margin_m = margin_m
        self.limits = limits          # ClassLimits: class-based advice (prediction.py)
        self.static_table = None      # the worker's static table (its first with one)
        self.job: AdviceJob | None = None
        self.last: Advice | None = None
        self.completed = 0
        self._step_s = (0.0, 0)       # (sum s, count) of advice step times, across jobs
        self.worker = worker
        self.min_interval_s = float(min_interval_s)
        self.max_duty = float(max_duty)
        self._worker_s = 0.0          # wall time (s) the last request took, answer included
        self.errors = 0
        self.last_error: str | None = None
        self._discard = False         # the request in flight predates a reset()

    def reset(self) -> None:
        self.job, self.last = None, None
        self._discard = self.worker is not None and self.worker.busy

    def _kwargs(self) -> dict:
        return dict(threshold_m=self.threshold_m, floor_m_s=self.floor_m_s,
                    horizon_s=self.horizon_s, lookahead_m=self.lookahead_m, dt_s=self.dt_s,
                    tol_m_s=self.tol_m_s, margin_m=self.margin_m, limits=self.limits)

    def _collect(self) -> None:
        """Take the worker's finished result, if any (never blocking)."""
        res = self.worker.poll()
        if res is not None:
            self._worker_s = time.monotonic() - self.worker.submitted_at_s
            if self._discard:
                self._discard = False
            elif res[0] == 'ok':
                self.last = res[1]
                self.completed += 1
                if res[1].static_table is not None:
                    self.static_table = res[1].static_table
            else:
                self.errors += 1
                self.last_error = res[1]

    def _tick_worker(self, state: State):
        self._collect()
        wait_s = max(self.min_interval_s, self._worker_s / self.max_duty)
        if not self.worker.busy and self.worker.alive and \
                time.monotonic() - self.worker.submitted_at_s >= wait_s:
            self.worker.submit(state, **self._kwargs())
        return self.last

    def tick(self, model, state: State, wall_budget_s: float, max_steps: int = 1 << 30,
             table=None):
        if self.worker is not None:
            return self._tick_worker(state)
        if self.job is None:
            self.job = AdviceJob(model, state, **self._kwargs(), table=table)
            self.job.step_s_sum, self.job.step_s_n = self._step_s
        if wall_budget_s > 0.0:
            job = self.job
            res = job.run(max_steps, wall_budget_s)
            self._step_s = (job.step_s_sum, job.step_s_n)
            if res is not None:
                self.last, self.job = res, None
                self.completed += 1
        return self.last

    def age_s(self, t_s: float) -> float:
        return math.nan if self.last is None else t_s - self.last.state_t_s

    def advised_speed(self, model, state: State, speed_m_s: float, has_vehicle: bool,
                      wall_budget_s: float, max_steps: int = 1 << 30, table=None) -> float:
        """The node's advised speed (m/s): the latest advice; nan (nothing to publish)
        before one has been computed, with no vehicle, or once the vehicle has left the
        bridge (no job then)."""
        v = abs(float(speed_m_s)) if math.isfinite(speed_m_s) else 0.0
        if not has_vehicle or not state.is_finite() or state.vehicle_x > model.bridge_length:
            self.job = None
            if self.worker is not None:
                self._collect()               # an advice in flight still lands
            return math.nan
        live = state.copy()
        live.vehicle_speed = v
        res = self.tick(model, live, wall_budget_s, max_steps, table)
        return math.nan if res is None else min(res.advised_speed_m_s, max(v, res.floor_m_s))

    def keys(self, t_s: float) -> dict:
        """Key/values (units in the names) for the wave warning message."""
        a = self.last
        if a is None:
            return {'advice_available': False}
        return {'advice_available': True, 'advice_feasible': bool(a.feasible),
                'advice_age_s': float(t_s - a.state_t_s),
                'predicted_accumulation_m': float(a.predicted_at_current_m),
                'predicted_at_advised_m': float(a.predicted_at_advised_m),
                'prediction_horizon_s': float(self.horizon_s),
                'advice_floor_m_s': float(a.floor_m_s),
                'advice_class': _class_name(a.crossing_class),
                'advice_reason': a.reason or 'none'}


def _class_name(c: int) -> str:
    from floating_bridge_twin.analysis.crossing import CLASS_NAMES
    return CLASS_NAMES.get(c, '?')
