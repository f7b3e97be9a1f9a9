"""The fast engine: an O(N) Moreau-Jean step with the physics of :func:`reference.step`.

Same model, same terms, same hinge QP as the reference (``dynamics.assemble`` +
dense Cholesky + ``hinges.project_velocity``), computed without ever forming Mq:

- forces ``Q - C`` as planar spatial forces per pontoon, projected on the joint
  motion vectors by suffix sums (O(N), :mod:`fast_loads`);
- ``Mq^-1 p`` by the articulated-body recursion in world coordinates
  (:func:`fast_sweep.sweep`, O(N));
- the hinge stops by the same warm-started primal-dual active set, each round one
  hybrid-dynamics sweep with the stopped hinges prescribed (O(N) per round, however
  many hinges are at their stops), with the exact primal active-set method as fallback
  (:mod:`fast_qp`);
- one step in one compiled call (:func:`fast_step_kernel.step_kernel`), its arrays laid
  out by :mod:`fast_layout`;
- a whole crossing (the steps, the vehicles' advance, node displacements, the
  accumulation tracker and the history) in one compiled call per chunk of steps
  (:mod:`fast_crossing`, run by ``analysis.simulate``);
- under ``hydro.model: bem`` the dense-mass path of :mod:`fast_bem` (A_inf couples the
  pontoons, which the per-link recursion cannot carry).

The kernels are compiled by numba with ``cache=True``: the first call in a fresh
environment compiles them (tens of seconds) and writes the cache next to the
modules (``__pycache__``, or numba's user cache if that is read-only); later
processes load it on their first call (under a second). :func:`warm.warm_up` does this
explicitly (tests and benchmarks call it; the node's start-up warm-up step does the
same) so that no real-time tick pays it. numba checks a cached kernel against its own
module's file only, so :mod:`kernel_cache` drops the whole cache when any ``fast_*``
source changes (the package's import does it). The pure-numpy reference (``engine: reference``) stays the independent check. Precision:
both engines are backward stable; their results differ by round-off times cond(Mq),
which the long lever arms of the relative-angle coordinates make large (~1e6 at
N = 15, ~1e13 at N = 1000).
"""

from __future__ import annotations

import numpy as np

from floating_bridge_twin.core.engines.state_commit import commit
from floating_bridge_twin.core.engines import fast_bem
from floating_bridge_twin.core.engines import fast_layout as fl
from floating_bridge_twin.core.engines.kernel_params import (_MESSAGES, QP_SWEEPS, params,
                                                             status_message)
from floating_bridge_twin.core.engines.fast_loads import loads
from floating_bridge_twin.core.engines.fast_qp import project
from floating_bridge_twin.core.engines.fast_step_kernel import step_kernel
from floating_bridge_twin.core.engines.fast_sweep import inverse_diagonal, sweep
from floating_bridge_twin.core.dynamics import VehicleLoad, check_q
from floating_bridge_twin.core.errors import InputError, NumericalError
from floating_bridge_twin.core.vehicle import vehicle_table

__all__ = ['params', 'step', 'rhs', 'solve_mass', 'accelerations', 'project_velocity',
           'inverse_mass_diagonal', 'status_message', 'QP_SWEEPS']



def step(model, state, dt: float | None = None):
    """Advance ``state`` in place by one fixed step dt (s) with the O(N) engine.

    Same semantics as :func:`reference.step` (q, dq, stop_side, stop_impulse, vehicle,
    t, steps updated); raises :class:`NumericalError` with the state untouched when the
    step is not finite or the mass matrix not positive definite.
    """
    dt = model.dt if dt is None else dt
    par = params(model)
    n = model.pontoons + 1
    h = n - 2
    q = np.ascontiguousarray(state.q, dtype=np.float64)
    dq = np.ascontiguousarray(state.dq, dtype=np.float64)
    warm = np.ascontiguousarray(state.stop_side, dtype=np.int8)
    if q.shape != (n,) or dq.shape != (n,) or warm.shape != (h,):
        raise InputError(f'state arrays must have shapes q, dq ({n},) and stop_side ({h},) '
                         f'for {model.pontoons} pontoons, got {q.shape}, {dq.shape}, '
                         f'{warm.shape}')
    if model.hydro_model == 'bem':     # dense mass path (docs/physics.md section 10)
        q_out, dq_out, side, imp, z = fast_bem.bem_step(model, par, state, q, dq, warm, float(dt))
        return commit(state, q_out, dq_out, side, imp, dt, radiation=z)
    q_out = np.empty(n)
    dq_out = np.empty(n)
    side = np.empty(h, dtype=np.int8)
    imp = np.empty(h)
    st = step_kernel(par, q, dq, warm, vehicle_table(model, state), float(dt),
                     q_out, dq_out, side, imp, QP_SWEEPS)
    if st:
        raise NumericalError(f'{status_message(st)} at t = {state.t:.6f} s (fast engine)')
    return commit(state, q_out, dq_out, side, imp, dt)


