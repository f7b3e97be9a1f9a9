"""The crossing loop in one compiled call (numba, ``cache=True``): many fast steps of a
constant-speed crossing (a convoy's rows included), the node displacements, the
accumulation tracker and the history, with no Python between the steps.

:func:`crossing_kernel` runs steps ``i0 .. i1 - 1`` of a crossing. Each step is
exactly what ``analysis.simulate``'s Python loop does with the fast engine, in the same
order and with the same floating-point operations, so the two agree bit for bit:

1. :func:`fast_step_kernel.step_kernel` on (q, dq, stop sides, the vehicle table);
2. :func:`engines.commit`'s update: q, dq, sides, impulses, then every vehicle row
   ``x += v dt + a dt^2 / 2``, ``v += a dt``, then ``t += dt``;
3. the node displacements (N+1,) m of ``state.node_displacements``: heights
   ``z_0 = q_0``, ``z_j = q_0 + sum_k -l sin(theta_k)`` (sequential sums, as numpy's
   cumsum) minus the unloaded equilibrium height;
4. the accumulation tracker's update (``analysis.accumulation.AccumulationTracker``,
   docs/physics.md section 8): per node the minimum and maximum, and the largest
   displacement (and its time) while the lead vehicle's front
   ``x + footprint / 2`` has not reached the node;
5. the most hinges at their stops in one step, and the history rows.

:class:`CompiledCrossing` holds the arrays between calls, so a caller runs a crossing
in chunks (progress reports and KeyboardInterrupt between them) and writes the result
back into its :class:`~floating_bridge_twin.core.state.State` at the end.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from floating_bridge_twin.core.engines.fast_common import advance_vehicles
from floating_bridge_twin.core.engines.fast_layout import OK, P_L
from floating_bridge_twin.core.engines.fast_step_kernel import step_kernel

__all__ = ['crossing_kernel', 'CompiledCrossing']


@njit(cache=True)
def crossing_kernel(par, q, dq, side, imp, veh, dt, clock, counts, i0, i1, keep_history,
                    node_x, half_footprint, z_eq, acc, acc_t, d_min, d_max, disp,
                    t_hist, x_hist, d_hist, stats):
    """Steps ``i0 .. i1 - 1`` of a crossing (module doc), in place.

    par: ``fast.params``; q, dq (n,), side (N-1,) int8, imp (N-1,) N m s: the state,
    overwritten after every step; veh (K, 5): the vehicle table (row 0 the lead),
    advanced kinematically; dt (s); clock (1,): t (s); counts (2,) int64: steps taken,
    most hinges at their stops in one step; keep_history: write rows i of t_hist (K',) s,
    x_hist (K',) m (the lead's abscissa) and d_hist (K', N+1) m; node_x (N+1,) m,
    half_footprint (m, the lead's), z_eq (m): the tracker's node abscissae, half the
    footprint and the unloaded node height; acc, acc_t, d_min, d_max (N+1,): the
    tracker's accumulation (m), its time (s), minimum and maximum (m); disp (N+1,):
    the last step's displacements (m); stats (2,) int64: the QP sweeps (as the step).
    Returns ``(status, i)``: OK and i1, or the step kernel's status and the index of the
    step that failed (the state then holds the last good step)."""
    n = q.shape[0]
    N = n - 1
    h = side.shape[0]
    K = veh.shape[0]
    l = par[P_L]
    q_out = np.empty(n)
    dq_out = np.empty(n)
    side_out = np.empty(h, dtype=np.int8)
    imp_out = np.empty(h)
    t = clock[0]
    for i in range(i0, i1):
        st = step_kernel(par, q, dq, side, veh, dt, q_out, dq_out, side_out, imp_out, stats)
        if st != OK:
            clock[0] = t
            return st, i
        stops = 0
        for k in range(h):
            side[k] = side_out[k]
            imp[k] = imp_out[k]
            if side_out[k] != 0:
                stops += 1
        for j in range(n):
            q[j] = q_out[j]
            dq[j] = dq_out[j]
        advance_vehicles(veh, K, dt)
        t = t + dt
        counts[0] += 1
        if stops > counts[1]:
            counts[1] = stops
        # node displacements (state.node_displacements, kinematics.node_heights)
        # (running sums started from their first term, as cumsum: signed zeros kept)
        q0 = q[0]
        disp[0] = q0 - z_eq
        theta = q[1]
        zsum = (-l) * math.sin(theta)
        disp[1] = (q0 + zsum) - z_eq
        for k in range(1, N):
            theta = theta + q[k + 1]
            zsum = zsum + (-l) * math.sin(theta)
            disp[k + 1] = (q0 + zsum) - z_eq
        # the accumulation tracker (AccumulationTracker.update)
        front = veh[0, 0] + half_footprint
        for j in range(n):
            d = disp[j]
            m0 = d_min[j]
            if not (m0 <= d or math.isnan(m0)):
                d_min[j] = d
            m1 = d_max[j]
            if not (m1 >= d or math.isnan(m1)):
                d_max[j] = d
            if node_x[j] > front and d > acc[j]:
                acc[j] = d
                acc_t[j] = t
        if keep_history:
            t_hist[i] = t
            x_hist[i] = veh[0, 0]
            for j in range(n):
                d_hist[i, j] = disp[j]
    clock[0] = t
    return OK, i1


class CompiledCrossing:
    """A fast-engine crossing run by :func:`crossing_kernel` in chunks.

    ``model``, ``state`` (its arrays are copied in; :meth:`finish` writes the result
    back), the tracker's arrays ``node_x, accumulation, accumulation_time, minimum,
    maximum`` (N+1,) (updated in place), ``half_footprint_m`` and the history arrays
    ``t_hist, x_hist (K',), d_hist (K', N+1)`` (written when ``keep_history``).
    """

    def __init__(self, model, state, *, node_x, half_footprint_m: float, accumulation,
                 accumulation_time, minimum, maximum, t_hist, x_hist, d_hist,
                 keep_history: bool):
        from floating_bridge_twin.core.engines import fast
        from floating_bridge_twin.core.state import equilibrium_node_height
        from floating_bridge_twin.core.vehicle import vehicle_table
        n = model.pontoons + 1
        self.model = model
        self.state = state
        self.par = fast.params(model)
        self.q = np.array(state.q, dtype=np.float64)
        self.dq = np.array(state.dq, dtype=np.float64)
        self.side = np.array(state.stop_side, dtype=np.int8)
        self.imp = np.array(state.stop_impulse, dtype=np.float64)
        if self.q.shape != (n,) or self.dq.shape != (n,) or self.side.shape != (n - 2,):
            from floating_bridge_twin.core.errors import InputError
            raise InputError(f'state arrays must have shapes q, dq ({n},) and stop_side '
                             f'({n - 2},) for {model.pontoons} pontoons, got {self.q.shape}, '
                             f'{self.dq.shape}, {self.side.shape}')
        self.veh = np.ascontiguousarray(vehicle_table(model, state), dtype=np.float64)
        self.clock = np.array([float(state.t)])
        self.counts = np.zeros(2, dtype=np.int64)
        self.z_eq = float(equilibrium_node_height(model))
        self.tracker = (np.ascontiguousarray(node_x, dtype=np.float64), float(half_footprint_m),
                        accumulation, accumulation_time, minimum, maximum)
        self.disp = np.empty(n)
        self.hist = (t_hist, x_hist, d_hist)
        self.keep_history = bool(keep_history)
        self.stats = fast.QP_SWEEPS
        self._message = fast.status_message

    @property
    def max_stops(self) -> int:
        """The most hinges at their stops after one step so far."""
        return int(self.counts[1])

    @property
    def displacements(self) -> np.ndarray:
        """The last step's node displacements (N+1,) m (a copy)."""
        return self.disp.copy()

    def advance(self, i0: int, i1: int) -> None:
        """Run steps i0 .. i1 - 1 (history rows i0 .. i1 - 1; row 0 is the start).
        Raises :class:`NumericalError` as the fast step does, with the state of the last
        good step written back."""
        node_x, half, acc, acc_t, d_min, d_max = self.tracker
        t_hist, x_hist, d_hist = self.hist
        st, i = crossing_kernel(self.par, self.q, self.dq, self.side, self.imp, self.veh,
                                float(self.model.dt), self.clock, self.counts, int(i0), int(i1),
                                self.keep_history, node_x, half, self.z_eq, acc, acc_t, d_min,
                                d_max, self.disp, t_hist, x_hist, d_hist, self.stats)
        if st != OK:
            from floating_bridge_twin.core.errors import NumericalError
            self.finish()
            raise NumericalError(f'{self._message(st)} at t = {self.state.t:.6f} s '
                                 f'(fast engine)')

    def finish(self):
        """Write the crossing's state into ``state`` (as ``engines.commit`` leaves it after
        the same steps); returns the state."""
        s = self.state
        s.q = self.q.copy()
        s.dq = self.dq.copy()
        s.stop_side = self.side.copy()
        s.stop_impulse = self.imp.copy()
        s.vehicle_x = float(self.veh[0, 0])
        s.vehicle_speed = float(self.veh[0, 1])
        s.extra_vehicles = self.veh[1:].copy()
        s.t = float(self.clock[0])
        s.steps = s.steps + int(self.counts[0])
        self.counts[0] = 0
        return s
