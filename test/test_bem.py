"""hydro.model: bem in the model and both engines (docs/physics.md section 10).

Proves: the fast engine's dense-mass BEM path (Mq from the compiled link inertias, the
compiled DOF Jacobian and banded memory force) agrees with the reference (Mq by the
homogeneous matrix method + dense Cummins terms) to 1e-9 over hundreds of steps at
N = 15, stops and vehicle included; errors leave the state (radiation state included)
untouched; the database is validated against the bridge with one-line errors; the
Toeplitz extension of a short database reproduces a longer one's coupling.
"""

import numpy as np
import pytest
import yaml

from floating_bridge_twin.core import radiation as rd
from floating_bridge_twin.core.engines import fast, reference, warm
from floating_bridge_twin.core.errors import ConfigError, NumericalError
from floating_bridge_twin.core.hydro_db import load_database
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.core.state import equilibrium_state


@pytest.fixture(scope='module', autouse=True)
def _compiled():
    warm.warm_up(bem=True)


@pytest.fixture(scope='module')
def dbdir(tmp_path_factory):
    d = tmp_path_factory.mktemp('bem')
    for N in (3, 9, 15):
        np.savez(d / f'known{N}.npz', **rd.known_system_database(N))
    return d


def _rel(a, b):
    return np.abs(a - b).max() / max(np.abs(b).max(), 1e-12)


@pytest.mark.parametrize('case', ['landing', 'stops_footprint'])
def test_fast_matches_reference_n15(dbdir, case):
    """200 steps (landing: a 50 t point moving mass arriving from the shore at 10 m/s) or
    250 steps (a random state with hinges driven into their stops, 9 m footprint): q, dq,
    the radiation state agree to 1e-9 of their size at every step (floors: 1e-3 m/s or
    rad/s, 1e-6 m s for the radiation state) and the stop impulses to 1e-9 of the run's
    largest, stop sides identical at every step. Measured on the stops case: q 1.0e-12,
    dq 1.1e-10, impulses 1.2e-9 of the step's own (the coefficient engines differ by
    1.0e-9 on the same case: cond(Mq) ~ 1e6 either way)."""
    kw = dict(vehicle_footprint=9.0) if case == 'stops_footprint' else {}
    mr = BridgeModel(pontoons=15, hydro_model='bem', hydro_database=str(dbdir / 'known15.npz'),
                     engine='reference', **kw)
    mf = mr.replace(engine='fast')
    if case == 'landing':
        sr = equilibrium_state(mr, vehicle_x=-0.5, vehicle_speed=10.0)
        steps = 200
    else:
        rng = np.random.default_rng(7)
        sr = equilibrium_state(mr, vehicle_x=20.0, vehicle_speed=8.0)
        sr.q[2:] = rng.uniform(-1, 1, 14) * mr.hinge_play
        sr.dq[:] = 0.3 * rng.standard_normal(16)
        steps = 250
    sf = sr.copy()
    hit_stop = False
    d_imp = s_imp = 0.0
    for _ in range(steps):
        reference.step(mr, sr)
        fast.step(mf, sf)
        assert np.array_equal(sr.stop_side, sf.stop_side)
        hit_stop |= bool(np.any(sr.stop_side))
        assert _rel(sf.q, sr.q) <= 1e-9
        assert np.abs(sf.dq - sr.dq).max() <= 1e-9 * max(np.abs(sr.dq).max(), 1e-3)
        d_imp = max(d_imp, np.abs(sf.stop_impulse - sr.stop_impulse).max())
        s_imp = max(s_imp, np.abs(sr.stop_impulse).max())
        assert np.abs(sf.radiation - sr.radiation).max() <= \
            1e-9 * max(np.abs(sr.radiation).max(), 1e-6)
    assert d_imp <= 1e-9 * max(s_imp, 1.0)
    assert hit_stop or case == 'landing'


@pytest.mark.parametrize('engine', ['reference', 'fast'])
def test_errors_leave_bem_state_untouched(dbdir, engine):
    """A non-finite state raises NumericalError and leaves q, dq and the radiation state as
    they were; a copied state carries its own radiation state."""
    m = BridgeModel(pontoons=3, hydro_model='bem', hydro_database=str(dbdir / 'known3.npz'),
                    engine=engine)
    s = equilibrium_state(m)
    for _ in range(3):
        fast.step(m, s) if engine == 'fast' else reference.step(m, s)
    c = s.copy()
    assert c.radiation is not s.radiation and np.array_equal(c.radiation, s.radiation)
    s.q[3] = np.nan
    before = s.copy()
    with pytest.raises(NumericalError):
        fast.step(m, s) if engine == 'fast' else reference.step(m, s)
    assert s.steps == before.steps and np.array_equal(s.radiation, before.radiation)
    assert np.array_equal(s.q, before.q, equal_nan=True)


