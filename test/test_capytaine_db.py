"""The BEM database path (floating_bridge_twin.analysis.bem) and the shipped database.

Coarse meshes and few frequencies keep each test to a few seconds; the converged
numbers are in docs/hydro_database.md (scripts/hydro_convergence.py).
"""

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from floating_bridge_twin.analysis.bem import checks
from floating_bridge_twin.analysis.bem.database import (
    KEYS, assemble, check_database, config_hash, write_database)
from floating_bridge_twin.analysis.bem.generate import database_fields, hull_spec
from floating_bridge_twin.analysis.bem.hull import HullSpec, build_body, dof_names
from floating_bridge_twin.analysis.bem.solve import solve_frequency
from floating_bridge_twin.core.errors import ConfigError
from floating_bridge_twin.core.model import BridgeModel

ROOT = Path(__file__).resolve().parent.parent
REF_YAML = ROOT / 'msg_config' / 'reference_50t_coefficients.yaml'
SHIPPED = ROOT / 'msg_config' / 'hydro' / 'reference_deep.npz'
DRAFT = 5440.0 / (1025.0 * 8.1 * 6.7)
#: Coarse (1.675 m) vs shipped (0.7 m) at 0.5 and 1.0 rad/s, relative; measured: A 3.9 %
#: (Frobenius), 0.7-1.5 % (middle heave, neighbour); B 0.9-1.9 % (Frobenius), 0.6 %.
REGEN_TOL_A = 0.06
REGEN_TOL_B = 0.03
#: Ogilvie's A_inf from the shipped A, B vs Capytaine's omega = inf, relative Frobenius;
#: measured 1.4 % (B's tail above 6 rad/s, 3.7 % of its peak at 6 rad/s, is cut).
OGILVIE_TOL = 0.03


def _solve(spec, omega, *, symmetric=True, depth=math.inf):
    import capytaine as cpt
    body = build_body(spec, lid=False, symmetric=symmetric)
    return solve_frequency(body, cpt.BEMSolver(), omega, rho=1025.0, g=9.81, depth_m=depth,
                           names=dof_names(spec.n_pontoons))


@pytest.mark.parametrize('n', [2, 3])
def test_hull_mesh_panels_modes_and_symmetric_solve(n):
    """The hull mesh and its modes are the contract's, and the symmetric solve is exact.

    Every panel lies inside one pontoon; normals point out of the hull into the water;
    heave_k moves only pontoon k's panels, up; pitch_k moves a point at x by
    -(x - x_c) (the twin's sign). The nested xOz/yOz-symmetric solve equals the plain
    mesh's to 1e-8 for N even (x = 0 a pontoon boundary) and odd (a pontoon cut in two),
    so the non-symmetric modes (pitch_0) are solved right by the block-circulant system.
    """
    spec = HullSpec(n, 6.7, 8.1, DRAFT, 1.7)
    body = build_body(spec, lid=False)
    mesh = body.mesh.merged()
    v = mesh.vertices[mesh.faces]                               # (F, 4, 3)
    half, l = 0.5 * spec.bridge_length_m, spec.pontoon_length_m
    k_lo = np.clip(np.floor((mesh.faces_centers[:, 0] + half) / l), 0, n - 1)
    assert np.all(v[..., 0].min(1) >= k_lo * l - half - 1e-9), 'a panel straddles two pontoons'
    assert np.all(v[..., 0].max(1) <= (k_lo + 1) * l - half + 1e-9), 'a panel straddles two pontoons'
    c, nrm = mesh.faces_centers, mesh.faces_normals
    outward = np.where(np.abs(c[:, 2] + DRAFT) < 1e-9, -nrm[:, 2],
                       np.where(np.abs(np.abs(c[:, 1]) - 4.05) < 1e-9, nrm[:, 1] * np.sign(c[:, 1]),
                                nrm[:, 0] * np.sign(c[:, 0])))
    assert np.allclose(outward, 1.0)
    for k, xc in enumerate(spec.x_centres_bem):
        on = k_lo == k
        heave = body.dofs[f'heave_{k}'].evaluate_motion(body.mesh)
        pitch = body.dofs[f'pitch_{k}'].evaluate_motion(body.mesh)
        cc = body.mesh.faces_centers
        on_b = np.clip(np.floor((cc[:, 0] + half) / l), 0, n - 1) == k
        assert np.allclose(heave[on_b], [0, 0, 1]) and np.allclose(heave[~on_b], 0)
        assert np.allclose(pitch[on_b, 2], -(cc[on_b, 0] - xc)) and np.allclose(pitch[~on_b], 0)
        assert on.sum() == on_b.sum()
    a_s, b_s = _solve(spec, 1.5)
    a_p, b_p = _solve(spec, 1.5, symmetric=False)
    np.testing.assert_allclose(a_s, a_p, rtol=1e-8, atol=1e-8 * np.abs(a_p).max())
    np.testing.assert_allclose(b_s, b_p, rtol=1e-8, atol=1e-8 * np.abs(b_p).max())


