"""Frequency-domain hydrodynamics of the bridge hull by Capytaine (BEM), one concern per
module: :mod:`.hull` (the wetted-hull mesh and its piecewise-rigid generalised modes),
:mod:`.solve` (the radiation problems, one frequency at a time), :mod:`.checks`
(symmetry, definiteness, the repairs of ``A_inf`` and B), :mod:`.database` (the
``.npz`` of the contract: assemble, write, strict check), :mod:`.generate` (config to
database fields) and :mod:`.hemisphere` (the published check against Hulme 1982). It
imports core and capytaine (only this subpackage does; ``core.hydro_db`` reads the
database with plain numpy) and, like all of analysis, no ROS, MCAP, rerun or matplotlib.
"""
