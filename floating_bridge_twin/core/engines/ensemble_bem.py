"""Ensembles under ``hydro.model: bem``: M bridges stepped in one compiled call of
:func:`fast_bem_ensemble.bem_ensemble_kernel` (docs/physics.md sections 10-11).

The coefficient-water ensemble (:mod:`ensemble`) has no radiation memory; here each member
carries its own radiation state z (2N, r) complex beside its
:class:`~floating_bridge_twin.core.ensemble.EnsembleState` row (:func:`radiation_states`),
and the water the database fixes (A_inf, the realisation, the memory force's weights) is
shared. Each member's step equals :func:`fast.step` on a State of the model built with
that member's parameters, bit for bit (test/test_ensemble_bem.py).

Per-member parameters (:func:`bem_member_params`), as far as they keep their meaning under
a database:

- ``hinge_play_m`` (rad, in [0, pi/4]; nan: no stops): as :func:`ensemble.member_params`;
- ``damping_scale`` (factor in [0, 1e3]): both damping ratios, which under bem are the
  viscous damping added to the radiation damping (on the structural inertia);
- ``added_mass_scale`` is refused: under bem the added mass is the database's A_inf and
  memory, not a coefficient (the coefficients are not used);
- ``pontoon_mass_scale`` is refused unless 1: the database was computed at one draft,
  m / (rho B l), and the model refuses one whose draft differs by more than
  :data:`hydro_db.GEOMETRY_RTOL`.

Cost: one bem step per member (its dense mass matrix depends on its configuration),
about 10 times a coefficient member's step at N = 15 (benchmarks/README.md).
"""

from __future__ import annotations

import math

import numpy as np

from floating_bridge_twin.core.engines import fast
from floating_bridge_twin.core.engines import fast_layout as fl
from floating_bridge_twin.core.engines.ensemble import _per_member, check_step, STATUS_MESSAGES
from floating_bridge_twin.core.engines.fast_bem import band_weights, warm_up_case
from floating_bridge_twin.core.engines.fast_bem_ensemble import bem_ensemble_kernel
from floating_bridge_twin.core.ensemble import EnsembleState
from floating_bridge_twin.core.errors import InputError

__all__ = ['bem_member_models', 'bem_member_params', 'radiation_states', 'step_bem_ensemble',
           'STATUS_MESSAGES', 'warm_up']


def _check_bem(model, what: str) -> None:
    if model.hydro_model != 'bem':
        raise InputError(f'{what}: hydro.model {model.hydro_model!r} is not bem (the '
                         f'coefficient model takes ensemble.step_ensemble)')
    if model.engine != 'fast':
        raise InputError(f'{what}: solver.engine {model.engine!r} is not supported (ensembles '
                         f'run the fast engine\'s kernel; use engine: fast)')


def bem_member_models(model, M: int, *, hinge_play_m=None, damping_scale=None,
                      added_mass_scale=None, pontoon_mass_scale=None) -> list:
    """The M member models of :func:`bem_member_params` (equal members share one object)."""
    if isinstance(M, bool) or not isinstance(M, (int, np.integer)) or M < 1:
        raise InputError(f'M (members) must be an integer >= 1, got {M!r}')
    _check_bem(model, 'bem_member_params')
    M = int(M)
    am = _per_member(added_mass_scale, 'added_mass_scale', M, '(factor)', lo=0.0, hi=1e3)
    if am is not None and np.any(am != 1.0):
        raise InputError('added_mass_scale: not defined under hydro.model: bem (the added mass '
                         'is the database\'s A_inf and radiation memory, not a coefficient); '
                         f'got {am[am != 1.0][0]!r} (factor)')
    ms = _per_member(pontoon_mass_scale, 'pontoon_mass_scale', M, '(factor)', lo=1e-3, hi=1e3)
    if ms is not None and np.any(ms != 1.0):
        raise InputError('pontoon_mass_scale: not defined under hydro.model: bem (the database '
                         'was computed at the model\'s draft, m / (rho B l)); got '
                         f'{ms[ms != 1.0][0]!r} (factor)')
    ds = _per_member(damping_scale, 'damping_scale', M, '(factor)', lo=0.0, hi=1e3)
    hp = _per_member(hinge_play_m, 'hinge_play_m', M, 'rad', lo=0.0, hi=math.pi / 4,
                     nan_ok=True)
    out, seen = [], {}
    for i in range(M):
        key = tuple(None if a is None else float(a[i]) for a in (ds, hp))
        hit = seen.get(key)
        if hit is None:
            changes = {}
            if ds is not None:
                changes['heave_damping_ratio'] = model.heave_damping_ratio * key[0]
                changes['pitch_damping_ratio'] = model.pitch_damping_ratio * key[0]
            if hp is not None:
                changes['hinge_play'] = None if math.isnan(key[1]) else key[1]
            hit = seen[key] = model.replace(**changes) if changes else model
        out.append(hit)
    return out