def test_generalised_modes_add_up_to_the_rigid_hull():
    """Sum_ij A(heave_i, heave_j) is the rigid box's heave added mass (a separate solve).

    The heave modes partition the hull, so their sum is the rigid vertical translation
    of the whole box; Capytaine's own rigid ``Heave`` dof on the plain mesh, solved
    independently, must give the same A and B (to 1e-6), which checks the submesh
    masks, the assembly of the matrix (rows influenced, columns radiating) and units.
    """
    import capytaine as cpt
    spec = HullSpec(3, 6.7, 8.1, DRAFT, 1.7)
    a, b = _solve(spec, 1.2)
    mesh = build_body(spec, lid=False, symmetric=False).mesh
    rigid = cpt.FloatingBody(mesh=mesh, dofs=cpt.rigid_body_dofs(only=['Heave']))
    r = cpt.BEMSolver().solve(cpt.RadiationProblem(body=rigid, radiating_dof='Heave', omega=1.2,
                                                   rho=1025.0, g=9.81), keep_details=False)
    idx = np.arange(0, 6, 2)
    assert a[np.ix_(idx, idx)].sum() == pytest.approx(r.added_mass['Heave'], rel=1e-6)
    assert b[np.ix_(idx, idx)].sum() == pytest.approx(r.radiation_damping['Heave'], rel=1e-6)
    # the thin pontoon's heave added mass is many times its 5440 kg (the premise)
    assert a[2, 2] > 10 * 5440.0


def _random_spd(n, rng, lo=1.0):
    q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return (q * rng.uniform(lo, 10.0, n)) @ q.T


def test_eigen_clip_is_the_nearest_positive_definite_matrix():
    """Eigenvalue clipping leaves a PD matrix alone and otherwise moves it the least.

    For a symmetric M with eigenvalues w, the nearest (Frobenius) symmetric matrix with
    eigenvalues >= f has distance sqrt(sum (f - w_i)^2 over w_i < f) (Higham 1988);
    the repaired matrix must be PD at that distance, and random symmetric perturbations
    of it that stay above the floor are never closer to M.
    """
    rng = np.random.default_rng(3)
    spd = _random_spd(6, rng)
    out, changed = checks.nearest_positive_definite(spd)
    assert not changed and np.allclose(out, spd)
    q, _ = np.linalg.qr(rng.standard_normal((6, 6)))
    w = np.array([-2.0, -0.5, 1.0, 2.0, 3.0, 4.0])
    m = (q * w) @ q.T
    fixed, changed = checks.nearest_positive_definite(m, floor_rel=1e-3)
    floor = 1e-3 * 4.0
    assert changed and np.linalg.eigvalsh(fixed)[0] == pytest.approx(floor, rel=1e-9)
    best = np.linalg.norm(fixed - m)
    assert best == pytest.approx(math.hypot(2.0 + floor, 0.5 + floor), rel=1e-12)
    for _ in range(50):
        e = rng.standard_normal((6, 6)) * 0.05
        cand = fixed + 0.5 * (e + e.T)
        if np.linalg.eigvalsh(cand)[0] >= floor:
            assert np.linalg.norm(cand - m) >= best - 1e-12
    asm = assemble(np.array([1.0, 2.0]), np.stack([spd, spd]), np.stack([spd, spd]), m)
    assert asm.repair == 'eigen-clip' and np.linalg.eigvalsh(asm.added_mass_inf)[0] > 0