def _assemble(model, q, dq, vehicle: VehicleLoad | None):
    par = params(model)
    n = q.shape[0]
    N = n - 1
    th, om = np.empty(N), np.empty(N)
    nx, nz = np.empty(N + 1), np.empty(N + 1)
    Ilink = np.empty((n, 6))
    S = np.empty((n, 3))
    tau = np.empty(n)
    imp = np.empty(n)
    vs = () if vehicle is None else (vehicle,) if isinstance(vehicle, VehicleLoad) \
        else tuple(vehicle)
    veh = np.array([[v.x_m, v.speed_m_s, v.accel_m_s2, v.mass_kg,
                     model.vehicle_footprint if v.footprint_m is None else v.footprint_m]
                    for v in vs], dtype=float).reshape(-1, 5)
    loads(par, q, dq, veh, 0.0, False, th, om, nx, nz, Ilink, S, tau, imp,
          np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty((N, 3)),
          np.empty((N, 3)))
    return Ilink, S, tau


def _solve(Ilink, S, b):
    n = S.shape[0]
    x = np.empty(n)
    lam = np.empty(n)
    ok = sweep(Ilink, S, b, np.zeros(n, dtype=np.bool_), b, x, lam, np.empty((n, 6)),
               np.empty((n, 3)), np.empty((n, 3)), np.empty(n), np.empty(n))
    if not ok:
        raise NumericalError('mass matrix not positive definite or not finite (fast engine)')
    return x


def rhs(model, q, dq, vehicle: VehicleLoad | None = None) -> np.ndarray:
    """``Q - C`` (n,) at (q, dq) (N, N m) by the O(N) kernels; compare with
    ``dynamics.assemble(...).rhs``."""
    q = check_q(model, q)
    dq = check_q(model, dq, 'dq')
    return _assemble(model, q, dq, vehicle)[2]


def solve_mass(model, q, b, vehicle: VehicleLoad | None = None) -> np.ndarray:
    """``Mq^-1 b`` (n,) at q by the articulated-body recursion, O(N) (Mq with added mass
    and, for a moving-mass vehicle, the vehicle's mass, as ``dynamics.assemble``)."""
    q = check_q(model, q)
    b = np.asarray(b, dtype=float)
    if b.shape != q.shape:
        raise InputError(f'b must have shape {q.shape} (generalised forces, N and N m), '
                         f'got shape {b.shape}')
    Ilink, S, _ = _assemble(model, q, np.zeros_like(q), vehicle)
    return _solve(Ilink, S, np.ascontiguousarray(b))


def accelerations(model, q, dq, vehicle: VehicleLoad | None = None) -> np.ndarray:
    """``ddq = Mq^-1 (Q - C)`` (n,) without stops (m/s^2, rad/s^2), O(N)."""
    q = check_q(model, q)
    dq = check_q(model, dq, 'dq')
    Ilink, S, tau = _assemble(model, q, dq, vehicle)
    return _solve(Ilink, S, tau)


def project_velocity(model, q, v_free, *, vehicle: VehicleLoad | None = None, warm=None,
                     dt: float | None = None, pdas_rounds: int = 12):
    """The hinge projection of one step by the O(N) hybrid sweeps (the QP of
    :func:`hinges.project_velocity` in the metric of Mq at q with this vehicle).

    ``pdas_rounds=0`` runs only the exact primal active-set method (the fallback).
    Returns ``(v_next (n,), side (N-1,) int8, impulse (N-1,) N m s)``.
    """
    if not model.has_stops or model.pontoons < 2:
        raise InputError(f'project_velocity needs hinge stops and >= 2 pontoons, got '
                         f'hinge_play {model.hinge_play!r} and {model.pontoons} pontoon(s)')
    dt = model.dt if dt is None else float(dt)
    q = check_q(model, q)
    vf = check_q(model, v_free, 'v_free')
    h = model.pontoons - 1
    warm = np.zeros(h, np.int8) if warm is None else np.ascontiguousarray(warm, dtype=np.int8)
    Ilink, S, dg = _inverse_diagonal(model, q, vehicle)
    n = S.shape[0]
    side = np.empty(h, dtype=np.int8)
    imp = np.empty(h)
    v_next = np.empty(n)
    st = project(Ilink, S, vf, np.ascontiguousarray(q[2:]), model.hinge_play, dt, warm,
                 dg[2:], side, imp, v_next, 1e-12, int(pdas_rounds), QP_SWEEPS,
                 *fl.workspace(n))
    if st:
        raise NumericalError(_MESSAGES.get(st, 'projection failed') + ' (fast engine)')
    return v_next, side, imp


def inverse_mass_diagonal(model, q, vehicle: VehicleLoad | None = None) -> np.ndarray:
    """``diag(Mq^-1)`` (n,) at q in O(N) (the weights of the hinge QP's multiplier test)."""
    return _inverse_diagonal(model, check_q(model, q), vehicle)[2]


def _inverse_diagonal(model, q, vehicle):
    """(Ilink, S, diag(Mq^-1) (n,)) at a checked q: one articulated-body sweep."""
    Ilink, S, _ = _assemble(model, q, np.zeros_like(q), vehicle)
    n = S.shape[0]
    D = np.empty(n)
    U = np.empty((n, 3))
    zero = np.zeros(n)
    if not sweep(Ilink, S, zero, np.zeros(n, dtype=np.bool_), zero, np.empty(n), np.empty(n),
                 np.empty((n, 6)), np.empty((n, 3)), U, D, np.empty(n)):
        raise NumericalError('mass matrix not positive definite or not finite (fast engine)')
    out = np.empty(n)
    inverse_diagonal(S, U, D, out)
    return Ilink, S, out
