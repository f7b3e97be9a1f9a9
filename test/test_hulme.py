"""The BEM path against published values: Capytaine on a floating hemisphere vs Hulme (1982).

Reference: Hulme, A. (1982), J. Fluid Mech. 121, 443-463, Table 1 (heave added mass
mu = A / (rho 2/3 pi R^3) and damping lambda = B / (rho 2/3 pi R^3 omega) against
K R = omega^2 R / g), four digits as transcribed in MarineHydro.jl's test suite; the
table is floating_bridge_twin.analysis.bem.hemisphere.HULME_HEAVE.
"""

import numpy as np

from floating_bridge_twin.analysis.bem.hemisphere import HULME_HEAVE, hemisphere_heave

#: K R of the check: long, intermediate and short waves of the table below the
#: hemisphere's first irregular frequency (K R ~ 2.5, where a lid would be needed).
KR_ROWS = [1, 4, 10]


def test_hemisphere_heave_matches_hulme():
    """144 panels (12 x 24 on the sphere): mu within 4 % and lambda within 2 % of Hulme.

    The coarse mesh is what fits a test (about a second). Its measured errors are
    mu +2.6, +2.8, +3.7 % and lambda +1.6, +1.0, +0.5 % at K R = 0.1, 0.4, 1.0; they
    fall with refinement (scripts/hulme_check.py: 900 panels give mu within 1.93 % and
    lambda within 1.2 % up to K R = 1, 1600 panels mu within 1.64 % and lambda within
    1.08 % up to K R = 1.4), so the tolerance is the coarse mesh's discretisation error,
    and a wrong scaling, sign or frequency (a factor omega, a 2 pi) fails by far more.
    """
    ref = HULME_HEAVE[KR_ROWS]
    mu, lam, n = hemisphere_heave(ref[:, 0], resolution=(12, 24))
    assert n == 144
    np.testing.assert_allclose(mu, ref[:, 1], rtol=0.04)
    np.testing.assert_allclose(lam, ref[:, 2], rtol=0.02)
