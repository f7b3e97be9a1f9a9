"""The crossing class and the convoy input of the running twin (no rclpy).

:class:`CrossingMixin` is the part of :class:`~floating_bridge_twin.runtime.twin.Twin`
that turns each tick's state into a crossing class (analysis/crossing.py): the static
table of the vehicle's mass (analysis/static_table.py), from the advice worker or
built in slices of the tick's advice time; the quantities ahead of every vehicle; the class with its hysteresis, which
sets the wave warning's level and message; and the ``vehicles`` input (a convoy,
io/contract.py), whose rows are put on the state before every core step, with its
per-vehicle speed advice and column spacing (runtime/convoy_advice.py), asked for only
when a wave warning is due (markers_hz), never in the steps.
"""

from __future__ import annotations

import numpy as np

from floating_bridge_twin.analysis.crossing import (CLASS_LEVEL, CLASS_NAMES, DOCTRINE,
                                                    Quantities, assess)
from floating_bridge_twin.analysis.detector import LEVEL_NAMES, Assessment
from floating_bridge_twin.analysis.static_table import StaticTable
from floating_bridge_twin.core.errors import BridgeTwinError, InputError
from floating_bridge_twin.runtime.convoy_advice import column_spacing_m

__all__ = ['CrossingMixin', 'STATIC_SIM_CHUNKS', 'MAX_CONVOY']

#: Static table for the vehicle's mass (analysis/static_table.py): with an advice worker
#: the worker builds it and hands it over (a build in the ticks starves the niced child:
#: its first advice came 16 s instead of 6 s after the vehicle on the loaded test
#: machine); without one, built in half of the tick's advice slice; under sim time this
#: many 25-step settling chunks per tick.
STATIC_SIM_CHUNKS = 8
#: Most vehicles a ``vehicles`` message may carry.
MAX_CONVOY = 64
#: Rejected ``vehicles`` messages are logged at most this often (s).
REJECTION_LOG_EVERY_S = 5.0


