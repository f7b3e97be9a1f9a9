"""The fast engine's memory-force kernel on a long bridge (docs/physics.md section 10).

Proves: :func:`fast_bem.memory_force` with the shared interior rows of
:func:`fast_bem.band_weights` gives the explicit step-mean memory force of the dense
numpy formula (:meth:`Radiation.step_force`, ``-(1/dt) Re sum_jp C_ijp g_p z_jp``, no code in
common) on a 40-pontoon bridge extended from a 9-pontoon known-system database, and that the
interior rows really are stored once.
"""

import numpy as np
import pytest

from floating_bridge_twin.core import radiation as rd
from floating_bridge_twin.core.engines import fast_bem
from floating_bridge_twin.core.hydro_db import load_database


@pytest.fixture(scope='module')
def long_rad(tmp_path_factory):
    path = tmp_path_factory.mktemp('db') / 'known9.npz'
    np.savez(path, **rd.known_system_database(9))
    return rd.build_radiation(load_database(path), 40, 6)


@pytest.mark.parametrize('dt', [1e-3, 0.01])
def test_shared_rows_give_the_dense_memory_force(long_rad, dt):
    """N = 40, R = 6 from a 9-pontoon database: the pontoons at least R + 1 from both ends
    (where every pair comes from the same database pairs) share one stored row, so the kernel
    keeps far fewer than 40 rows; on random radiation states its force equals the dense
    formula to 1e-12 of the largest force (the two differ only by the order of summation),
    and a row that differed from its neighbour would show: the same check with one interior
    residue perturbed fails."""
    rad = long_rad
    N, R, r = rad.n_pontoons, rad.coupling_range, rad.n_states
    W, row = fast_bem.band_weights(rad, dt)
    assert row.shape == (N,) and W.shape == (row.max() + 1, 2, (2 * R + 1) * 2 * 2 * r)
    assert W.shape[0] <= 2 * (R + 2) + 1 < N
    interior = np.arange(R + 2, N - R - 2)
    assert np.all(row[interior] == row[interior[0]])
    rng = np.random.default_rng(5)
    F = np.empty(2 * N)
    for _ in range(3):
        z = rng.standard_normal((2 * N, r)) + 1j * rng.standard_normal((2 * N, r))
        fast_bem.memory_force(W, row, R, fast_bem.state_floats(z), F)
        want = rad.step_force(z, dt)
        assert np.abs(F - want).max() <= 1e-12 * np.abs(want).max()
    # a perturbed interior block must change the answer (the check can fail)
    blocks = rad.blocks.copy()
    blocks[N // 2, R + 1] *= 1.5
    other = rd.Radiation(N, R, rad.poles, blocks, rad.A_inf, rad.fit_error)
    W2, row2 = fast_bem.band_weights(other, dt)
    assert W2.shape[0] > W.shape[0]
    fast_bem.memory_force(W2, row2, R, fast_bem.state_floats(z), F)
    assert np.abs(F - want).max() > 1e-6 * np.abs(want).max()
    assert np.abs(F - other.step_force(z, dt)).max() <= 1e-12 * np.abs(want).max()
