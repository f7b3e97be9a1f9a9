"""What one tick of the twin publishes: the state assessed, the advice's slice, the warning due.

:class:`OutputsMixin` is the part of :class:`~floating_bridge_twin.runtime.twin.Twin` that
turns the state after a tick's core steps into :class:`Outputs` (plain data the node
converts and publishes): the chain geometry, the wave detector's assessment, the crossing
class (:mod:`~floating_bridge_twin.runtime.crossing_monitor`), the speed advice in the
tick's slack, the gate of the wave warning (``runtime/warning_gate.py``) and which
periodic outputs are due. With pontoon sensors assimilated
(:mod:`~floating_bridge_twin.runtime.sensor_fusion`) the published chain, the detector
and the crossing class read the posterior mean instead of the open-loop core state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from floating_bridge_twin.analysis.detector import ERROR, OK, WARN, Assessment
from floating_bridge_twin.core.kinematics import chain_geometry
from floating_bridge_twin.runtime.health import Status
from floating_bridge_twin.runtime.warning_gate import (stale_inputs, stale_message,
                                                       vehicle_state_problem)

__all__ = ['OutputsMixin', 'Outputs', 'WaveWarning', 'STALE', 'LEVEL_TEXT',
           'ADVICE_BUDGET_FRACTION', 'ADVICE_DEADLINE_FRACTION', 'ADVICE_SIM_STEPS']

#: Speed advice in the tick: wall-time slice (fraction of the period), no later than this
#: fraction of the period after the tick started, and the steps per tick under sim time.
ADVICE_BUDGET_FRACTION = 0.2
ADVICE_DEADLINE_FRACTION = 0.6
ADVICE_SIM_STEPS = 20
#: Level of a wave warning whose inputs are stale (diagnostic_msgs STALE).
STALE = 3
LEVEL_TEXT = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR', STALE: 'STALE'}


@dataclass
class WaveWarning:
    """A wave warning due this tick: ``level`` (STALE when inputs are stale or the
    vehicle's state is unknown, rejected or implausible (``runtime/warning_gate.py``),
    else the assessed one), whether it ``changed``, the advisor's key/values ``extra``,
    the ``stale`` topics (never empty when STALE) and, when STALE, the
    ``stale_message`` replacing the assessment's."""

    level: int
    changed: bool
    extra: dict
    stale: list
    stale_message: str = ''


@dataclass
class Outputs:
    """What one tick publishes: the state's coordinates ``q`` (the twin's own array: convert
    it before the next tick), the chain geometry ``kin``, the vehicle (x m, nan without
    one), the assessment, the advised speed (m/s), and what is due: the warning (or
    None), the markers (bool), node health (or None), the convoy's advised speeds (m/s
    per row of ``vehicles``, with the warning, once computed; else None); with sensors
    and a posterior, ``q`` and ``kin`` are the posterior mean's and ``std_m`` (N+1,) m
    the spread of the node displacements (else None)."""

    q: np.ndarray
    kin: object
    vehicle_x_m: float
    has_vehicle: bool
    assessment: Assessment
    advised_speed_m_s: float
    warning: WaveWarning | None
    markers: bool
    health: Status | None
    convoy_speeds_m_s: tuple | None = None
    std_m: np.ndarray | None = None


class OutputsMixin:
    """The outputs of a tick (module doc); mixed into Twin, whose attributes it uses."""

    def _outputs(self, now_ns: int, tick_start_s: float | None) -> Outputs | None:
        """Assess the state and run the advisor; ``tick_start_s`` (wall s): the advisor
        gets only the slack before ADVICE_DEADLINE_FRACTION of the period after it; None
        (a tick that carries a backlog) gives it nothing (sim time: fixed steps)."""
        m, st = self.model, self.state
        if not st.is_finite():          # never publish NaN (the core refuses such steps)
            return None
        fusion = self.fusion
        post = fusion.posterior(now_ns) if fusion is not None else None
        view = st
        if post is not None:
            # the posterior mean in place of the open-loop chain for what is published
            # and assessed (the advice still predicts from the core's full state)
            view = st.copy()
            view.q, view.stop_side = post.q_mean.copy(), post.stop_side.copy()
        # positions only (theta, node x/z), bit-equal to kinematics() without its 4x4
        # matrices (0.26 ms per tick at N = 1000)
        kin = chain_geometry(view.q, m.pontoon_length)
        has = self.has_vehicle
        vx = st.vehicle_x if has else math.nan
        est = self.tracker.estimate(now_ns)
        speed = est.speed_m_s
        a = self.detector.update(m, view.q, view.stop_side, vx, has, kin, t_s=st.t,
                                 speed_m_s=speed)
        self.last_assessment = a
        if self.sim_time:
            adv_wall, adv_steps = math.inf, ADVICE_SIM_STEPS
        else:
            adv_wall, adv_steps = ADVICE_BUDGET_FRACTION * self.period_s, 1 << 30
            if tick_start_s is None:
                adv_wall = 0.0                          # catching up: no advice step
            else:
                slack = ADVICE_DEADLINE_FRACTION * self.period_s - (self._wall() - tick_start_s)
                adv_wall = min(adv_wall, slack)        # <= 0: no advice step this tick
        adv_wall = self._build_static(st, has, adv_wall)
        table = self.static_table if self._table_fits(st) else None
        qs = self._classify(a, view, has, table)
        # time-sliced advice without the table yet: the excess is unknown to it (the
        # other quantities count); the worker builds its own table
        adv = self.advisor.advised_speed(m, st, speed, has, adv_wall, adv_steps, table)
        periodic = self._due('_last_warning_ns', now_ns, 1.0 / self.p['markers_hz'])
        stale = self._stale_inputs(now_ns)
        # the gate: never OK (nor WARN/ERROR) on a vehicle state the twin cannot vouch for
        problem = vehicle_state_problem(has_vehicle=est.has_position, x_m=est.x_m,
                                        speed_m_s=speed, bridge_length_m=m.bridge_length,
                                        last_rejected=self.last_rejected)
        topics = stale + ([problem[0]] if problem and problem[0] not in stale else [])
        level = STALE if topics else a.level
        warning = convoy = None
        if periodic or level != self._last_level:
            changed = level != self._last_level and self._last_level is not None
            ckeys, convoy = self._convoy_keys(now_ns)
            extra = {**self._class_keys(qs, table), **self.advisor.keys(st.t), **ckeys}
            if fusion is not None:
                extra.update(fusion.warning_keys(post))
            warning = WaveWarning(level, changed, extra, topics, stale_message(
                stale, problem, self.last_input_ns, now_ns, self.p['stale_after_s'],
                a.message) if topics else '')
            self._last_level = level
        markers = self._due('_last_markers_ns', now_ns, 1.0 / self.p['markers_hz'])
        health = self.health(now_ns) if self._due('_last_diag_ns', now_ns, 1.0) else None
        return Outputs(view.q, kin, vx, has, a, adv, warning, markers, health, convoy,
                       None if post is None else post.std_m)

    def _due(self, attr: str, now_ns: int, period_s: float) -> bool:
        last = getattr(self, attr)
        if last is None or now_ns - last >= period_s * 1e9 * 0.999 or now_ns < last:
            setattr(self, attr, now_ns)
            return True
        return False

    def _stale_inputs(self, now_ns: int) -> list[str]:
        return stale_inputs(self.last_input_ns, self._first_tick_ns, now_ns,
                            self.p['stale_after_s'])
