"""The linear model of the bridge about its unloaded equilibrium: Mq, Cd, K and the node map.

:func:`linearise` gives ``Mq ddq + Cd dq + K q = 0`` about the unloaded static equilibrium
(docs/physics.md section 7): K and Cd by central finite differences of the generalised
forces of :func:`dynamics.assemble`, Mq from :func:`dynamics.mass_matrix` (under
``hydro.model: bem`` plus ``G^T A_inf G``, section 10). :func:`half_waves` counts a mode
shape's half-wavelengths. Both are the common ground of :mod:`analysis.linear` (modes,
dispersion, the report) and :mod:`analysis.linear_bem` (A(omega) at each mode's own
frequency), which import them from here; ``analysis.linear`` re-exports them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from floating_bridge_twin.core.dynamics import assemble, mass_matrix
from floating_bridge_twin.core.kinematics import kinematics, node_heights
from floating_bridge_twin.core.state import equilibrium_state

__all__ = ['LinearModel', 'linearise', 'half_waves']


@dataclass(frozen=True)
class LinearModel:
    """Mq, Cd, K (n, n) about q_eq (n,), and Phi (N+1, n): node displacement per coordinate."""

    q_eq: np.ndarray
    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    Phi: np.ndarray


def _rhs(model, q, dq):
    kin = kinematics(q, dq, model.pontoon_length)
    return assemble(model, kin, None).rhs


def linearise(model, *, h_q: float = 1e-6, h_dq: float = 1e-4) -> LinearModel:
    """Mass, damping and stiffness about the unloaded equilibrium (no vehicle).

    h_q (m or rad) and h_dq (m/s or rad/s) are the central-difference steps.
    """
    q0 = equilibrium_state(model, vehicle_mass=0.0).q
    n = q0.size
    z = np.zeros(n)
    K = np.empty((n, n))
    C = np.empty((n, n))
    Phi = np.empty((model.pontoons + 1, n))
    for i in range(n):
        e = np.zeros(n)
        e[i] = 1.0
        K[:, i] = -(_rhs(model, q0 + h_q * e, z) - _rhs(model, q0 - h_q * e, z)) / (2 * h_q)
        C[:, i] = -(_rhs(model, q0, h_dq * e) - _rhs(model, q0, -h_dq * e)) / (2 * h_dq)
        Phi[:, i] = (node_heights(q0 + h_q * e, model.pontoon_length)
                     - node_heights(q0 - h_q * e, model.pontoon_length)) / (2 * h_q)
    M = mass_matrix(model, q0)
    if model.hydro_model == 'bem':
        # the water's infinite-frequency added mass through the DOF Jacobian
        # (docs/physics.md section 10); the memory (frequency dependence, radiation
        # damping) is not in this constant-coefficient model
        from floating_bridge_twin.core.cummins import dof_jacobian
        G, _ = dof_jacobian(model, kinematics(q0, z, model.pontoon_length))
        M = M + G.T @ model.radiation.A_inf @ G
    sym = lambda A: 0.5 * (A + A.T)     # noqa: E731  (FD noise only; both are symmetric)
    return LinearModel(q0, M, sym(C), sym(K), Phi)


def half_waves(shapes: np.ndarray, zero: float = 1e-6, held: float = 0.2) -> np.ndarray:
    """Half-wavelengths on the bridge of each mode shape (modes, N+1) -> (modes,) int.

    Sign changes of the node shape (values below ``zero`` skipped), plus one when
    both ends are held (|end| < ``held``: a mode like ``sin(j pi x / L)`` has j - 1
    interior sign changes; a free-end mode ``cos(j pi x / L)`` has j).
    """
    out = np.empty(shapes.shape[0], dtype=int)
    for i, r in enumerate(shapes):
        sg = np.sign(r[np.abs(r) >= zero])
        out[i] = np.count_nonzero(np.diff(sg) != 0)
        if abs(r[0]) < held and abs(r[-1]) < held:
            out[i] += 1
    return out