def test_toeplitz_extension_and_truncation(dbdir):
    """A 9-pontoon database extended to 15 pontoons (translation invariance: the known
    system is exactly Toeplitz along the chain) gives the 15-pontoon A_inf to 1e-9 within
    the coupling range and the 15-pontoon B(w) with a truncation error that falls with
    the range R: R = 8 within 2 % of max |B| (measured 0.72 %, R = 6: 2.0 %, R = 4: 5.6 %,
    R = 2: 16 %; the known system decays as 0.6^d)."""
    db9 = load_database(dbdir / 'known9.npz')
    db15 = load_database(dbdir / 'known15.npz')
    ext = rd.build_radiation(db9, 15)
    assert ext.coupling_range == 8
    d = np.abs(np.subtract.outer(np.arange(30) // 2, np.arange(30) // 2))
    inside = d <= 8
    assert np.abs(ext.A_inf - db15.added_mass_inf)[inside].max() <= \
        1e-9 * np.abs(db15.added_mass_inf).max()
    assert np.all(ext.A_inf[~inside] == 0.0)
    w = db15.omega[::20]
    Bx = db15.radiation_damping[::20]
    errs = {}
    for R in (2, 4, 8):
        blocks = ext.blocks.copy()
        blocks[:, :8 - R] = 0.0
        blocks[:, 9 + R:] = 0.0
        trunc = rd.Radiation(15, 8, ext.poles, blocks, ext.A_inf, ext.fit_error)
        B = rd.realised_frequency_response(trunc.poles, trunc.dense_residues(), w)[1]
        errs[R] = _rel(B, Bx)
    assert errs[8] <= 0.02 and errs[8] < errs[4] < errs[2]


def _write(path, **over):
    raw = rd.known_system_database(3)
    raw.update(over)
    np.savez(path, **raw)
    return path


def test_config_keys_and_database_validation(tmp_path):
    """hydro.model absent keeps the coefficient model (its YAML form has no BEM keys);
    bem with a relative hydro.database is resolved from the YAML's folder and round-trips;
    a missing database, a missing key, wrong shapes, asymmetric matrices and a database
    for another bridge each fail with a one-line ConfigError naming the key and unit."""
    coef = BridgeModel(pontoons=3)
    assert 'model' not in coef.to_dict()['hydro'] and coef.radiation is None
    assert coef.added_mass == 1.8 * coef.pontoon_mass
    _write(tmp_path / 'db.npz')
    cfg = {'bridge': {'pontoons': 3}, 'hydro': {'model': 'bem', 'database': 'db.npz'}}
    (tmp_path / 'bem.yaml').write_text(yaml.safe_dump(cfg))
    m = BridgeModel.from_yaml(tmp_path / 'bem.yaml')
    assert m.hydro_database == str((tmp_path / 'db.npz').resolve())
    assert m.added_mass == 0.0 and m.added_pitch_inertia == 0.0
    assert BridgeModel.from_dict(m.to_dict()) == m
    with pytest.raises(ConfigError, match='hydro.model: bem needs hydro.database'):
        BridgeModel(pontoons=3, hydro_model='bem')
    with pytest.raises(ConfigError, match="hydro.model must be one of"):
        BridgeModel(pontoons=3, hydro_model='panel')
    with pytest.raises(ConfigError, match='cannot read'):
        BridgeModel(pontoons=3, hydro_model='bem', hydro_database=str(tmp_path / 'none.npz'))
    bad = {
        'width': (dict(pontoon_width_m=np.array(9.0)), r'pontoon_width_m = 9 m .*8\.1 m'),
        'shape': (dict(added_mass_inf=np.eye(4)), r'added_mass_inf must have shape \(6, 6\)'),
        'asym': (dict(added_mass_inf=np.eye(6) + np.triu(np.ones((6, 6)), 1)),
                 'added_mass_inf is not symmetric'),
        'nan': (dict(radiation_damping=np.full((800, 6, 6), np.nan)),
                'radiation_damping has non-finite'),
        'draft': (dict(draft_m=np.array(0.2)), r'draft_m = 0.2 m'),
    }
    for name, (over, msg) in bad.items():
        p = _write(tmp_path / f'{name}.npz', **over)
        with pytest.raises(ConfigError, match=msg):
            BridgeModel(pontoons=3, hydro_model='bem', hydro_database=str(p))
    raw = rd.known_system_database(3)
    del raw['omega']
    np.savez(tmp_path / 'nokey.npz', **raw)
    with pytest.raises(ConfigError, match="key 'omega' missing"):
        BridgeModel(pontoons=3, hydro_model='bem', hydro_database=str(tmp_path / 'nokey.npz'))
    with pytest.raises(ConfigError, match='extends to longer bridges, not shorter'):
        BridgeModel(pontoons=2, hydro_model='bem', hydro_database=str(tmp_path / 'db.npz'))


def test_non_passive_database_is_refused(tmp_path):
    """A database whose radiation damping is negative in a band (an active 'radiation'
    that would feed energy into the bridge) is refused twice over: by the loader's PSD
    check of B, and, bypassing the loader, by the realisation, which finds no passive
    residues (ConfigError 'no passive realisation')."""
    from floating_bridge_twin.core.hydro_db import HydroDatabase
    raw = rd.known_system_database(3)
    w = raw['omega'][:, None, None]
    raw['radiation_damping'] = raw['radiation_damping'] * (1.0 - 1.5 * np.exp(-(w - 4.0) ** 2))
    assert np.linalg.eigvalsh(raw['radiation_damping'])[:, 0].min() < 0.0
    np.savez(tmp_path / 'active.npz', **raw)
    with pytest.raises(ConfigError, match='not positive semi-definite'):
        BridgeModel(pontoons=3, hydro_model='bem', hydro_database=str(tmp_path / 'active.npz'))
    db = HydroDatabase('active', raw['omega'], raw['added_mass'], raw['radiation_damping'],
                       raw['added_mass_inf'], 3, 6.7, 8.1, 0.0978, np.inf, 1025.0)
    with pytest.raises(ConfigError, match='no passive realisation'):
        rd.build_radiation(db, 3)
