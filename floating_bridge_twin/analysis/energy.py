"""Mechanical energy of the bridge (J): kinetic (rigid + added) and potential.

Used by tests to show conservation (no damping, no stops) and that stops never add
energy. ``T = sum_k tr(W_0k J_0k W_0k^T)/2 + dm vz_c^2/2 + dI w^2/2``;
``V = sum_k -tr(Hg J_0k) + buoyancy potential + end springs``.
"""

from __future__ import annotations

import numpy as np

from floating_bridge_twin.core.dynamics import pseudo_inertias
from floating_bridge_twin.core.homogeneous import gravity_potential, kinetic_energy
from floating_bridge_twin.core.hydro import buoyancy_potential
from floating_bridge_twin.core.kinematics import kinematics

__all__ = ['energy']


def energy(model, q, dq) -> dict[str, float]:
    """Energy terms (J) at (q, dq): kinetic, gravity, buoyancy, springs and total."""
    kin = kinematics(np.asarray(q, float), np.asarray(dq, float), model.pontoon_length)
    J0 = pseudo_inertias(model, kin)
    T = float(np.sum(kinetic_energy(kin.W_0k, J0)))
    Pc0 = kin.M_0k @ np.append(model.centroid_in_pontoon, 1.0)
    vz = np.einsum('kj,kj->k', kin.W_0k[:, 2, :], Pc0)
    T += 0.5 * model.added_mass * float(vz @ vz) + 0.5 * model.added_pitch_inertia * float(
        kin.omega @ kin.omega)
    Vg = float(np.sum(gravity_potential(J0)))
    Vb = buoyancy_potential(kin, model)
    z_eq = model.hinge_height - model.draft
    (kl, _), (kr, _) = model.end_constants()
    Vs = 0.5 * kl * (kin.node_z[0] - z_eq) ** 2 + 0.5 * kr * (kin.node_z[-1] - z_eq) ** 2
    return {'kinetic': T, 'gravity': Vg, 'buoyancy': Vb, 'springs': float(Vs),
            'total': T + Vg + Vb + float(Vs)}