def test_ogilvie_relation_on_a_known_kernel():
    """Ogilvie's A_inf recovers A_inf exactly for a system with a closed-form A(w), B(w).

    With the retardation kernel K(t) = c e^{-a t}: B(w) = int_0^inf K cos(w t) dt =
    c a / (a^2 + w^2) and A(w) = A_inf - (1/w) int_0^inf K sin(w t) dt =
    A_inf - c / (a^2 + w^2). Sampled every 0.1 rad/s on 0.1..30 rad/s (B decayed to
    2.5e-3 of B(0)), the estimate is within 1e-3 of the true A_inf; cut at 6 rad/s, the
    shipped database's range, where B is still 6 % of B(0), within 1 % (measured
    0.3 %), and the cut is felt (> 0.1 %), so the check can fail.
    """
    a_rate, c, a_inf = 1.5, 4.0e4, 2.0e4
    w = np.round(np.arange(0.1, 30.0 + 1e-9, 0.1), 10)
    b = (c * a_rate / (a_rate ** 2 + w ** 2))[:, None, None]
    a = (a_inf - c / (a_rate ** 2 + w ** 2))[:, None, None]
    est, spread = checks.ogilvie_added_mass_inf(w, a, b)
    assert est[0, 0] == pytest.approx(a_inf, rel=1e-3) and spread < 1e-3
    est, _ = checks.ogilvie_added_mass_inf(w[:60], a[:60], b[:60])
    assert est[0, 0] == pytest.approx(a_inf, rel=1e-2)
    assert abs(est[0, 0] / a_inf - 1) > 1e-3


def _fields(n=2, k=3):
    rng = np.random.default_rng(0)
    m = 2 * n
    a = np.stack([_random_spd(m, rng) for _ in range(k)]) * 1e4
    b = np.stack([_random_spd(m, rng, lo=0.1) for _ in range(k)]) * 1e3
    model = BridgeModel(pontoons=n)
    return {'omega': np.array([0.5, 1.0, 2.0])[:k], 'added_mass': a, 'radiation_damping': b,
            'added_mass_inf': _random_spd(m, rng) * 1e4, 'depth_m': math.inf,
            'rho_kg_m3': 1025.0, 'g_m_s2': 9.81, 'n_pontoons': n, 'pontoon_length_m': 6.7,
            'pontoon_width_m': 8.1, 'draft_m': model.draft,
            'x_centres_m': (np.arange(n) + 0.5) * 6.7, 'panel_size_m': 0.7, 'n_panels': 100,
            'config_hash': config_hash(model), 'capytaine_version': '3.0.0', 'repair': 'none'}


@pytest.mark.parametrize('corrupt, word', [
    (lambda d: d.pop('omega'), 'omega'),
    (lambda d: d.update(extra=1.0), 'extra'),
    (lambda d: d.update(omega=np.array([1.0, 0.5, 2.0])), 'omega'),
    (lambda d: d['added_mass'].__setitem__((0, 0, 1), 7.0), 'added_mass'),
    (lambda d: d.update(radiation_damping=-d['radiation_damping']), 'radiation_damping'),
    (lambda d: d.update(added_mass_inf=-d['added_mass_inf']), 'added_mass_inf'),
    (lambda d: d.update(added_mass=d['added_mass'][:, :3, :3]), 'added_mass'),
    (lambda d: d.update(x_centres_m=d['x_centres_m'] + 1.0), 'x_centres_m'),
    (lambda d: d.update(depth_m=-1.0), 'depth_m'),
    (lambda d: d.update(config_hash='abc'), 'config_hash'),
])
def test_check_database_refuses_each_defect(tmp_path, corrupt, word):
    """A valid database round-trips through the file; each single defect is refused by
    name (a ConfigError whose message names the key)."""
    d = _fields()
    write_database(tmp_path / 'db.npz', **d)
    with np.load(tmp_path / 'db.npz') as z:
        loaded = {k: z[k] for k in z.files}
    check_database(loaded)
    assert set(loaded) == set(KEYS) and str(loaded['repair']) == 'none'
    bad = _fields()
    corrupt(bad)
    with pytest.raises(ConfigError, match=word):
        write_database(tmp_path / 'bad.npz', **bad)
    assert not (tmp_path / 'bad.npz').exists()


