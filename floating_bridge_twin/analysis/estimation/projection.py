"""Small dense bounded least squares, the estimator's projection of members past their stops.

After an analysis, a member whose relative hinge angles exceed its play is moved to the
nearest state in the node heights that respects them (``TwinEstimator._project_heights``):
``min ||J x||`` over the coordinate change x (n,) with the hinge coordinates boxed, J the
(N+1, n) Jacobian of the node heights. scipy's ``lsq_linear(method='bvls')`` solves it in
about 1 ms per member, nearly all of it the generic solver's Python overhead; at 32
members, 11-14 members projected per analysis and 20 analyses per second of data, that was
0.24-0.30 CPU s per s of data (benchmarks/README.md, ``bench_estimator.py``).

:func:`bounded_lstsq` is the primal active-set method for this strictly convex problem
(Nocedal and Wright 2006, "Numerical Optimization", algorithm 16.3, with the bounds as the
constraints; Lawson and Hanson's 1974 NNLS is the same method for x >= 0): from a feasible
point, solve the unconstrained least squares in the free variables with the others held
at their bounds; step towards it until a free variable meets its bound (which is then
held), or, at that minimiser, free the held variable whose multiplier has the wrong sign.
Each step is one ``numpy.linalg.lstsq`` of the free columns; the projections need 1-4 of
them (1-3 hinges at a stop). The minimiser of a full-column-rank problem is unique, so it is
the one BVLS finds, to round-off (test/test_estimator.py checks both on the estimator's
own projection problems).
"""

from __future__ import annotations

import numpy as np

from floating_bridge_twin.core.errors import InputError, NumericalError

__all__ = ['bounded_lstsq', 'bounded_lstsq_batch']


def bounded_lstsq(A, b, lo, hi, *, max_iter: int | None = None) -> np.ndarray:
    """The x (n,) minimising ``||A x - b||`` subject to ``lo <= x <= hi`` (module doc).

    A (m, n) of full column rank (m >= n), b (m,), lo and hi (n,) with lo <= hi (+-inf:
    unbounded), in the caller's units. One problem of :func:`bounded_lstsq_batch`."""
    A = np.asarray(A, dtype=float)
    if A.ndim != 2:
        raise InputError(f'A must be (m, n), got shape {A.shape}')
    return bounded_lstsq_batch(A[None], np.asarray(b, dtype=float)[None],
                               np.asarray(lo, dtype=float)[None],
                               np.asarray(hi, dtype=float)[None], max_iter=max_iter)[0]


