"""The Cummins equation on the chain (docs/physics.md section 10): the 2N hydrodynamic DOFs
as functions of q, A_inf in the mass matrix, the memory force as a generalised force.

DOF 2k (heave_k) is the vertical position of pontoon k's waterplane centre, the material
point ``P_w = (l/2, 0, d0 - h_h)`` of frame k (at rest at ``x_c = (k + 1/2) l``, z = 0);
DOF 2k+1 (pitch_k) is theta_k. Their rates are ``u = G dq`` with G (2N, n): the heave rows
are the Jacobian rows ``j_z`` of P_w (docs/physics.md section 3), the pitch rows are 1 on
th1, a2..a_(k+1). The kinetic energy ``u^T A_inf u / 2`` gives ``Mq += G^T A_inf G`` and the
velocity term ``-G^T A_inf (dG/dt dq)``, ``(dG/dt dq)_heave_k = (Ht_0k P_w)_z`` (0 for pitch,
theta linear in q), as the coefficient added mass does (section 4). The step-mean memory
force for u held over the step (zero-order hold) is ``-(1/dt) Re C (g z + h u)``: the part
in the radiation state z is explicit, the part in this step's u (``D0 = Re C h``, kg) joins
A_inf in the step's mass matrix, so the step's radiation work is the exact work of the
realised kernel on the held velocity (never positive when the realisation is passive).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from floating_bridge_twin.core.dynamics import _alpha_beta
from floating_bridge_twin.core.errors import ConfigError
from floating_bridge_twin.core.hydro_db import check_matches, load_database
from floating_bridge_twin.core.radiation import Radiation, build_radiation

__all__ = ['radiation_for', 'dof_jacobian', 'bem_terms', 'dof_rates', 'BEM_CACHE',
           'MAX_BEM_PONTOONS']

#: Largest bridge under ``hydro.model: bem``: both engines' steps are dense (O(N^3)).
MAX_BEM_PONTOONS = 1000

#: Realisations built in this process: (path, size, mtime_ns, N, range) -> Radiation.
BEM_CACHE: dict[tuple, Radiation] = {}
_CACHE_MAX = 16


def radiation_for(model) -> Radiation:
    """Load, check and realise the model's database (cached per file and bridge)."""
    if model.pontoons > MAX_BEM_PONTOONS:
        raise ConfigError(f'hydro.model: bem supports at most {MAX_BEM_PONTOONS} pontoons (its '
                          f'step is dense), got bridge.pontoons = {model.pontoons}')
    path = Path(model.hydro_database)
    try:
        st = os.stat(path)
    except OSError as err:
        raise ConfigError(f'hydro.database: cannot read {path} ({err.strerror}); make it with '
                          f'`floating-bridge-twin hydro CONFIG --out {path.name}`') from err
    key = (str(path), st.st_size, st.st_mtime_ns, model.pontoons, model.coupling_range,
           model.pontoon_length, model.pontoon_width, model.pontoon_mass, model.water_density)
    hit = BEM_CACHE.get(key)
    if hit is not None:
        return hit
    db = load_database(path)
    check_matches(db, model)
    rad = build_radiation(db, model.pontoons, model.coupling_range)
    if len(BEM_CACHE) >= _CACHE_MAX:
        BEM_CACHE.clear()
    BEM_CACHE[key] = rad
    return rad


def waterplane_point(model) -> np.ndarray:
    """P_w in pontoon frame k, homogeneous (4,): ``(l/2, 0, d0 - h_h, 1)`` m."""
    return np.array([0.5 * model.pontoon_length, 0.0, model.draft - model.hinge_height, 1.0])


def dof_jacobian(model, kin):
    """(G (2N, n), gd (2N,)): DOF rates ``u = G dq`` (m/s, rad/s) and the velocity-only DOF
    accelerations ``dG/dt dq`` (m/s^2; 0 for pitch) at the kinematics ``kin``."""
    N = kin.theta.shape[0]
    n = N + 1
    Pw0 = kin.M_0k @ waterplane_point(model)                   # (N, 4)
    alpha, beta = _alpha_beta(kin)
    moves = kin.first[None, :] <= np.arange(N)[:, None]         # (N, n)
    G = np.zeros((N, 2, n))
    G[:, 0, :] = np.where(moves, alpha[None, :] + beta[None, :] * Pw0[:, 0:1], 0.0)
    G[:, 1, 1:] = np.arange(1, n)[None, :] <= np.arange(1, N + 1)[:, None]
    gd = np.zeros((N, 2))
    gd[:, 0] = np.einsum('kj,kj->k', kin.Ht_0k[:, 2, :], Pw0)
    return G.reshape(2 * N, n), gd.reshape(2 * N)


def dof_rates(model, kin, dq) -> np.ndarray:
    """u = G dq (2N,): heave rates of the waterplane centres (m/s) and pitch rates (rad/s)."""
    return dof_jacobian(model, kin)[0] @ dq


def bem_terms(model, kin, dq, z, dt: float):
    """The step's Cummins terms (reference, dense): ``(Madd (n, n), rhs_add (n,), G)`` with
    ``Madd = G^T (A_inf + D0) G`` and ``rhs_add = G^T (-A_inf gd + F_exp - D0 G dq / dt)``,
    ``F_exp = -(1/dt) Re C g z`` (the explicit step-mean memory force, N and N m); with
    them the step is ``(Mq + Madd)(v_next - v) = dt (rhs + rhs_add)`` (section 10)."""
    rad = model.radiation
    G, gd = dof_jacobian(model, kin)
    e, g, h, D0, band = rad.discrete(dt)
    F = rad.step_force(z, dt) if z is not None else np.zeros(2 * model.pontoons)
    u = G @ dq
    Madd = G.T @ (rad.A_inf + D0) @ G
    rhs = G.T @ (-rad.A_inf @ gd + F - D0 @ u / dt)
    return Madd, rhs, G
