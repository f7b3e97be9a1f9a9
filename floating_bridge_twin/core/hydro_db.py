"""Loading and validation of a hydrodynamic database (``.npz``, docs/physics.md section 10).

The twin never runs BEM: ``hydro.model: bem`` loads a database written by
``floating-bridge-twin hydro CONFIG --out DB.npz`` (Capytaine). The contract (keys,
shapes, units, DOF order ``[heave_0, pitch_0, heave_1, pitch_1, ...]``) is the one of
the ``hydro`` command; :func:`load_database` checks every key it uses (presence, shape,
finiteness, symmetry, positive (semi-)definiteness) and that the database describes the
configured bridge (pontoon length, width and draft within :data:`GEOMETRY_RTOL`, water
density, pontoon count), so a database made for another bridge is refused with a
:class:`ConfigError` naming the key, both values and the unit.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from floating_bridge_twin.core.errors import ConfigError

__all__ = ['HydroDatabase', 'load_database', 'check_matches', 'GEOMETRY_RTOL', 'SYMMETRY_RTOL']

#: Relative tolerance on pontoon length, width, draft and water density against the config.
GEOMETRY_RTOL = 1e-3
#: Relative asymmetry ``max|A - A^T| / max|A|`` accepted (BEM round-off); larger is an error.
SYMMETRY_RTOL = 1e-6
#: Most negative eigenvalue of B(omega), relative to its largest, accepted as round-off.
PSD_RTOL = 1e-8
#: Largest database file accepted (bytes).
MAX_DB_BYTES = 256 << 20


@dataclass(frozen=True)
class HydroDatabase:
    """A validated database (SI). omega (K,) rad/s; added_mass, radiation_damping
    (K, 2N, 2N) kg / kg m / kg m^2 and N s/m / N s / N m s; added_mass_inf (2N, 2N);
    geometry of the pontoons (m), water depth (m, inf for deep water), density kg/m^3."""

    path: str
    omega: np.ndarray
    added_mass: np.ndarray
    radiation_damping: np.ndarray
    added_mass_inf: np.ndarray
    n_pontoons: int
    pontoon_length_m: float
    pontoon_width_m: float
    draft_m: float
    depth_m: float
    rho_kg_m3: float
    repair: str = 'none'

    @property
    def n_dof(self) -> int:
        return 2 * self.n_pontoons


def _get(data, key: str, path: str):
    if key not in data:
        raise ConfigError(f'hydro.database {path}: key {key!r} missing (keys present: '
                          f'{sorted(data)})')
    return data[key]


def _scalar(data, key, path, unit, *, positive=True, allow_inf=False) -> float:
    raw = _get(data, key, path)
    try:
        v = float(np.asarray(raw).reshape(()))
    except (TypeError, ValueError) as err:
        raise ConfigError(f'hydro.database {path}: {key} must be a scalar ({unit}), got shape '
                          f'{np.shape(raw)}') from err
    if not (np.isfinite(v) or (allow_inf and v == np.inf)) or (positive and v <= 0.0):
        raise ConfigError(f'hydro.database {path}: {key} must be {"> 0 and " if positive else ""}'
                          f'finite ({unit}), got {v!r} {unit}')
    return v


def _symmetric(key, a, path, unit):
    scale = float(np.max(np.abs(a))) or 1.0
    asym = float(np.max(np.abs(a - np.swapaxes(a, -1, -2)))) / scale
    if asym > SYMMETRY_RTOL:
        raise ConfigError(f'hydro.database {path}: {key} is not symmetric: max |A - A^T| / max |A|'
                          f' = {asym:.3g} > {SYMMETRY_RTOL:g} ({unit})')
    return 0.5 * (a + np.swapaxes(a, -1, -2))


def load_database(path: str | Path) -> HydroDatabase:
    """Read and validate a database npz; every failure is a one-line :class:`ConfigError`."""
    p = Path(path)
    try:
        size = p.stat().st_size
    except OSError as err:
        raise ConfigError(f'hydro.database: cannot read {p} ({err.strerror}); make it with '
                          f'`floating-bridge-twin hydro CONFIG --out {p.name}`') from err
    if size > MAX_DB_BYTES:
        raise ConfigError(f'hydro.database {p}: {size} bytes, larger than the {MAX_DB_BYTES}-byte '
                          f'limit')
    try:
        with np.load(p, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as err:
        raise ConfigError(f'hydro.database {p}: not a readable .npz ({err})') from err
    path_s = str(p)
    omega = np.asarray(_get(data, 'omega', path_s), dtype=float)
    if omega.ndim != 1 or omega.size < 2:
        raise ConfigError(f'hydro.database {p}: omega must have shape (K,) with K >= 2 (rad/s), '
                          f'got shape {omega.shape}')
    if not (np.all(np.isfinite(omega)) and omega[0] > 0.0 and np.all(np.diff(omega) > 0.0)):
        raise ConfigError(f'hydro.database {p}: omega must be finite, > 0 and increasing (rad/s), '
                          f'got {omega[:3]}...')
    n_raw = _get(data, 'n_pontoons', path_s)
    n = int(np.asarray(n_raw).reshape(()))
    if n < 1 or n != float(np.asarray(n_raw).reshape(())):
        raise ConfigError(f'hydro.database {p}: n_pontoons must be a positive integer, got {n_raw!r}')
    K, m = omega.size, 2 * n
    arrays = {}
    for key, shape, unit in (('added_mass', (K, m, m), 'kg, kg m, kg m^2'),
                             ('radiation_damping', (K, m, m), 'N s/m, N s, N m s'),
                             ('added_mass_inf', (m, m), 'kg, kg m, kg m^2')):
        a = np.asarray(_get(data, key, path_s), dtype=float)
        if a.shape != shape:
            raise ConfigError(f'hydro.database {p}: {key} must have shape {shape} (K frequencies, '
                              f'2N = {m} DOFs), got {a.shape}')
        if not np.all(np.isfinite(a)):
            raise ConfigError(f'hydro.database {p}: {key} has non-finite entries ({unit})')
        arrays[key] = _symmetric(key, a, p, unit)
    B = arrays['radiation_damping']
    lo = np.linalg.eigvalsh(B)
    worst = float(np.min(lo[:, 0] / np.maximum(lo[:, -1], 1e-300)))
    if worst < -PSD_RTOL:
        k = int(np.argmin(lo[:, 0] / np.maximum(lo[:, -1], 1e-300)))
        raise ConfigError(f'hydro.database {p}: radiation_damping is not positive semi-definite at '
                          f'omega = {omega[k]:.4g} rad/s (least eigenvalue {lo[k, 0]:.3g} N s/m, '
                          f'largest {lo[k, -1]:.3g})')
    ainf = np.linalg.eigvalsh(arrays['added_mass_inf'])
    if ainf[0] <= 0.0:
        raise ConfigError(f'hydro.database {p}: added_mass_inf is not positive definite (least '
                          f'eigenvalue {ainf[0]:.3g} kg)')
    repair = str(np.asarray(data.get('repair', 'none')).reshape(()))
    return HydroDatabase(
        path_s, omega, arrays['added_mass'], B, arrays['added_mass_inf'], n,
        _scalar(data, 'pontoon_length_m', path_s, 'm'), _scalar(data, 'pontoon_width_m', path_s, 'm'),
        _scalar(data, 'draft_m', path_s, 'm'),
        _scalar(data, 'depth_m', path_s, 'm', allow_inf=True),
        _scalar(data, 'rho_kg_m3', path_s, 'kg/m^3'), repair)


def check_matches(db: HydroDatabase, model) -> None:
    """Refuse a database made for another bridge: pontoon length, width, draft and water
    density within :data:`GEOMETRY_RTOL`; the pontoon count equal to the model's, or smaller
    (then the kernels are extended along the chain, docs/physics.md section 10)."""
    for key, have, want, unit in (
            ('pontoon_length_m', db.pontoon_length_m, model.pontoon_length, 'm'),
            ('pontoon_width_m', db.pontoon_width_m, model.pontoon_width, 'm'),
            ('draft_m', db.draft_m, model.draft, 'm'),
            ('rho_kg_m3', db.rho_kg_m3, model.water_density, 'kg/m^3')):
        if abs(have - want) > GEOMETRY_RTOL * abs(want):
            raise ConfigError(f'hydro.database {db.path}: {key} = {have:.6g} {unit} does not match '
                              f'the configured bridge ({want:.6g} {unit}, tolerance '
                              f'{GEOMETRY_RTOL:g} relative)')
    if db.n_pontoons > model.pontoons:
        raise ConfigError(f'hydro.database {db.path}: n_pontoons = {db.n_pontoons} but the bridge '
                          f'has bridge.pontoons = {model.pontoons}; a database extends to longer '
                          f'bridges, not shorter ones')
    if db.n_pontoons < model.pontoons and db.n_pontoons < 3:
        raise ConfigError(f'hydro.database {db.path}: n_pontoons = {db.n_pontoons} is too short to '
                          f'extend to bridge.pontoons = {model.pontoons} (need >= 3 for an interior '
                          f'pontoon)')