class CrossingMixin:
    """Crossing class, static table and convoy input of the twin (module doc). Uses the
    twin's ``model``, ``state``, ``p``, ``sim_time``, ``classes``, ``impacts``,
    ``static_table``, ``_static_build``, ``convoy``, ``convoy_advisor``, ``advisor``,
    ``_log`` and ``_wall``."""

    def _convoy_keys(self, now_ns: int) -> tuple[dict, tuple | None]:
        """The live convoy's warning keys and advised speeds (m/s, rows' order; None
        until computed); ({}, None) without a live convoy. Dead-reckons the rows to the
        clock time now_ns (ns) for the column's spacing."""
        c = self.convoy
        if c is None or (now_ns - c[0]) * 1e-9 > self.p['stale_after_s']:
            return {}, None
        rows = c[1]
        adv = self.convoy_advisor.update(rows[:, 3])
        sp = column_spacing_m(rows[:, 1] + rows[:, 2] * ((now_ns - c[0]) * 1e-9))
        return self.convoy_advisor.keys(adv, sp), None if adv is None else adv.speeds_m_s

    def on_vehicles(self, t_ns: int, data, rows: int | None = None) -> bool:
        """A ``vehicles`` message received at clock time t_ns (ns): flat row-major data of
        K rows (id, x m, speed m/s, mass kg) (io/contract.py). A bad one is dropped,
        counted and logged (False); the node keeps running."""
        self.convoy_received += 1
        try:
            arr = np.asarray(data, dtype=float)
            if arr.size % 4 or (rows is not None and arr.size != 4 * rows):
                raise InputError(f'vehicles: {arr.size} values are not rows of (id, x_m, '
                                 'speed_m_s, mass_kg)')
            arr = arr.reshape(-1, 4)
            if not 1 <= arr.shape[0] <= MAX_CONVOY:
                raise InputError(f'vehicles: {arr.shape[0]} rows, expected 1..{MAX_CONVOY}')
            if not np.all(np.isfinite(arr)):
                raise InputError('vehicles: every value must be finite (m, m/s, kg)')
            if np.any(arr[:, 3] < 0.0) or np.any(arr[:, 3] > 1.0e7):
                raise InputError('vehicles: mass_kg must be in [0, 1e7] kg')
            if np.any(np.abs(arr[:, 2]) > 100.0):
                raise InputError('vehicles: |speed_m_s| must be <= 100 m/s')
        except (TypeError, ValueError, InputError) as err:
            self.convoy_rejected += 1
            self._log('warning', f'rejected vehicles ({err}; {self.convoy_rejected} so far)',
                      key='rejected vehicles', every_s=REJECTION_LOG_EVERY_S)
            return False
        self.convoy = (int(t_ns), arr)
        return True

    def _apply_convoy(self, t_ns: int, own: bool) -> bool:
        """Put the live convoy (if fresh) on the state at clock time t_ns: with ``own``
        (vehicle/position live) all rows are the others, else the lead is the own vehicle.
        Returns whether the convoy gave the own vehicle."""
        st = self.state
        c = self.convoy
        if c is None or (t_ns - c[0]) * 1e-9 > self.p['stale_after_s']:
            if st.extra_vehicles.shape[0]:
                st.extra_vehicles = np.zeros((0, 5))
            return False
        dt_s = (t_ns - c[0]) * 1e-9
        rows = c[1]
        x = rows[:, 1] + rows[:, 2] * dt_s
        order = np.argsort(-x, kind='stable')
        lead = None if own else int(order[0])
        if lead is not None:
            st.vehicle_x, st.vehicle_speed = float(x[lead]), float(rows[lead, 2])
            st.vehicle_mass, st.vehicle_accel = float(rows[lead, 3]), 0.0
        keep = [i for i in order if i != lead]
        st.extra_vehicles = np.array([[x[i], rows[i, 2], 0.0, rows[i, 3],
                                       self.model.vehicle_footprint] for i in keep],
                                     dtype=float).reshape(-1, 5)
        return lead is not None

    # ------------------------------------------------------------------ classes
    def _table_fits(self, st) -> bool:
        t = self.static_table
        return t is not None and t.complete and t.mass_kg[-1] == max(st.vehicle_mass, 1.0)

    def _build_static(self, st, has: bool, wall_s: float) -> float:
        """Advance the static table of the vehicle's mass in the advice slice; returns
        the wall time (s) left to the advisor (sim time: STATIC_SIM_CHUNKS chunks)."""
        if not has or self._table_fits(st):
            return wall_s
        if self.advisor.worker is not None:
            # the advice worker builds it (in its own process, after its first answer)
            # and hands it over: no table work in the ticks
            t = self.advisor.static_table
            if t is not None and t.complete:
                self.static_table = t
            return wall_s
        mass = max(float(st.vehicle_mass), 1.0)
        if self._static_build is None or self._static_build[0] != mass:
            tbl = StaticTable.for_model(self.model, [mass], build=False)
            self._static_build = (mass, tbl, tbl.fill())
        _, tbl, gen = self._static_build
        t0 = self._wall()
        chunks = STATIC_SIM_CHUNKS if self.sim_time else 1 << 30
        budget = 0.5 * wall_s             # the advisor keeps the other half
        try:
            for _ in range(chunks):
                if not self.sim_time and self._wall() - t0 >= budget:
                    break
                next(gen)
        except StopIteration:
            self.static_table, self._static_build = tbl, None
        except BridgeTwinError as err:
            self._log('warning', f'static table for {mass:g} kg failed ({err}); the dynamic '
                                 'excess stays unknown', key='static table', every_s=60.0)
            self._static_build = None
        if self.sim_time:
            return wall_s
        return max(wall_s - (self._wall() - t0), 0.0)

    def _classify(self, a: Assessment, st, has: bool, table) -> Quantities:
        """The crossing class of this tick (analysis/crossing.py): sets the assessment's
        level (its class's diagnostic level) and message (why), keeping the uplift level
        of the detector as ``accumulation_level``."""
        impact = self.impacts.take()
        if has:
            qs = assess(self.model, table, st.q, st.stop_side, st.vehicle_x,
                        st.vehicle_mass, self.p['lookahead_m'], impact)
            L = self.model.bridge_length
            for x, _v, _a, mass, _f in st.extra_vehicles:     # ahead of each on the bridge
                if 0.0 <= x <= L:
                    o = assess(self.model, None, st.q, st.stop_side, float(x), float(mass),
                               self.p['lookahead_m'], impact)
                    qs = Quantities(qs.excess_ahead_m, max(qs.grade_percent, o.grade_percent),
                                    qs.freeboard_m, qs.keel_depth_m, qs.impact_rad_s)
        else:
            qs = Quantities()
        self._accumulation_level = a.level
        c = self.classes.update(qs, st.t)
        self.last_quantities = qs
        a.level = CLASS_LEVEL[c]
        why = self.classes.reason or 'normal: no vehicle on the bridge'
        if table is None and has:
            why += ' (dynamic excess unknown: static table being built)'
        a.message = f'crossing class {why}; {a.message}'
        return qs

    def _class_keys(self, qs: Quantities, table) -> dict:
        return {'crossing_class': CLASS_NAMES[self.classes.cls],
                'class_quantity': self.classes.which or 'none',
                'accumulation_level': LEVEL_NAMES[self._accumulation_level],
                'dynamic_excess_ahead_m': float(qs.excess_ahead_m),
                'max_grade_percent': float(qs.grade_percent),
                'min_freeboard_m': float(qs.freeboard_m),
                'min_keel_depth_m': float(qs.keel_depth_m),
                'hinge_impact_rad_s': float(qs.impact_rad_s),
                'static_table_ready': table is not None,
                'doctrine_spacing_m': float(DOCTRINE[self.classes.cls][0]),
                'vehicles': int(self.has_vehicle) + int(self.state.extra_vehicles.shape[0])}
