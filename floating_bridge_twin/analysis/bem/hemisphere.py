"""The published check of the BEM path: a floating hemisphere in heave (Hulme 1982).

Hulme, A. (1982), "The wave forces acting on a floating hemisphere undergoing forced
periodic oscillations", J. Fluid Mech. 121, 443-463, Table 1 (heave): the added mass
and damping of a hemisphere of radius R floating with its equator in the free surface,
in deep water, as ``mu = A / (rho (2/3) pi R^3)`` and
``lambda = B / (rho (2/3) pi R^3 omega)`` against ``K R = omega^2 R / g``. The values
below are Hulme's, as transcribed (four digits) in the test suite of the open-source
MarineHydro.jl BEM package (test/runtests.jl); this module only solves the same problem
with Capytaine on a panel mesh of the wetted half-sphere.
"""

from __future__ import annotations

import numpy as np

__all__ = ['HULME_HEAVE', 'hemisphere_heave']

#: Hulme (1982) Table 1, heave: K R (1), mu (1), lambda (1).
HULME_HEAVE = np.array([
    # K R,  mu,     lambda
    [0.05, 0.8764, 0.1036], [0.1, 0.8627, 0.1816], [0.2, 0.7938, 0.2793],
    [0.3, 0.7157, 0.3254], [0.4, 0.6452, 0.3410], [0.5, 0.5861, 0.3391],
    [0.6, 0.5381, 0.3271], [0.7, 0.4999, 0.3098], [0.8, 0.4698, 0.2899],
    [0.9, 0.4464, 0.2691], [1.0, 0.4284, 0.2484], [1.2, 0.4047, 0.2096],
    [1.4, 0.3924, 0.1756], [1.6, 0.3871, 0.1469], [1.8, 0.3864, 0.1229],
    [2.0, 0.3884, 0.1031], [2.5, 0.3988, 0.0674], [3.0, 0.4111, 0.0452],
    [4.0, 0.4322, 0.0219], [5.0, 0.4471, 0.0116], [6.0, 0.4574, 0.0066],
    [7.0, 0.4647, 0.0040], [8.0, 0.4700, 0.0026], [9.0, 0.4740, 0.0017],
    [10.0, 0.4771, 0.0012],
])


def hemisphere_heave(kr: np.ndarray, *, radius_m: float = 1.0, resolution: tuple[int, int] = (12, 24),
                     rho: float = 1000.0, g: float = 9.81) -> tuple[np.ndarray, np.ndarray, int]:
    """Capytaine's heave ``mu`` and ``lambda`` (Hulme's scaling) at ``K R`` values (M,).

    ``resolution`` is ``mesh_sphere``'s (n_theta, n_phi) on the whole sphere; the
    immersed half is kept. Returns ``(mu (M,), lambda (M,), n_panels)``.
    """
    import capytaine as cpt
    mesh = cpt.mesh_sphere(radius=radius_m, center=(0.0, 0.0, 0.0), resolution=resolution)
    mesh = mesh.immersed_part()
    body = cpt.FloatingBody(mesh=mesh, dofs=cpt.rigid_body_dofs(only=['Heave']), name='hemisphere')
    solver = cpt.BEMSolver()
    vol = 2.0 / 3.0 * np.pi * radius_m ** 3
    mu, lam = [], []
    for x in np.atleast_1d(kr):
        omega = float(np.sqrt(x * g / radius_m))
        res = solver.solve(cpt.RadiationProblem(body=body, radiating_dof='Heave', omega=omega,
                                                rho=rho, g=g), keep_details=False)
        mu.append(res.added_mass['Heave'] / (rho * vol))
        lam.append(res.radiation_damping['Heave'] / (rho * vol * omega))
    return np.array(mu), np.array(lam), int(mesh.nb_faces)
