"""The fast kernels' parameter vector of a model, their status messages and QP counters.

Plain numpy, no numba: :func:`params` packs a :class:`~floating_bridge_twin.core.model.BridgeModel`
into the vector every ``fast_*`` kernel reads (indices in :mod:`fast_layout`);
:data:`QP_SWEEPS` counts the hinge-QP sweeps of every kernel call of the process;
:func:`status_message` says what a kernel's status code means. Below :mod:`fast`,
:mod:`fast_bem`, :mod:`fast_crossing` and the ensembles, which all read them (``fast``
re-exports them: ``fast.params`` is this function).
"""

from __future__ import annotations

import numpy as np

from floating_bridge_twin.core.engines import fast_layout as fl
from floating_bridge_twin.core.homogeneous import GRAVITY

__all__ = ['params', 'QP_SWEEPS', 'status_message']

_CACHE: dict[int, tuple] = {}

#: Hinge-QP sweeps taken so far in this process: [PDAS rounds, primal-fallback rounds]
#: (each one O(N) hybrid-dynamics sweep); read by the benchmarks.
QP_SWEEPS = np.zeros(2, dtype=np.int64)
_CACHE_MAX = 64


def params(model) -> np.ndarray:
    """The model's constants as the kernels' parameter vector (cached per model object)."""
    hit = _CACHE.get(id(model))
    if hit is not None and hit[0] is model:
        return hit[1]
    par = np.zeros(fl.N_PARAMS)
    par[fl.P_L] = model.pontoon_length
    par[fl.P_HINGE_H] = model.hinge_height
    cx, _, cz = model.centroid_in_pontoon
    par[fl.P_CX] = cx
    par[fl.P_CZ] = cz
    par[fl.P_DECK_E] = model.deck_z_in_pontoon
    par[fl.P_MASS] = model.pontoon_mass
    par[fl.P_IC] = model.pitch_inertia
    par[fl.P_DM] = model.added_mass
    par[fl.P_DI] = model.added_pitch_inertia
    par[fl.P_RGB] = model.water_density * GRAVITY * model.pontoon_width
    par[fl.P_DEPTH] = model.pontoon_depth
    par[fl.P_NONLIN] = 1.0 if model.buoyancy == 'nonlinear' else 0.0
    par[fl.P_CZD] = model.heave_damping
    par[fl.P_CTH] = model.pitch_damping
    (kl, cl), (kr, cr) = model.end_constants()
    par[fl.P_KL], par[fl.P_CL], par[fl.P_KR], par[fl.P_CR] = kl, cl, kr, cr
    par[fl.P_HAS_L] = 1.0 if (kl or cl) else 0.0
    par[fl.P_HAS_R] = 1.0 if (kr or cr) else 0.0
    par[fl.P_ZEQ] = model.hinge_height - model.draft
    par[fl.P_MOVING_MASS] = 1.0 if model.vehicle_model == 'moving_mass' else 0.0
    par[fl.P_FOOT] = model.vehicle_footprint
    par[fl.P_ALPHA0] = model.hinge_play if model.has_stops else -1.0
    par[fl.P_N] = model.pontoons
    par[fl.P_G] = GRAVITY
    par.setflags(write=False)
    if len(_CACHE) >= _CACHE_MAX:
        _CACHE.clear()
    _CACHE[id(model)] = (model, par)
    return par


_MESSAGES = {
    fl.NOT_PD: 'mass matrix not positive definite or not finite',
    fl.QP_FAIL: 'hinge stop projection did not converge',
    fl.NOT_FINITE: 'non-finite state after the step',
}


def status_message(status: int) -> str:
    """What a kernel's status code (``fast_layout.NOT_PD`` ...) means, for an error."""
    return _MESSAGES.get(status, 'step failed')