def bounded_lstsq_batch(A, b, lo, hi, *, max_iter: int | None = None) -> np.ndarray:
    """R problems of :func:`bounded_lstsq` at once: A (R, m, n), b (R, m), lo, hi (R, n);
    returns x (R, n). Each active-set step is one batched solve of the normal equations
    over the problems not yet settled, the held variables' rows replaced by identity rows
    (A of full column rank: the reduced normal matrix is positive definite; at the
    estimator's cond(J) ~ 500 the normal equations lose ~6 digits of 16, far below the
    stop's tolerance). max_iter: active-set changes allowed per problem (default
    3 n + 10); NumericalError if a set does not settle, InputError for bad shapes or
    lo > hi."""
    A = np.asarray(A, dtype=float)
    b = np.asarray(b, dtype=float)
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    if A.ndim != 3 or A.shape[1] < A.shape[2]:
        raise InputError(f'A must be (R, m, n) with m >= n, got shape {A.shape}')
    R, m, n = A.shape
    if b.shape != (R, m) or lo.shape != (R, n) or hi.shape != (R, n):
        raise InputError(f'b must be ({R}, {m}) and lo, hi ({R}, {n}), got shapes {b.shape}, '
                         f'{lo.shape}, {hi.shape}')
    if np.any(lo > hi):
        r, i = (int(v) for v in np.argwhere(lo > hi)[0])
        raise InputError(f'lo[{r}, {i}] = {lo[r, i]!r} exceeds hi[{r}, {i}] = {hi[r, i]!r}')
    H = np.einsum('rki,rkj->rij', A, A)                  # (R, n, n) normal matrices
    c = np.einsum('rki,rk->ri', A, b)                    # (R, n)
    eye = np.eye(n, dtype=bool)
    # a feasible start: the unconstrained minimiser clipped to the box; the clipped
    # variables are held at their bounds (side -1: lo, +1: hi, 0: free)
    x = np.linalg.solve(H, c[:, :, None])[:, :, 0]
    side = np.where(x < lo, -1, np.where(x > hi, 1, 0)).astype(np.int8)
    x = np.clip(x, lo, hi)
    # round-off scales: multipliers (the gradient's ||H|| |x| + ||c||) and positions
    hn = np.linalg.norm(H, axis=(1, 2))
    xs = np.maximum(np.abs(x).max(axis=1), np.abs(np.where(np.isfinite(lo), lo, 0.0)).max(
        axis=1))
    tol_g = 1e-10 * (hn * xs + np.linalg.norm(c, axis=1))
    tol_x = 1e-12 * np.maximum(xs, 1e-300)
    todo = np.flatnonzero(side.any(axis=1))
    limit = 3 * n + 10 if max_iter is None else int(max_iter)
    for _ in range(limit):
        if todo.size == 0:
            return x
        sd, xt, lot, hit = side[todo], x[todo], lo[todo], hi[todo]
        free = sd == 0
        held = ~free
        # free rows: sum_F H_ij z_j = c_i - sum_held H_ij x_j; held rows: z_i = x_i
        Ht = H[todo]
        keep = free[:, :, None] & free[:, None, :]
        Hr = np.where(keep, Ht, 0.0) + (held[:, :, None] & eye[None])
        rhs = np.where(free, c[todo] - np.einsum('rij,rj->ri', Ht, np.where(held, xt, 0.0)),
                       xt)
        z = np.linalg.solve(Hr, rhs[:, :, None])[:, :, 0]
        tx = tol_x[todo][:, None]
        below = free & (z < lot - tx)
        above = free & (z > hit + tx)
        out = below.any(axis=1) | above.any(axis=1)
        settled = np.zeros(todo.size, dtype=bool)
        # at the free minimiser: done, or free the held variable with the worst multiplier
        ok = ~out
        if ok.any():
            zo = np.clip(z[ok], lot[ok], hit[ok])
            x[todo[ok]] = zo
            g = np.einsum('rij,rj->ri', Ht[ok], zo) - c[todo[ok]]
            wrong = np.where(sd[ok] < 0, -g, np.where(sd[ok] > 0, g, 0.0))
            j = np.argmax(wrong, axis=1)
            worst = wrong[np.arange(j.size), j]
            done = worst <= tol_g[todo[ok]]
            rows = todo[ok][~done]
            side[rows, j[~done]] = 0
            settled[np.flatnonzero(ok)[done]] = True
        # otherwise step towards it until the first free variable meets its bound
        if out.any():
            xo, d = xt[out], z[out] - xt[out]
            bo, ao = below[out], above[out]
            with np.errstate(divide='ignore', invalid='ignore'):
                room = np.where(bo, (lot[out] - xo) / d, np.where(ao, (hit[out] - xo) / d,
                                                                   np.inf))
            k = np.argmin(room, axis=1)
            r = np.arange(k.size)
            alpha = np.clip(room[r, k], 0.0, 1.0)
            xn = np.clip(xo + np.where(free[out], alpha[:, None] * d, 0.0), lot[out], hit[out])
            to_lo = bo[r, k]
            xn[r, k] = np.where(to_lo, lot[out][r, k], hit[out][r, k])
            rows = todo[out]
            x[rows] = xn
            side[rows, k] = np.where(to_lo, -1, 1)
        todo = todo[~settled]
    if todo.size == 0:
        return x
    raise NumericalError(f'bounded_lstsq: the active set of {todo.size} of {R} problem(s) did '
                         f'not settle in {limit} changes (n = {n} variables)')
