"""Trial (issue 15, item 5, not kept): projected Newton for the all-stops hinge QP.

The QP of one step of bench_scaling.py's ``all`` scenario (every hinge pushed into a
stop), ``min x^T Mq x / 2`` over the velocity change x with ``lo <= x_h <= hi`` on the
hinges (``fast_qp.project``'s problem), solved by Bertsekas' projected Newton method
with exact face solves, a method whose work does not follow single active-set changes:

1. the face minimiser with the working set held at its bounds: one hybrid sweep
   (``fast_qp._hybrid``, O(N));
2. if it is feasible and every held hinge's multiplier has the right sign: solved;
3. else a projected Armijo search along it, ``x(a) = P(y + a (x_face - y))``, on
   ``f = x^T Mq x / 2`` (O(N): link velocities by a forward pass; ``Mq x`` by suffix
   sums of the link momenta);
4. the working set re-chosen as the hinges on a bound whose gradient ``(Mq y)_k``
   points out of the box, so any number of hinges change per iteration.

Prints, per N, the primal fallback's sweeps in today's ``fast_qp.project`` (after PDAS
gives up) and this method's iterations (``--max-iter``), whether it found the set, and
the size of its working set over the iterations. Result in benchmarks/README.md
("Issue 15, item 5"): it does not converge on this chain.
Usage: python benchmarks/trial_projected_newton.py [--sizes 100,300] [--max-iter 400]
"""

import argparse
import sys
from pathlib import Path

import numpy as np
from numba import njit

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_scaling import scenario  # noqa: E402

from floating_bridge_twin.core.engines import fast, warm  # noqa: E402
from floating_bridge_twin.core.engines import fast_layout as fl  # noqa: E402
from floating_bridge_twin.core.engines.fast_loads import loads  # noqa: E402
from floating_bridge_twin.core.engines.fast_qp import _hybrid, project  # noqa: E402
from floating_bridge_twin.core.engines.fast_sweep import inverse_diagonal, sweep  # noqa: E402
from floating_bridge_twin.core.vehicle import vehicle_table  # noqa: E402


@njit
def objective(Ilink, S, x, g, with_gradient):
    """``x^T Mq x / 2`` and (with_gradient) ``g = Mq x`` (n,), both O(N)."""
    n = S.shape[0]
    a0 = a1 = a2 = 0.0
    f = 0.0
    F = np.empty((n, 3))
    for i in range(n):
        a0 += S[i, 0] * x[i]
        a1 += S[i, 1] * x[i]
        a2 += S[i, 2] * x[i]
        c = Ilink[i]
        F[i, 0] = c[0] * a0 + c[1] * a1 + c[2] * a2
        F[i, 1] = c[1] * a0 + c[3] * a1 + c[4] * a2
        F[i, 2] = c[2] * a0 + c[4] * a1 + c[5] * a2
        f += a0 * F[i, 0] + a1 * F[i, 1] + a2 * F[i, 2]
    if with_gradient:
        c0 = c1 = c2 = 0.0
        for i in range(n - 1, -1, -1):
            c0 += F[i, 0]
            c1 += F[i, 1]
            c2 += F[i, 2]
            g[i] = S[i, 0] * c0 + S[i, 1] * c1 + S[i, 2] * c2
    return 0.5 * f


@njit
def _working_set(y, g, lo, hi, point, cur):
    for k in range(cur.shape[0]):
        if point[k]:
            cur[k] = 1
        elif y[k + 2] == hi[k] and g[k + 2] <= 0.0:
            cur[k] = 1
        elif y[k + 2] == lo[k] and g[k + 2] >= 0.0:
            cur[k] = -1
        else:
            cur[k] = 0