def _cli(*args, cwd, capsys, monkeypatch):
    from floating_bridge_twin.cli.main import main
    monkeypatch.chdir(cwd)
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def test_hydro_command_writes_a_valid_database_and_refuses_bad_input(tmp_path, capsys,
                                                                    monkeypatch):
    """``hydro`` on a 2-pontoon bridge (coarse mesh, 2 frequencies, 10 m depth) writes a
    database that passes the strict check, with the finite-depth A_inf from Ogilvie's
    relation (Capytaine has no infinite-frequency solve in finite depth); an existing
    --out without --overwrite, a bad --omega and a bad --depth are one-line errors."""
    cfg = yaml.safe_load(REF_YAML.read_text())
    cfg['bridge']['pontoons'] = 2
    (tmp_path / 'two.yaml').write_text(yaml.safe_dump(cfg))
    out = tmp_path / 'db.npz'
    code, _, err = _cli('hydro', 'two.yaml', '--out', str(out), '--omega', '0.5:1.0:0.5',
                        '--depth', '10', '--panel-size', '3.35', cwd=tmp_path, capsys=capsys,
                        monkeypatch=monkeypatch)
    assert code == 0, err
    with np.load(out) as z:
        d = {k: z[k] for k in z.files}
    check_database(d)
    assert float(d['depth_m']) == 10.0 and 'ogilvie' in str(d['repair'])
    assert int(d['n_pontoons']) == 2 and d['added_mass'].shape == (2, 4, 4)
    for args, word in ((['--omega', '0.5:1.0:0.5'], 'exists'),
                       (['--omega', '2:1:0.5', '--overwrite'], '--omega'),
                       (['--depth', '-3', '--overwrite'], '--depth')):
        code, _, err = _cli('hydro', 'two.yaml', '--out', str(out), *args, cwd=tmp_path,
                            capsys=capsys, monkeypatch=monkeypatch)
        assert code == 2 and word in err and len(err.strip().splitlines()) == 1, err


def test_shipped_database_is_valid_and_regenerates_at_coarse_resolution():
    """msg_config/hydro/reference_deep.npz is the reference bridge's database, and the BEM
    regenerates it: the same 15-pontoon hull on a 4x coarser mesh (panel 1.675 m, 4 per
    pontoon along x) at 0.5 and 1.0 rad/s gives A and B within the coarse mesh's
    measured error of the shipped matrices (relative Frobenius norm over all 30 x 30,
    and the middle pontoon's heave added mass, neighbour coupling and heave damping).

    It also passes the strict check, matches reference_50t_coefficients.yaml's config hash, and holds
    the issue's premise: the heave added mass of a 0.098 m-draft pontoon is many times
    its 5440 kg, with a neighbour coupling of a fifth of it or more.
    """
    with np.load(SHIPPED) as z:
        d = {k: z[k] for k in z.files}
    check_database(d)
    model = BridgeModel.from_yaml(REF_YAML)
    assert str(d['config_hash']) == config_hash(model) and int(d['n_pontoons']) == 15
    assert float(d['depth_m']) == math.inf and str(d['capytaine_version']) == '3.0.0'
    k = np.searchsorted(d['omega'], [0.5, 1.0])
    assert np.allclose(d['omega'][k], [0.5, 1.0])
    a_s, b_s = d['added_mass'][k], d['radiation_damping'][k]
    h = 14                                                       # heave_7
    assert np.all(a_s[:, h, h] > 15 * 5440.0) and np.all(a_s[:, h, h + 2] > 0.2 * a_s[:, h, h])
    fields, _ = database_fields(model, omega=np.array([0.5, 1.0]), panel_size_m=1.675)
    a_c, b_c = fields['added_mass'], fields['radiation_damping']
    for ws, wc, tol in ((a_s, a_c, REGEN_TOL_A), (b_s, b_c, REGEN_TOL_B)):
        err = np.linalg.norm(wc - ws, axis=(1, 2)) / np.linalg.norm(ws, axis=(1, 2))
        assert np.all(err < tol), err
    np.testing.assert_allclose(a_c[:, h, h], a_s[:, h, h], rtol=REGEN_TOL_A)
    np.testing.assert_allclose(a_c[:, h, h + 2], a_s[:, h, h + 2], rtol=REGEN_TOL_A)
    np.testing.assert_allclose(b_c[:, h, h], b_s[:, h, h], rtol=REGEN_TOL_B)


def test_ogilvie_a_inf_of_the_shipped_database_matches_capytaine_infinite_frequency():
    """The repair used in finite depth, applied where it is not needed, agrees with the
    direct solve: Ogilvie's A_inf from the shipped A(w), B(w) (0.1..6 rad/s) against
    Capytaine's omega = inf solve stored as added_mass_inf, within OGILVIE_TOL (relative
    Frobenius norm; measured, the residual is B's tail above 6 rad/s)."""
    with np.load(SHIPPED) as z:
        omega, a, b, a_inf = (z[k] for k in ('omega', 'added_mass', 'radiation_damping',
                                             'added_mass_inf'))
    est, _ = checks.ogilvie_added_mass_inf(omega, a, b)
    err = np.linalg.norm(est - a_inf) / np.linalg.norm(a_inf)
    assert err < OGILVIE_TOL, err
