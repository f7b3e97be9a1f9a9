"""Pieces of a Moreau-Jean step shared by the fast engine's two step kernels (numba,
``cache=True``): the coefficient-model kernel (:func:`fast_step_kernel.step_kernel`,
per-link recursion and :func:`fast_qp.project`) and the ``hydro.model: bem`` kernel
(:func:`fast_bem.bem_kernel`, dense mass and :func:`fast_dense.project_dense`).

- :func:`stop_bounds`: the bounds of the hinge QP (docs/physics.md section 5) on the
  correction of the free velocity, its tolerance scale, and whether the free velocity
  already satisfies them with no stop held (the QP's shortcut);
- :func:`no_stops`: the step's velocity when no hinge stop acts;
- :func:`advance_positions`: ``q_out = q + dt v_next`` and the finiteness check;
- :func:`advance_vehicles`: the vehicles' constant-acceleration advance after a step (as
  ``engines.commit``), for the compiled loops of :mod:`fast_crossing` and
  :mod:`fast_ensemble`.

Same arithmetic, in the same order, as the code they replace, so the coefficient path stays
bit-identical (test/test_golden.py).
"""

from __future__ import annotations

import math

from numba import njit

from floating_bridge_twin.core.engines.fast_layout import NOT_FINITE, OK

__all__ = ['stop_bounds', 'no_stops', 'advance_positions', 'advance_vehicles']


@njit(cache=True)
def stop_bounds(vf, a, alpha0, dt, warm, tol, lo, hi):
    """Bounds lo, hi (h,) rad/s on the hinge-rate correction of the free velocity vf (n,)
    for hinge angles a (h,) rad, half play alpha0 (rad), step dt (s):
    ``(-alpha0 - a)/dt - vf[2:] <= y <= (alpha0 - a)/dt - vf[2:]``. Returns
    ``(scale, inside)``: the QP's tolerance ``tol * max(1, max |vf[2:]|, alpha0/dt)`` (rad/s)
    and True when no warm-started stop (warm (h,) int8) is held and y = 0 is feasible."""
    h = a.shape[0]
    vmax = 0.0
    for k in range(h):
        lo[k] = (-alpha0 - a[k]) / dt - vf[k + 2]
        hi[k] = (alpha0 - a[k]) / dt - vf[k + 2]
        vmax = max(vmax, abs(vf[k + 2]))
    scale = tol * max(1.0, vmax, alpha0 / dt)
    inside = True
    for k in range(h):
        if warm[k] != 0 or lo[k] > scale or hi[k] < -scale:
            inside = False
    return scale, inside


@njit(cache=True)
def no_stops(vf, v_next, side, impulse):
    """No stop acts: v_next = vf (n,), side (h,) int8 = 0, impulse (h,) N m s = 0."""
    for i in range(vf.shape[0]):
        v_next[i] = vf[i]
    for k in range(side.shape[0]):
        side[k] = 0
        impulse[k] = 0.0


@njit(cache=True)
def advance_positions(q, v_next, dt, q_out):
    """``q_out = q + dt v_next`` (n,); NOT_FINITE if any of q_out, v_next is not finite."""
    for i in range(q.shape[0]):
        q_out[i] = q[i] + dt * v_next[i]
        if not (math.isfinite(q_out[i]) and math.isfinite(v_next[i])):
            return NOT_FINITE
    return OK


@njit(cache=True)
def advance_vehicles(veh, k, dt):
    """The first k rows of the vehicle table veh (K, 5) [x m, speed m/s, accel m/s^2, ...]
    advanced by dt (s) at constant acceleration: ``x += v dt + a dt^2 / 2``, ``v += a dt``
    (the arithmetic of ``engines.commit``, so compiled and Python loops agree bit for bit)."""
    for r in range(k):
        x = veh[r, 0]
        v = veh[r, 1]
        a = veh[r, 2]
        veh[r, 0] = x + v * dt + 0.5 * a * dt * dt
        veh[r, 1] = v + a * dt


@njit(cache=True)
def commit_member(m, k, dt, q, dq, side, imp, veh, t, steps, q_out, dq_out, side_out,
                  imp_out):
    """Member m of an ensemble takes its stepped state: q, dq (M, n) rows from q_out,
    dq_out (n,); side (M, h) int8, imp (M, h) from side_out, imp_out (h,); its first k
    vehicles advanced (:func:`advance_vehicles`); t (M,) s by dt; steps (M,) by one."""
    for i in range(q.shape[1]):
        q[m, i] = q_out[i]
        dq[m, i] = dq_out[i]
    for j in range(side.shape[1]):
        side[m, j] = side_out[j]
        imp[m, j] = imp_out[j]
    advance_vehicles(veh[m], k, dt)
    t[m] = t[m] + dt
    steps[m] += 1