@njit
def projected_newton(Ilink, S, lo, hi, scale, max_iter, sizes):
    """Returns (iterations, solved); sizes[i] = working-set size at iteration i."""
    n = S.shape[0]
    h = n - 2
    wf, w6, w3, wb, wi = fl.workspace(n)
    zero, presc, val = wf[fl.W_ZERO], wb[0], wf[fl.W_VAL]
    x, lam = wf[fl.W_X], wf[fl.W_LAM]
    cur = wi[0, :h]
    point = np.empty(h, dtype=np.bool_)
    y = np.zeros(n)
    g = np.empty(n)
    xt = np.empty(n)
    for k in range(h):
        point[k] = (hi[k] - lo[k]) <= scale
        y[k + 2] = hi[k] if point[k] else min(max(0.0, lo[k]), hi[k])
    fy = objective(Ilink, S, y, g, True)
    _working_set(y, g, lo, hi, point, cur)
    for it in range(max_iter):
        held = 0
        for k in range(h):
            held += cur[k] != 0
        sizes[it] = held
        if not _hybrid(Ilink, S, cur, lo, hi, zero, presc, val, x, lam, w6[1], w3[1],
                       w3[2], wf[fl.W_D], wf[fl.W_U]):
            return it, False
        ok = True
        lmax = 0.0
        for k in range(h):
            if cur[k] == 0 and (x[k + 2] > hi[k] + scale or x[k + 2] < lo[k] - scale):
                ok = False
            elif cur[k] != 0:
                lmax = max(lmax, abs(lam[k + 2]))
        for k in range(h):
            if ok and cur[k] != 0 and not point[k]:
                wrong = lam[k + 2] if cur[k] > 0 else -lam[k + 2]
                if wrong > 1e-14 * max(1.0, lmax):
                    ok = False
        if ok:
            return it + 1, True
        a = 1.0
        for _ in range(60):
            for i in range(n):
                v = y[i] + a * (x[i] - y[i])
                if i >= 2:
                    v = min(max(v, lo[i - 2]), hi[i - 2])
                xt[i] = v
            ft = objective(Ilink, S, xt, g, False)
            objective(Ilink, S, y, g, True)
            slope = 0.0
            for i in range(n):
                slope += g[i] * (xt[i] - y[i])
            if ft <= fy + 1e-4 * slope:
                break
            a *= 0.5
        for i in range(n):
            y[i] = xt[i]
        fy = objective(Ilink, S, y, g, True)
        _working_set(y, g, lo, hi, point, cur)
    return max_iter, False


def qp_of_step(model, state):
    """(Ilink, S, lo, hi, scale, v_free, inv diag) of the step's hinge QP, as step_kernel."""
    par = fast.params(model)
    n = model.n_coordinates
    N = n - 1
    wf, w6, w3, wb, wi = fl.workspace(n)
    veh = vehicle_table(model, state)
    Ilink, S = w6[0], w3[0]
    loads(par, state.q, state.dq, veh, model.dt, True, wf[fl.W_TH, :N], wf[fl.W_OM, :N],
          wf[fl.W_NX], wf[fl.W_NZ], Ilink, S, wf[fl.W_TAU], wf[fl.W_IMP], wf[fl.W_VNX],
          wf[fl.W_VNZ], wf[fl.W_ANX], wf[fl.W_ANZ], w3[3, :N], w3[4, :N])
    p = model.dt * wf[fl.W_TAU] + wf[fl.W_IMP]
    x = np.empty(n)
    U, D = np.empty((n, 3)), np.empty(n)
    sweep(Ilink, S, p, np.zeros(n, np.bool_), p, x, np.empty(n), np.empty((n, 6)),
          np.empty((n, 3)), U, D, np.empty(n))
    vf = state.dq + x
    dg = np.empty(n)
    inverse_diagonal(S, U, D, dg)
    a0, dt, a = model.hinge_play, model.dt, state.q[2:]
    lo = (-a0 - a) / dt - vf[2:]
    hi = (a0 - a) / dt - vf[2:]
    scale = 1e-12 * max(1.0, float(np.max(np.abs(vf[2:]))), a0 / dt)
    return Ilink.copy(), S.copy(), lo, hi, scale, vf, dg[2:].copy()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument('--sizes', default='100,300')
    ap.add_argument('--max-iter', type=int, default=400)
    args = ap.parse_args()
    warm.warm_up()
    print('| N | hinges | held at the solution | today: PDAS + primal sweeps | projected Newton '
          'iterations | found the set | working set, min..max over the last 50 |')
    print('|---|---|---|---|---|---|---|')
    for N in (int(v) for v in args.sizes.split(',')):
        m, s = scenario('all', N, 'fast')
        Ilink, S, lo, hi, scale, vf, invD = qp_of_step(m, s)
        h = N - 1
        side, imp, vnext = np.empty(h, np.int8), np.empty(h), np.empty(N + 1)
        stats = np.zeros(2, np.int64)
        st = project(Ilink, S, vf, np.ascontiguousarray(s.q[2:]), m.hinge_play, m.dt,
                     s.stop_side, invD, side, imp, vnext, 1e-12, 12, stats,
                     *fl.workspace(N + 1))
        assert st == fl.OK
        sizes = np.zeros(args.max_iter, np.int64)
        its, solved = projected_newton(Ilink, S, lo, hi, scale, args.max_iter, sizes)
        tail = sizes[max(its - 50, 0):its]
        print(f'| {N} | {h} | {int(np.count_nonzero(side))} | {stats[0]} + {stats[1]} | {its} '
              f'| {"yes" if solved else "no"} | {tail.min()}..{tail.max()} |', flush=True)


if __name__ == '__main__':
    main()
