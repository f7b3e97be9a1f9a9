"""The hydrodynamic database file (``.npz``): assemble, write, and check strictly.

The keys, shapes, units and DOF order are the contract of the ``hydro`` command (read
by :mod:`floating_bridge_twin.core.hydro_db`): ``omega`` (K,) rad/s, ``added_mass`` and
``radiation_damping`` (K, 2N, 2N), ``added_mass_inf`` (2N, 2N), SI, DOFs
``[heave_0, pitch_0, heave_1, pitch_1, ...]``, plus the water, the geometry, the mesh
and the provenance (see :data:`KEYS`).

:func:`assemble` turns Capytaine's raw output into the contract's matrices:

1. A(w) and B(w) are symmetrised, ``(M + M^T) / 2`` (the indirect panel method's
   asymmetry is a discretisation error of about 1 %; its size is reported);
2. B(w): negative eigenvalues (below round-off) are clipped to zero, recorded as
   ``b-eigen-clip`` in ``repair``;
3. A_inf: Capytaine's ``omega = inf`` solve in deep water; in finite depth (none in
   Capytaine) Ogilvie's relation from A(w), B(w) (:mod:`.checks`), recorded as
   ``ogilvie``; if the result is not positive definite, the nearest positive definite
   matrix (eigenvalue clipping), recorded as ``eigen-clip``.

``repair`` is the ``+``-joined list of the steps 2-3 applied, or ``none``.

``config_hash`` is the sha256 (hex) of ``json.dumps(obj, sort_keys=True,
separators=(',', ':'))`` with ``obj = {'bridge': {'pontoons': int, 'pontoon_length':
float, 'pontoon_width': float, 'pontoon_mass': float}, 'water': {'density': float}}``
(:func:`config_hash`), the configuration keys that fix the wetted hull.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from floating_bridge_twin.core.errors import ConfigError
from floating_bridge_twin.analysis.bem.checks import (
    matrix_report, nearest_positive_definite, ogilvie_added_mass_inf, symmetrised)

__all__ = ['KEYS', 'HASHED_KEYS', 'Assembled', 'config_hash', 'assemble', 'write_database', 'check_database',
           'SYMMETRY_RTOL', 'PSD_RTOL']

#: Every key of the file and its kind: 'f' float64 array/scalar, 'i' integer, 's' string.
KEYS = {
    'omega': 'f', 'added_mass': 'f', 'radiation_damping': 'f', 'added_mass_inf': 'f',
    'depth_m': 'f', 'rho_kg_m3': 'f', 'g_m_s2': 'f', 'n_pontoons': 'i',
    'pontoon_length_m': 'f', 'pontoon_width_m': 'f', 'draft_m': 'f', 'x_centres_m': 'f',
    'panel_size_m': 'f', 'n_panels': 'i', 'config_hash': 's', 'capytaine_version': 's',
    'repair': 's',
}
#: Accepted relative asymmetry ``max|M - M^T| / max|M|`` of the stored matrices (1).
SYMMETRY_RTOL = 1e-12
#: Accepted least eigenvalue of B relative to its largest (1), round-off of eigvalsh.
PSD_RTOL = 1e-10
#: Least eigenvalue of A_inf kept by the eigen-clip repair, relative to the largest (1).
PD_FLOOR_REL = 1e-6


#: The configuration keys (in their YAML sections) that fix the wetted hull.
HASHED_KEYS = ('pontoons', 'pontoon_length', 'pontoon_width', 'pontoon_mass', 'density')


def config_hash(model) -> str:
    """sha256 of the canonical JSON of the hull-fixing keys of a ``BridgeModel``.

    The object hashed is the model's YAML form (``to_dict``) restricted to
    :data:`HASHED_KEYS`, sections without any dropped: ``{'bridge': {'pontoon_length',
    'pontoon_mass', 'pontoon_width', 'pontoons'}, 'water': {'density'}}``, the count an
    int and the rest floats, dumped with ``sort_keys=True, separators=(',', ':')``.
    """
    obj = {}
    for section, values in model.to_dict().items():
        picked = {k: (int(v) if k == 'pontoons' else float(v))
                  for k, v in values.items() if k in HASHED_KEYS}
        if picked:
            obj[section] = picked
    return hashlib.sha256(json.dumps(obj, sort_keys=True, separators=(',', ':')).encode()).hexdigest()


@dataclass(frozen=True)
class Assembled:
    """The contract's matrices and what was done to get them (see the module docstring).

    ``raw`` holds the :class:`~.checks.MatrixReport` dicts of Capytaine's output
    (``A``, ``B``, ``A_inf`` when solved) and ``ogilvie_spread`` (1) when used.
    """

    added_mass: np.ndarray
    radiation_damping: np.ndarray
    added_mass_inf: np.ndarray
    repair: str
    raw: dict


def assemble(omega, added_mass, radiation_damping, added_mass_inf=None) -> Assembled:
    """Symmetrise and repair raw BEM matrices: (K,) rad/s, (K, n, n), (K, n, n), (n, n)|None."""
    steps = []
    raw = {'A': matrix_report(added_mass).as_dict(), 'B': matrix_report(radiation_damping).as_dict()}
    a = symmetrised(added_mass)
    b = symmetrised(radiation_damping)
    b_out = np.empty_like(b)
    clipped = False
    for k, bk in enumerate(b):
        w, v = np.linalg.eigh(bk)
        if w[0] < -PSD_RTOL * max(abs(w[-1]), 1e-300):
            clipped = True
            b_out[k] = symmetrised((v * np.maximum(w, 0.0)) @ v.T)
        else:
            b_out[k] = bk
    if clipped:
        steps.append('b-eigen-clip')
    if added_mass_inf is not None:
        raw['A_inf'] = matrix_report(added_mass_inf).as_dict()
        a_inf = symmetrised(added_mass_inf)
    else:
        a_inf, spread = ogilvie_added_mass_inf(omega, a, b_out)
        raw['ogilvie_spread'] = spread
        steps.append('ogilvie')
    a_inf, changed = nearest_positive_definite(a_inf, floor_rel=PD_FLOOR_REL)
    if changed:
        steps.append('eigen-clip')
    return Assembled(a, b_out, a_inf, '+'.join(steps) if steps else 'none', raw)


def write_database(path: str | Path, **fields) -> dict:
    """Check ``fields`` (every key of :data:`KEYS`) with :func:`check_database`, write them.

    Returns the dict written. The file is written to ``path`` through a temporary
    sibling and renamed, so a crash never leaves half a database.
    """
    data = _normalised(fields)
    check_database(data)
    path = Path(path)
    tmp = path.with_name(path.name + '.partial.npz')
    np.savez_compressed(tmp, **data)
    tmp.replace(path)
    return data


def _normalised(fields: dict) -> dict:
    out = {}
    for key, value in fields.items():
        kind = KEYS.get(key)
        if kind == 'f':
            out[key] = np.asarray(value, dtype=np.float64)
        elif kind == 'i':
            out[key] = np.asarray(int(value), dtype=np.int64)
        elif kind == 's':
            out[key] = np.asarray(str(value))
        else:
            out[key] = value
    return out


def _fail(msg: str):
    raise ConfigError(f'hydro database: {msg}')


def check_database(d) -> None:
    """Strict check of a database mapping (a dict or an ``np.load`` result).

    Exactly the keys of :data:`KEYS`, each of its kind and shape; omega finite, > 0,
    increasing; every matrix finite and symmetric to :data:`SYMMETRY_RTOL`; B positive
    semi-definite and A_inf positive definite; geometry positive and the centres at
    ``(k + 1/2) l``; depth > 0 or inf. Raises :class:`ConfigError` naming the key.
    """
    keys = set(d.keys())
    if keys != set(KEYS):
        _fail(f'keys missing {sorted(set(KEYS) - keys)}, unexpected {sorted(keys - set(KEYS))}')
    for key, kind in KEYS.items():
        v = np.asarray(d[key])
        if kind == 'f' and v.dtype != np.float64:
            _fail(f'{key} has dtype {v.dtype}, expected float64')
        if kind == 'i' and (v.shape != () or v.dtype.kind not in 'iu'):
            _fail(f'{key} = {v!r}: expected an integer scalar')
        if kind == 's' and (v.shape != () or v.dtype.kind != 'U' or not str(v)):
            _fail(f'{key} = {v!r}: expected a non-empty string')
    omega = np.asarray(d['omega'])
    if omega.ndim != 1 or omega.size < 2 or not np.all(np.isfinite(omega)) \
            or omega[0] <= 0 or np.any(np.diff(omega) <= 0):
        _fail(f'omega (shape {omega.shape}) must be (K,) with K >= 2, finite, > 0 rad/s, increasing')
    n = int(d['n_pontoons'])
    if n < 1:
        _fail(f'n_pontoons = {n}: expected >= 1')
    K, m = omega.size, 2 * n
    for key, shape in (('added_mass', (K, m, m)), ('radiation_damping', (K, m, m)),
                       ('added_mass_inf', (m, m))):
        a = np.asarray(d[key])
        if a.shape != shape:
            _fail(f'{key} has shape {a.shape}, expected {shape}')
        if not np.all(np.isfinite(a)):
            _fail(f'{key} has non-finite entries')
        rep = matrix_report(a)
        if rep.asymmetry > SYMMETRY_RTOL:
            _fail(f'{key} is not symmetric (max|M - M^T|/max|M| = {rep.asymmetry:.3g})')
    rep_b = matrix_report(d['radiation_damping'])
    if rep_b.min_eig_rel < -PSD_RTOL:
        _fail(f'radiation_damping is not positive semi-definite (least eigenvalue / largest '
              f'= {rep_b.min_eig_rel:.3g})')
    if np.linalg.eigvalsh(np.asarray(d['added_mass_inf']))[0] <= 0:
        _fail('added_mass_inf is not positive definite')
    for key in ('rho_kg_m3', 'g_m_s2', 'pontoon_length_m', 'pontoon_width_m', 'draft_m',
                'panel_size_m'):
        v = float(d[key])
        if np.shape(d[key]) != () or not (math.isfinite(v) and v > 0):
            _fail(f'{key} = {v!r}: expected a finite scalar > 0 (SI)')
    depth = float(d['depth_m'])
    if np.shape(d['depth_m']) != () or not (depth > 0):
        _fail(f'depth_m = {depth!r} m: expected > 0 or inf')
    x = np.asarray(d['x_centres_m'])
    want = (np.arange(n) + 0.5) * float(d['pontoon_length_m'])
    if x.shape != (n,) or not np.allclose(x, want, rtol=0, atol=1e-9):
        _fail(f'x_centres_m = {x!r} m: expected (k + 1/2) l for k = 0..{n - 1}')
    if int(d['n_panels']) < 1:
        _fail(f"n_panels = {int(d['n_panels'])}: expected >= 1")
    h = str(d['config_hash'])
    if len(h) != 64 or any(c not in '0123456789abcdef' for c in h):
        _fail(f'config_hash = {h!r}: expected 64 hex digits (sha256)')
