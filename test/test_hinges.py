"""Cross-checks of floating_bridge_twin.core.hinges.project_velocity (docs/physics.md section 5).

The Moreau-Jean projection is the bound-constrained QP

    v_next = argmin 1/2 (v' - v_free)^T Mq (v' - v_free)
             s.t. (-alpha0 - a_k)/dt <= v'_k <= (alpha0 - a_k)/dt  (hinge coordinates).

With Mq = R^T R (Cholesky) this is the bounded least-squares problem
min ||R v' - R v_free|| with bounds on the hinge coordinates only, which
scipy.optimize.lsq_linear(method='bvls') solves independently. Mq comes from the
model (mass_matrix, with added mass; some cases with a moving-mass vehicle) at
random states; v_free is random over four decades of magnitude, pushed into the
stops for hinges placed at them, so that anything from no to all bounds is active.

Beyond agreement with the reference, each answer is certified on its own by the
KKT conditions of the convex QP (feasibility, Mq (v_next - v_free) = (0, 0,
impulse), impulse <= 0 at an upper stop, >= 0 at a lower one, 0 for a free hinge),
which are sufficient for optimality; and the kinetic energy never increases when
every hinge is within its play (then v' = 0 is feasible and the projection in the
Mq metric onto a convex set containing 0 cannot lengthen the vector).

Tolerances: the QP solution is unique (Mq is positive definite) and both solvers
finish with an exact linear solve on the final active set, so they agree to a
few condition numbers times eps: 1e-9 relative to the problem's velocity scale
(max of |v_free|, |v_ref| and the bound widths).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import cho_factor, cholesky
from scipy.optimize import lsq_linear

from floating_bridge_twin.core.dynamics import VehicleLoad, assemble, mass_matrix
from floating_bridge_twin.core.hinges import _primal, project_velocity
from floating_bridge_twin.core.kinematics import kinematics
from floating_bridge_twin.core.model import BridgeModel

N_CASES = 200


def make_case(seed):
    """(Mq, v_free, a, alpha0, dt, inside) for one seeded random problem."""
    rng = np.random.default_rng(seed)
    N = int(rng.integers(3, 9))
    alpha0 = float(rng.choice([0.01 * math.pi, rng.uniform(0.002, 0.3)]))
    model = BridgeModel(pontoons=N, pontoon_length=float(rng.uniform(4.0, 8.0)),
                        pontoon_mass=float(rng.uniform(3000.0, 8000.0)),
                        centroid_height=float(rng.uniform(0.2, 1.0)), hinge_play=alpha0)
    h = N - 1
    # hinge angles: at the upper or lower stop, just inside, anywhere in the play, or (some
    # cases) a little beyond a stop
    inside = rng.random() < 0.8
    kind = rng.integers(0, 4, size=h)
    calm = rng.random() < 0.1                   # hinges free in the play, slow: no stop acts
    if calm:
        kind[:] = 2
    a = np.where(kind == 0, alpha0, np.where(kind == 1, -alpha0, rng.uniform(-alpha0, alpha0, h)))
    a = np.where(kind == 3, np.sign(rng.normal(size=h)) * alpha0 * (1 - 1e-6), a)
    if not inside:
        over = rng.random(h) < 0.5
        a = np.where(over, np.sign(a) * alpha0 * (1 + rng.uniform(0, 0.05, h)), a)
    q = np.concatenate([[rng.uniform(0.5, 1.5), rng.uniform(-0.2, 0.2)], a])
    dt = float(rng.choice([1e-3, 5e-3, 1e-2]))
    if rng.random() < 0.25:
        kin = kinematics(q, np.zeros_like(q), model.pontoon_length)
        x = float(rng.uniform(0, model.bridge_length))
        Mq = assemble(model, kin, VehicleLoad(x, 0.0, 0.0, float(rng.uniform(1e4, 1.5e5)))).Mq
    else:
        Mq = mass_matrix(model, q)
    scale = 10.0 ** rng.uniform(-2, 0 if calm else 2)   # rad/s: from deep inside to far beyond
    v_free = rng.normal(size=N + 1) * scale
    push = np.where(a >= alpha0 * (1 - 1e-5), 1.0, np.where(a <= -alpha0 * (1 - 1e-5), -1.0, 0.0))
    v_free[2:] += push * rng.uniform(0, 2 * scale, h)
    return Mq, v_free, a, alpha0, dt, inside


def bounds(a, alpha0, dt, n):
    lb = np.full(n, -np.inf)
    ub = np.full(n, np.inf)
    lb[2:] = (-alpha0 - a) / dt
    ub[2:] = (alpha0 - a) / dt
    return lb, ub


def reference(Mq, v_free, lb, ub):
    R = cholesky(Mq, lower=False)
    res = lsq_linear(R, R @ v_free, bounds=(lb, ub), method='bvls', tol=1e-15,
                     lsq_solver='exact', max_iter=500)
    assert res.status > 0, res.message
    return res.x


def vscale(v_free, v_ref, lb, ub):
    return max(np.max(np.abs(v_free)), np.max(np.abs(v_ref)), np.max(ub[2:] - lb[2:]))


def ref_sides(v_ref, lb, ub, sc):
    """+1/-1 where the reference solution sits at an upper/lower hinge bound."""
    at_hi = np.abs(v_ref[2:] - ub[2:]) <= 1e-9 * sc
    at_lo = np.abs(v_ref[2:] - lb[2:]) <= 1e-9 * sc
    return np.where(at_hi, 1, np.where(at_lo, -1, 0)).astype(np.int8)


def check_kkt(Mq, v_free, v, side, imp, lb, ub, sc, inside, a, alpha0, label):
    """The KKT certificate of the convex QP, and the energy bound."""
    tol = 1e-10 * sc
    assert np.all(v[2:] >= lb[2:] - tol) and np.all(v[2:] <= ub[2:] + tol), label
    # stationarity: the change of momentum is the stop impulses on hinge coordinates
    r = Mq @ (v - v_free)
    fscale = np.max(np.abs(Mq)) * max(np.max(np.abs(v - v_free)), 1e-300)
    itol = 1e-9 * fscale
    assert np.max(np.abs(r[:2])) <= itol, label
    assert np.max(np.abs(r[2:] - imp), initial=0.0) <= itol, label
    # complementarity and signs (the stop pushes, never pulls)
    at_hi = np.abs(v[2:] - ub[2:]) <= tol
    at_lo = np.abs(v[2:] - lb[2:]) <= tol
    assert np.all(imp[at_hi & ~at_lo] <= itol), label
    assert np.all(imp[at_lo & ~at_hi] >= -itol), label
    assert np.all(np.abs(imp[~at_hi & ~at_lo]) <= itol), label
    assert np.all(at_hi[side == 1]) and np.all(at_lo[side == -1]), label
    assert np.all(imp[side == 0] == 0.0), label
    assert np.all(imp[side == 1] <= itol) and np.all(imp[side == -1] >= -itol), label
    if inside:
        assert np.all(np.abs(a) <= alpha0)
        E0 = 0.5 * v_free @ Mq @ v_free
        E1 = 0.5 * v @ Mq @ v
        assert E1 <= E0 * (1 + 1e-12), (label, E1, E0)


@pytest.mark.parametrize('block', range(10))
def test_projection_matches_bvls_and_satisfies_kkt(block):
    """For 200 seeded problems (20 per block), with every solver path of project_velocity
    (method 'auto' = warm-started primal-dual active set with primal fallback, cold and
    warm-started from zero, from the true sides and from random wrong sides; and
    method 'primal'): the answer equals lsq_linear('bvls') on min ||R v' - R v_free|| to
    1e-9 of the velocity scale; it is feasible; the returned impulses satisfy the KKT
    conditions (Mq (v_next - v_free) = (0, 0, impulse), impulse <= 0 at an upper stop,
    >= 0 at a lower stop, 0 for free hinges, side flags consistent); and the kinetic
    energy never increases when all |a_k| <= alpha0."""
    for seed in range(block * 20, block * 20 + 20):
        Mq, v_free, a, alpha0, dt, inside = make_case(seed)
        n = v_free.shape[0]
        lb, ub = bounds(a, alpha0, dt, n)
        v_ref = reference(Mq, v_free, lb, ub)
        sc = vscale(v_free, v_ref, lb, ub)
        cho = cho_factor(Mq, lower=False)
        rng = np.random.default_rng(10_000 + seed)
        variants = {
            'auto': dict(),
            'auto-warm0': dict(warm=np.zeros(n - 2, np.int8)),
            'auto-warm-true': dict(warm=ref_sides(v_ref, lb, ub, sc)),
            'auto-warm-random': dict(warm=rng.integers(-1, 2, n - 2).astype(np.int8)),
            'primal': dict(method='primal'),
        }
        for name, kw in variants.items():
            v_free_in = v_free.copy()
            v, side, imp = project_velocity(cho, v_free_in, a, alpha0, dt, **kw)
            np.testing.assert_array_equal(v_free_in, v_free)          # input untouched
            label = (seed, name)
            err = np.max(np.abs(v - v_ref)) / sc
            assert err < 1e-9, (label, err)
            check_kkt(Mq, v_free, v, side, imp, lb, ub, sc, inside, a, alpha0, label)


def test_cases_cover_few_and_many_active_bounds():
    """The seeded problems include no active stop, some, and all hinges at a stop, and
    problems whose reference has at least 4 active bounds (checked on the reference
    solution, independent of the module)."""
    counts, fracs = [], []
    for seed in range(N_CASES):
        Mq, v_free, a, alpha0, dt, _ = make_case(seed)
        lb, ub = bounds(a, alpha0, dt, v_free.shape[0])
        v_ref = reference(Mq, v_free, lb, ub)
        sc = vscale(v_free, v_ref, lb, ub)
        act = (np.abs(v_ref[2:] - ub[2:]) <= 1e-9 * sc) | (np.abs(v_ref[2:] - lb[2:]) <= 1e-9 * sc)
        counts.append(int(act.sum()))
        fracs.append(act.mean())
    counts, fracs = np.array(counts), np.array(fracs)
    assert (counts == 0).sum() >= 10
    assert (counts >= 4).sum() >= 20
    assert (fracs == 1.0).sum() >= 5
    assert ((fracs > 0) & (fracs < 1)).sum() >= 50


def test_inside_the_box_returns_v_free_unchanged():
    """When v_free already satisfies every bound, the projection returns it with no impulse,
    also when warm-started from stop sides of a previous step."""
    model = BridgeModel(pontoons=6)
    rng = np.random.default_rng(7)
    q = np.concatenate([[1.0, 0.05], rng.uniform(-0.01, 0.01, 5)])
    Mq = mass_matrix(model, q)
    v_free = rng.normal(size=7) * 0.1
    for warm in (None, np.zeros(5, np.int8), np.array([1, -1, 0, 1, 1], np.int8)):
        v, side, imp = project_velocity(cho_factor(Mq), v_free, q[2:], model.hinge_play, 1e-3,
                                        warm=warm)
        np.testing.assert_allclose(v, v_free, rtol=0, atol=1e-15)
        assert not side.any() and not imp.any()


def test_zero_play_locks_hinges_like_equality_constrained_solve():
    """With alpha0 = 0 and a = 0 every box is the point v'_k = 0: the result equals the
    equality-constrained minimiser from the KKT linear system
    [[Mq, E^T], [E, 0]] (v, mu) = (Mq v_free, 0), E selecting the hinge coordinates."""
    rng = np.random.default_rng(8)
    for N in (3, 5, 7):
        model = BridgeModel(pontoons=N, hinge_play=0.0)
        q = np.concatenate([[1.0, 0.1], np.zeros(N - 1)])
        Mq = mass_matrix(model, q)
        v_free = rng.normal(size=N + 1)
        v, side, imp = project_velocity(cho_factor(Mq), v_free, q[2:], 0.0, 1e-3)
        n, h = N + 1, N - 1
        E = np.zeros((h, n))
        E[:, 2:] = np.eye(h)
        K = np.block([[Mq, E.T], [E, np.zeros((h, h))]])
        sol = np.linalg.solve(K, np.concatenate([Mq @ v_free, np.zeros(h)]))
        np.testing.assert_allclose(v, sol[:n], atol=1e-10 * np.max(np.abs(v_free)))
        assert np.all(side != 0)
        np.testing.assert_allclose(imp, -sol[n:], rtol=1e-8, atol=1e-8 * np.max(np.abs(imp)))


@pytest.mark.parametrize('N', [12, 40, 80])
def test_long_chains_with_every_hinge_at_a_stop(N):
    """Long chains with every hinge at a stop and pushed outward (many active bounds, the
    hard case for active-set methods) converge with both methods, without a
    NumericalError, to the bvls solution (1e-9 of the velocity scale)."""
    model = BridgeModel(pontoons=N)
    al = model.hinge_play
    rng = np.random.default_rng(N)
    a = np.full(N - 1, al) * np.sign(rng.normal(size=N - 1))
    q = np.concatenate([[1.0, 0.0], a])
    Mq = mass_matrix(model, q)
    v_free = np.concatenate([rng.normal(size=2), np.sign(a) * rng.uniform(0.1, 1.0, N - 1)])
    lb, ub = bounds(a, al, 1e-3, N + 1)
    v_ref = reference(Mq, v_free, lb, ub)
    sc = vscale(v_free, v_ref, lb, ub)
    for method in ('auto', 'primal'):
        v, side, imp = project_velocity(cho_factor(Mq), v_free, a, al, 1e-3, method=method)
        assert np.max(np.abs(v - v_ref)) / sc < 1e-9, method
        check_kkt(Mq, v_free, v, side, imp, lb, ub, sc, True, a, al, method)
        assert np.count_nonzero(side) >= (N - 1) // 3


def test_primal_active_set_starts_on_the_bound_it_is_at():
    """One hinge whose free velocity overshoots its upper stop. The start point
    y0 = clip(0, lo, hi) = hi is already optimal (lambda = hi / P < 0, the right sign for
    an upper stop), so the monotone primal active-set method must finish in one
    iteration with y = hi, side +1; a lower-stop overshoot likewise gives y = lo,
    side -1. A start labelled with the opposite side would pin the hinge at the far end
    of its box on the first solve and raise NumericalError for max_iter = 1."""
    P = np.array([[2.0]])
    lo, hi = np.array([-10.0]), np.array([-1.0])
    y, lam, side = _primal(P, lo, hi, 1e-12, 1)
    assert side[0] == 1 and y[0] == pytest.approx(-1.0) and lam[0] == pytest.approx(-0.5)
    y, lam, side = _primal(P, -hi, -lo, 1e-12, 1)
    assert side[0] == -1 and y[0] == pytest.approx(1.0) and lam[0] == pytest.approx(0.5)