def bem_member_params(model, M: int, **kw) -> np.ndarray:
    """Per-member parameter vectors (M, N_PARAMS), read-only, for :func:`step_bem_ensemble`:
    member i is ``fast.params`` of the model with the keywords' changes (module doc;
    each keyword None, a scalar or (M,))."""
    models = bem_member_models(model, M, **kw)
    par = np.empty((len(models), fl.N_PARAMS))
    for i, m in enumerate(models):
        par[i] = fast.params(m)
    par.setflags(write=False)
    return par


def radiation_states(model, M: int) -> np.ndarray:
    """M zero radiation states (M, 2N, r) complex (the water at rest, as a State starts)."""
    _check_bem(model, 'radiation_states')
    z0 = model.radiation.zero_state()
    return np.zeros((int(M),) + z0.shape, z0.dtype)


#: (id(model), dt) -> (model, the step's shared water): as fast_bem's step cache.
_WATER: dict = {}


def _water(model, dt: float) -> tuple:
    hit = _WATER.get((id(model), dt))
    if hit is None or hit[0] is not model:
        rad = model.radiation
        e, g, _h, D0, _band = rad.discrete(dt)
        W, row = band_weights(rad, dt)
        if len(_WATER) >= 16:
            _WATER.clear()
        hit = _WATER[(id(model), dt)] = (model, model.draft - model.hinge_height, rad.A_inf,
                                         rad.A_inf + D0, D0, W, row, rad.coupling_range, e, g)
    return hit[1:]


def step_bem_ensemble(model, ens: EnsembleState, z: np.ndarray, dt: float | None = None,
                      par: np.ndarray | None = None) -> np.ndarray:
    """Advance every member of ``ens`` and its radiation state z (M, 2N, r) complex in
    place by one step dt (s, default ``model.dt``) in one compiled call; par (M, N_PARAMS)
    from :func:`bem_member_params` (None: the model's for all). Returns the status (M,)
    int8 (0 stepped; else a code of :data:`STATUS_MESSAGES`, that member untouched;
    :func:`ensemble.raise_failed` turns failures into a NumericalError)."""
    _check_bem(model, 'step_bem_ensemble')
    M, dt = check_step(model, ens, dt)
    zeta, A_inf, A_eff, D0, W, row, R, e, g = _water(model, dt)
    shape = (M,) + (2 * model.pontoons, e.size)
    if not (isinstance(z, np.ndarray) and z.shape == shape and z.dtype == np.complex128
            and z.flags.c_contiguous):
        raise InputError(f'z must be a C-contiguous complex array of shape {shape} (the '
                         f'members\' radiation states, radiation_states), got '
                         f'{getattr(z, "shape", None)} {getattr(z, "dtype", type(z).__name__)}')
    if par is None:
        par = np.tile(fast.params(model), (M, 1))
    elif np.shape(par) != (M, fl.N_PARAMS):
        raise InputError(f'par must have shape ({M}, {fl.N_PARAMS}) (bem_member_params), '
                         f'got shape {np.shape(par)}')
    par = np.ascontiguousarray(par, dtype=np.float64)
    p0 = fast.params(model)
    shared = (fl.P_N, fl.P_L, fl.P_ZEQ, fl.P_MASS)
    if np.any(par[:, shared] != p0[list(shared)]):
        raise InputError(f'par: every member must have the model\'s topology and draft '
                         f'({model.pontoons} pontoons of {model.pontoon_length:g} m, '
                         f'{model.pontoon_mass:g} kg: the database\'s), as bem_member_params '
                         f'builds them')
    status = np.empty(M, dtype=np.int8)
    bem_ensemble_kernel(par, zeta, ens.q, ens.dq, ens.stop_side, ens.stop_impulse, z,
                        ens.vehicles, ens.n_vehicles, ens.t, ens.steps, dt, A_inf, A_eff,
                        D0, W, row, R, e, g, status)
    return status


def warm_up() -> None:
    """Compile (or load from numba's cache) the bem ensemble kernel on a tiny model with a
    hand-made two-pole realisation (:func:`fast_bem.warm_up_case`; no database)."""
    m, s, rad, dt, e, g, D0, W, row = warm_up_case()
    R = rad.coupling_range
    ens = EnsembleState.from_states([s, s], m)
    z = np.zeros((2,) + rad.zero_state().shape, complex)
    par = np.tile(fast.params(m), (2, 1))
    bem_ensemble_kernel(par, m.draft - m.hinge_height, ens.q, ens.dq, ens.stop_side,
                        ens.stop_impulse, z, ens.vehicles, ens.n_vehicles, ens.t, ens.steps,
                        dt, rad.A_inf, rad.A_inf + D0, D0, W, row, R, e, g,
                        np.zeros(2, np.int8))
