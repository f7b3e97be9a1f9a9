"""The fast engine's shared layout: the model's parameter vector, the step's work arrays
and the kernels' status codes.

Every kernel module of the fast engine (:mod:`fast_loads`, :mod:`fast_sweep`,
:mod:`fast_qp`, :mod:`fast_step_kernel`) indexes its arrays with these names, and
:func:`floating_bridge_twin.core.engines.fast.params` fills the parameter vector;
numba reads the integer constants at compile time.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Parameter vector layout (filled by ``fast.params``).
P_L, P_HINGE_H, P_CX, P_CZ, P_DECK_E, P_MASS, P_IC, P_DM, P_DI, P_RGB, P_DEPTH, \
    P_NONLIN, P_CZD, P_CTH, P_KL, P_CL, P_KR, P_CR, P_ZEQ, P_MOVING_MASS, P_FOOT, \
    P_ALPHA0, P_N, P_G, P_HAS_L, P_HAS_R = range(26)
N_PARAMS = 26

#: Rows of a workspace's float matrix ``wf`` (:func:`workspace`), each n = N + 1 long:
#: pitch, pitch rate, node x/z, node velocities, velocity-only node accelerations
#: (N + 1), the sweep's right-hand sides, solutions and pivots, the QP's bounds (N - 1).
(W_TH, W_OM, W_NX, W_NZ, W_VNX, W_VNZ, W_ANX, W_ANZ, W_TAU, W_IMP, W_P, W_X, W_LAM, W_D,
 W_U, W_VF, W_DG, W_ZERO, W_VAL, W_LO, W_HI, W_Y) = range(22)
N_WF = 22

#: Status codes of the step and projection kernels (0: success).
OK, NOT_PD, QP_FAIL, NOT_FINITE = 0, 1, 2, 3


@njit(cache=True)
def workspace(n):
    """The work arrays of one step for a chain of n = N + 1 coordinates, in five blocks:
    ``(wf (N_WF, n) float, w6 (2, n, 6) float (link and articulated inertias), w3 (5, n, 3)
    float (joint axes, articulated bias forces, U, pontoon forces f and impulses fi),
    wb (2, n) bool (prescribed joints, QP point hinges), wi (2, n) int8 (QP sides:
    current, next))``. Row W_ZERO stays zero. A step allocates nothing else; the step
    kernel makes them itself, as numba's unboxing of five more arguments from Python
    costs more than these allocations."""
    wf = np.empty((N_WF, n))
    wf[W_ZERO, :] = 0.0
    wb = np.zeros((2, n), dtype=np.bool_)
    return wf, np.empty((2, n, 6)), np.empty((5, n, 3)), wb, np.empty((2, n), dtype=np.int8)
