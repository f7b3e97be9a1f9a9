"""Linear analysis with the BEM water at each mode's own frequency (analysis/linear_bem.py).

The water is the known passive system of :func:`core.radiation.known_system_database`
(4 pontoons of the reference size), whose A(omega) and B(omega) have closed forms: the
checks below compare with those closed forms, not with the code's own interpolation
or realisation.
"""

import math

import numpy as np
import pytest
from scipy.linalg import eigh

from floating_bridge_twin.analysis.linear import analyse, linearise
from floating_bridge_twin.analysis.linear_bem import _jacobian, frequency_dependent, water_at
from floating_bridge_twin.core import radiation as rd
from floating_bridge_twin.core.dynamics import mass_matrix
from floating_bridge_twin.core.errors import InputError
from floating_bridge_twin.core.model import BridgeModel

N = 4


def _exact(raw, w):
    """A(omega), B(omega) (2N, 2N) of the known system in closed form (its docstring)."""
    A = raw['added_mass_inf'].copy()
    B = np.zeros_like(A)
    for (a, b), M in zip(raw['_kernel_terms'], raw['_kernel_M']):
        B += w / (2 * b) * (a / (a * a + (w - b) ** 2) - a / (a * a + (w + b) ** 2)) * M
        A += ((b + w) / (a * a + (b + w) ** 2) + (b - w) / (a * a + (b - w) ** 2)) * M / (2 * b)
    return A, B


@pytest.fixture(scope='module')
def known(tmp_path_factory):
    raw = rd.known_system_database(N, omega=np.arange(0.02, 30.0001, 0.02))
    path = tmp_path_factory.mktemp('linbem') / f'known{N}.npz'
    np.savez(path, **raw)
    model = BridgeModel(pontoons=N, hydro_model='bem', hydro_database=str(path))
    return model, raw


def test_each_mode_sits_at_its_own_frequency_with_the_closed_form_water(known):
    """Every free-hinge mode's frequency w_j is a fixed point of the closed-form water:
    w_j equals the j-th eigenfrequency of (K, M0 + G^T A_exact(w_j) G) to 2e-4, its
    radiation damping ratio is v^T G^T B_exact(w_j) G v / (2 w_j v^T M v) to 2e-3 (the
    database's linear interpolation at 0.02 rad/s steps is the only approximation), and
    the frequencies differ from the A_inf ones (the test is not satisfied by A_inf)."""
    model, raw = known
    lin = linearise(model)
    fd = frequency_dependent(model, lin)
    assert fd['source'] == 'database'
    G = _jacobian(model, lin.q_eq)
    M0 = mass_matrix(model, lin.q_eq, added=False)
    moved = 0.0
    for j, m in enumerate(fd['modes']):
        w = m['omega_rad_s']
        A, B = _exact(raw, w)
        w2, V = eigh(lin.K, M0 + G.T @ A @ G)
        assert math.sqrt(w2[j]) == pytest.approx(w, rel=2e-4), j
        v = V[:, j]
        z = (v @ G.T @ B @ G @ v) / (2 * w * (v @ (M0 + G.T @ A @ G) @ v))
        assert m['radiation_damping_ratio'] == pytest.approx(z, rel=2e-3, abs=1e-6), j
        assert m['damping_ratio'] >= m['radiation_damping_ratio'] - 1e-12
        assert m['period_s'] == pytest.approx(2 * math.pi / w)
        moved = max(moved, abs(w / m['omega_A_inf_rad_s'] - 1.0))
    assert moved > 0.01
    assert fd['periods_s'] == sorted(fd['periods_s'], reverse=True)


def test_realisation_agrees_with_the_database_and_analyse_carries_it(known):
    """The realisation the time domain integrates gives the same modes as the database
    (periods within 1 %, damping ratios within 0.01: the known system is fitted well),
    ``analyse`` reports ``frequency_dependent`` under bem only, and the water is refused
    for a coefficient model and a frequency that is not > 0."""
    model, _ = known
    lin = linearise(model)
    db = frequency_dependent(model, lin, source='database')
    re = frequency_dependent(model, lin, source='realisation')
    for a, b in zip(db['modes'], re['modes']):
        assert b['period_s'] == pytest.approx(a['period_s'], rel=1e-2)
        assert b['damping_ratio'] == pytest.approx(a['damping_ratio'], abs=1e-2)
    out = analyse(model)
    assert out['frequency_dependent']['periods_s'] == pytest.approx(db['periods_s'])
    coef = model.replace(hydro_model='coefficients')
    assert 'frequency_dependent' not in analyse(coef)
    with pytest.raises(InputError, match='hydro.model'):
        water_at(coef, 1.0)
    with pytest.raises(InputError, match='omega = 0.0 rad/s'):
        water_at(model, 0.0)


def test_a_database_given_directly_replaces_the_models_water(known):
    """``database=`` (used for water depths whose radiation the time domain cannot
    realise) gives, on the same bridge built with the coefficient model, the same modes
    as the bem model reading that database itself (1e-9): the structure is the bridge's,
    the water the database's alone."""
    from floating_bridge_twin.core.hydro_db import load_database
    model, _ = known
    own = frequency_dependent(model, source='database')
    coef = model.replace(hydro_model='coefficients')
    other = frequency_dependent(coef, database=load_database(model.hydro_database))
    for a, b in zip(own['modes'], other['modes']):
        assert b['omega_rad_s'] == pytest.approx(a['omega_rad_s'], rel=1e-9)
        assert b['damping_ratio'] == pytest.approx(a['damping_ratio'], rel=1e-9)
