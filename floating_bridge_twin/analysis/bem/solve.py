"""The radiation problems of the bridge hull, one frequency at a time (Capytaine).

For every frequency the 2N generalised modes radiate on the same mesh: Capytaine builds
the influence matrices and their LU factors once per frequency and reuses them for
the 2N right-hand sides (its engine caches the last matrices), so the cost is one
factorisation per frequency. ``omega = inf`` (deep water only, a Capytaine feature
since 2.0) gives the infinite-frequency added mass directly.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from floating_bridge_twin.core.errors import ConfigError
from floating_bridge_twin.analysis.bem.hull import HullSpec, build_body, dof_names

__all__ = ['RawHydro', 'make_solver', 'solve_frequency', 'solve_hull']

#: ``progress(i, n, omega_rad_s, seconds)`` after frequency i (0-based) of n.
Progress = Callable[[int, int, float, float], None]


@dataclass(frozen=True)
class RawHydro:
    """Capytaine's raw output on the hull, before any symmetrisation or repair.

    ``added_mass``, ``radiation_damping`` (K, 2N, 2N) SI, rows the influenced mode,
    columns the radiating mode; ``added_mass_inf`` (2N, 2N) or None (finite depth);
    ``seconds`` (K,) wall time per frequency; ``n_panels`` of the whole hull.
    """

    omega: np.ndarray
    added_mass: np.ndarray
    radiation_damping: np.ndarray
    added_mass_inf: np.ndarray | None
    seconds: np.ndarray
    n_panels: int
    capytaine_version: str


def make_solver():
    """Capytaine's solver: indirect method, Delhommeau Green function (its defaults), with
    Nemoh's Fortran Prony decomposition for finite depth (Capytaine 3.0's default Python
    one fails for k h <= 0.1, i.e. below 0.1 rad/s at 10 m; deep water is unaffected)."""
    import capytaine as cpt
    return cpt.BEMSolver(green_function=cpt.Delhommeau(
        finite_depth_prony_decomposition_method='fortran'))


def solve_frequency(body, solver, omega: float, *, rho: float, g: float, depth_m: float,
                    names: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """A (n, n) and B (n, n) at one frequency (rad/s; ``inf`` allowed in deep water)."""
    import capytaine as cpt
    n = len(names)
    a, b = np.zeros((n, n)), np.zeros((n, n))
    for j, dof in enumerate(names):
        pb = cpt.RadiationProblem(body=body, radiating_dof=dof, omega=omega, rho=rho, g=g,
                                  water_depth=depth_m)
        res = solver.solve(pb, keep_details=False, _check_wavelength=False)
        for i, other in enumerate(names):
            a[i, j] = res.added_mass[other]
            b[i, j] = 0.0 if math.isinf(omega) else res.radiation_damping[other]
    return a, b


def solve_hull(spec: HullSpec, omega: np.ndarray, *, depth_m: float = math.inf,
               rho: float = 1025.0, g: float = 9.81, infinite_frequency: bool = True,
               progress: Progress | None = None) -> RawHydro:
    """Solve the 2N radiation problems of the hull at every ``omega`` (K,) rad/s.

    ``depth_m`` is the water depth (m, ``inf`` for deep water). With
    ``infinite_frequency`` and deep water, ``A_inf`` is Capytaine's ``omega = inf``
    solve; in finite depth Capytaine has none and ``added_mass_inf`` is None.
    """
    import capytaine as cpt
    omega = np.asarray(omega, dtype=float)
    if omega.ndim != 1 or omega.size < 2 or not np.all(np.isfinite(omega)) \
            or np.any(omega <= 0) or np.any(np.diff(omega) <= 0):
        raise ConfigError(f'omega = {omega!r} rad/s: expected >= 2 finite, positive, '
                          'increasing frequencies')
    if not (depth_m > 0):
        raise ConfigError(f'depth = {depth_m!r} m: expected > 0 or inf')
    body = build_body(spec, lid=False)
    names = dof_names(spec.n_pontoons)
    solver = make_solver()
    n = len(names)
    a = np.zeros((omega.size, n, n))
    b = np.zeros_like(a)
    secs = np.zeros(omega.size)
    for k, w in enumerate(omega):
        t0 = time.perf_counter()
        a[k], b[k] = solve_frequency(body, solver, float(w), rho=rho, g=g, depth_m=depth_m,
                                     names=names)
        secs[k] = time.perf_counter() - t0
        if progress is not None:
            progress(k, omega.size, float(w), secs[k])
    a_inf = None
    if infinite_frequency and math.isinf(depth_m):
        a_inf, _ = solve_frequency(body, solver, math.inf, rho=rho, g=g, depth_m=depth_m,
                                   names=names)
    return RawHydro(omega=omega, added_mass=a, radiation_damping=b, added_mass_inf=a_inf,
                    seconds=secs, n_panels=int(body.mesh.nb_faces),
                    capytaine_version=cpt.__version__)
