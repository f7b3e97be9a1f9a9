"""Frequency-domain hydrodynamics of the bridge hull by Capytaine (BEM).

One concern per module: :mod:`.hull` (the wetted-hull mesh and its piecewise-rigid
generalised modes), :mod:`.solve` (the radiation problems, one frequency at a time),
:mod:`.checks` (symmetry and definiteness, and the repair of ``A_inf``),
:mod:`.database` (the ``.npz`` file of the contract: write and strict check),
:mod:`.hemisphere` (the published check against Hulme 1982) and
:mod:`.convergence` (the mesh-convergence study). Only this subpackage imports
capytaine; ``core`` reads the database with plain numpy.
"""
