"""Ensembles: M bridges of one topology stepped in one compiled call (fast engine,
coefficient hydrodynamics).

An estimator, a calibration or a speed advice steps many copies of one bridge that differ
in their state, their vehicles and a few physical parameters. :func:`member_params` builds
the members' parameter vectors (M, N_PARAMS) from the model's (:func:`fast.params`), each
member a model with some parameters changed; :func:`step_ensemble` then advances an
:class:`~floating_bridge_twin.core.ensemble.EnsembleState` by one step of every member in
one call of :func:`fast_ensemble.ensemble_kernel`. Each member's result equals
:func:`fast.step` on a :class:`State` of the model built with that member's parameters,
bit for bit (test_ensemble).

Only ``solver.engine: fast`` with ``hydro.model: coefficients``: under ``hydro.model: bem``
A_inf couples the pontoons and the step is the dense kernel of :mod:`fast_bem` with a
radiation state, which this kernel does not carry (an InputError says so).
"""

from __future__ import annotations

import math

import numpy as np

from floating_bridge_twin.core.engines import fast
from floating_bridge_twin.core.engines import fast_layout as fl
from floating_bridge_twin.core.engines.fast_ensemble import ensemble_kernel, predict_kernel
from floating_bridge_twin.core.ensemble import EnsembleState
from floating_bridge_twin.core.errors import InputError, NumericalError

__all__ = ['EnsembleState', 'member_params', 'member_models', 'step_ensemble',
           'raise_failed', 'STATUS_MESSAGES', 'warm_up']

#: Status code of a member's step -> what failed (0: stepped).
STATUS_MESSAGES = {fl.OK: 'stepped', fl.NOT_PD: 'mass matrix not positive definite or not '
                   'finite', fl.QP_FAIL: 'hinge stop projection did not converge',
                   fl.NOT_FINITE: 'non-finite state after the step'}


def _check_model(model, what: str) -> None:
    if model.hydro_model != 'coefficients':
        raise InputError(f'{what}: hydro.model {model.hydro_model!r} is not supported (the '
                         f'ensemble kernel steps the coefficient model only; a bem model takes '
                         f'the dense kernel, one member at a time with fast.step)')
    if model.engine != 'fast':
        raise InputError(f'{what}: solver.engine {model.engine!r} is not supported (ensembles '
                         f'run the fast engine\'s kernel; use engine: fast)')


def _per_member(value, name: str, M: int, unit: str, *, lo: float, hi: float,
                nan_ok: bool = False) -> np.ndarray | None:
    """``value`` (None, a scalar or (M,)) as a float (M,) array, checked in [lo, hi]."""
    if value is None:
        return None
    try:
        arr = np.array(np.broadcast_to(np.asarray(value, dtype=float), (M,)))
    except (TypeError, ValueError) as err:
        raise InputError(f'{name} must be a number or {M} numbers ({unit}), got '
                         f'{value!r}') from err
    bad = ~(np.isfinite(arr) | (np.isnan(arr) if nan_ok else False))
    bad |= ~np.isnan(arr) & ((arr < lo) | (arr > hi))
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        extra = ' or nan (no stops)' if nan_ok else ''
        raise InputError(f'{name}[{i}] must be in [{lo:g}, {hi:g}] {unit}{extra}, got '
                         f'{arr[i]!r} {unit}')
    return arr


def _member_scales(model, M, pontoon_mass_scale, hinge_play_m, damping_scale,
                   added_mass_scale):
    """The checked member count and per-member changes of :func:`member_models` and
    :func:`member_params`: (M, ms, ds, am, hp), each change None or (M,) float."""
    if isinstance(M, bool) or not isinstance(M, (int, np.integer)) or M < 1:
        raise InputError(f'M (members) must be an integer >= 1, got {M!r}')
    _check_model(model, 'member_params')
    M = int(M)
    ms = _per_member(pontoon_mass_scale, 'pontoon_mass_scale', M, '(factor)', lo=1e-3, hi=1e3)
    ds = _per_member(damping_scale, 'damping_scale', M, '(factor)', lo=0.0, hi=1e3)
    am = _per_member(added_mass_scale, 'added_mass_scale', M, '(factor)', lo=0.0, hi=1e3)
    hp = _per_member(hinge_play_m, 'hinge_play_m', M, 'rad', lo=0.0, hi=math.pi / 4,
                     nan_ok=True)
    return M, ms, ds, am, hp


def member_models(model, M: int, *, pontoon_mass_scale=None, hinge_play_m=None,
                  damping_scale=None, added_mass_scale=None) -> list:
    """The M member models of :func:`member_params` (a model per member, equal members
    share one object). Keywords as there."""
    M, ms, ds, am, hp = _member_scales(model, M, pontoon_mass_scale, hinge_play_m,
                                       damping_scale, added_mass_scale)
    out, seen = [], {}
    for i in range(M):
        key = tuple(None if a is None else float(a[i]) for a in (ms, ds, am, hp))
        hit = seen.get(key)
        if hit is None:
            changes = {}
            if ms is not None:
                changes['pontoon_mass'] = model.pontoon_mass * key[0]
                if model.pontoon_pitch_inertia is not None:
                    changes['pontoon_pitch_inertia'] = model.pontoon_pitch_inertia * key[0]
            if ds is not None:
                changes['heave_damping_ratio'] = model.heave_damping_ratio * key[1]
                changes['pitch_damping_ratio'] = model.pitch_damping_ratio * key[1]
            if am is not None:
                changes['added_mass_coefficient'] = model.added_mass_coefficient * key[2]
                changes['added_pitch_inertia_coefficient'] = \
                    model.added_pitch_inertia_coefficient * key[2]
            if hp is not None:
                changes['hinge_play'] = None if math.isnan(key[3]) else key[3]
            hit = seen[key] = model.replace(**changes) if changes else model
        out.append(hit)
    return out


def member_params(model, M: int, *, pontoon_mass_scale=None, hinge_play_m=None,
                  damping_scale=None, added_mass_scale=None) -> np.ndarray:
    """Per-member parameter vectors (M, N_PARAMS), read-only, for :func:`step_ensemble`.

    Each keyword is None (the model's value), a scalar (every member) or (M,) array; member
    i is ``fast.params`` of the model with these changes (so its step is that model's step
    bit for bit):

    - ``pontoon_mass_scale`` (factor in [1e-3, 1e3]): the pontoon mass m, and with it the
      pitch inertia I (the box formula follows m; an explicit inertia is scaled by the same
      factor), the draft m / (rho B l) and so the equilibrium node height (P_ZEQ), the added
      mass and inertia (their coefficients times m and I), the heave and pitch damping (the
      damping *ratios* are held, so c_z, c_th follow the masses as ``hydro.damping_model``
      defines them) and a pinned end's damping. A member's equilibrium state is that of
      its own model (``member_models`` gives them).
    - ``hinge_play_m`` (rad, in [0, pi/4]; the suffix means per member): the hinge play
      alpha0; nan: no stops (P_ALPHA0 = -1).
    - ``damping_scale`` (factor in [0, 1e3]): both damping ratios (heave, pitch).
    - ``added_mass_scale`` (factor in [0, 1e3]): both added-mass coefficients (heave mass,
      pitch inertia); with the ratios held the damping follows them.
    """
    M, ms, ds, am, hp = _member_scales(model, M, pontoon_mass_scale, hinge_play_m,
                                       damping_scale, added_mass_scale)
    par = _vector_params(model, M, ms, ds, am, hp)
    par.setflags(write=False)
    return par


def _vector_params(model, M: int, ms, ds, am, hp) -> np.ndarray:
    """The rows of :func:`member_params` for all M members at once (float (M,) arrays or
    None, checked): the fields the four scales change, computed from the model's inputs
    with the operations of :class:`BridgeModel`'s derived properties in their order, so
    each row equals ``fast.params`` of that member's model (:func:`member_models`) bit for
    bit (IEEE +, *, / and sqrt are correctly rounded in numpy as in ``math``;
    test_ensemble checks it); the other fields are the model's. One numpy pass instead of
    a ``model.replace`` and ``fast.params`` per member (7 ms for 32 members, at every
    analysis of the estimator; benchmarks/README.md, ``bench_estimator.py``)."""
    from floating_bridge_twin.core.model import PINNED_STIFFNESS_N_M
    par = np.tile(fast.params(model), (M, 1))
    if ms is None and ds is None and am is None and hp is None:
        return par
    if hp is not None:
        par[:, fl.P_ALPHA0] = np.where(np.isnan(hp), -1.0, hp)
    if ms is None and ds is None and am is None:
        return par
    # the masses (BridgeModel.pitch_inertia, draft): a scaled pontoon mass m' = m s
    if ms is None:
        m = np.full(M, float(model.pontoon_mass))
        inertia = np.full(M, float(model.pitch_inertia))
    else:
        m = model.pontoon_mass * ms
        if model.pontoon_pitch_inertia is not None:
            inertia = model.pontoon_pitch_inertia * ms
        else:
            l, D = model.pontoon_length, model.pontoon_depth
            inertia = m * (l * l + D * D) / 12.0
        par[:, fl.P_MASS] = m
        par[:, fl.P_IC] = inertia
        par[:, fl.P_ZEQ] = model.hinge_height - m / (model.water_density * model.pontoon_width
                                                     * model.pontoon_length)
    # BridgeModel.added_mass, added_pitch_inertia: coefficient (times its scale) times m, I
    c_m, c_i = model.added_mass_coefficient, model.added_pitch_inertia_coefficient
    if am is not None:
        c_m, c_i = c_m * am, c_i * am
    dm, di = c_m * m, c_i * inertia
    par[:, fl.P_DM] = dm
    par[:, fl.P_DI] = di
    # BridgeModel.heave_damping, pitch_damping: the ratios (times the damping scale) on
    # the total masses; pinned_damping on the total heave mass
    z_h, z_p = model.heave_damping_ratio, model.pitch_damping_ratio
    if ds is not None:
        z_h, z_p = z_h * ds, z_p * ds
    mz, it = m + dm, inertia + di
    if model.damping_model == 'per_unit_mass':
        par[:, fl.P_CZD] = z_h * mz
        par[:, fl.P_CTH] = z_p * it
    else:
        par[:, fl.P_CZD] = 2.0 * z_h * np.sqrt(model.heave_stiffness * mz)
        par[:, fl.P_CTH] = 2.0 * z_p * np.sqrt(model.pitch_stiffness * it)
    pinned = 2.0 * 0.2 * np.sqrt(PINNED_STIFFNESS_N_M * mz)
    for end, col in ((model.left_end, fl.P_CL), (model.right_end, fl.P_CR)):
        if end.kind == 'pinned':
            par[:, col] = pinned
    return par


#: The last (model, par) pair :func:`_checked_par` validated or built (the ensemble's
#: caller passes the same objects at every step: checking them once saves ~25 us a call).
_LAST: list = [None, None, None]


def _checked_par(model, par, M: int) -> np.ndarray:
    """par as the kernel takes it: (M, N_PARAMS) float64, C-contiguous and read-only (one
    compiled signature), the model's topology; None: the model's for every member."""
    if _LAST[0] is model and _LAST[1] is par and _LAST[2].shape[0] == M:
        return _LAST[2]
    given = par
    if par is None:
        par = np.tile(fast.params(model), (M, 1))
    else:
        par = np.ascontiguousarray(par, dtype=np.float64)
        if par.shape != (M, fl.N_PARAMS):
            raise InputError(f'par must have shape ({M}, {fl.N_PARAMS}) (member_params), '
                             f'got shape {par.shape}')
        if np.any(par[:, fl.P_N] != model.pontoons) or np.any(par[:, fl.P_L]
                                                              != model.pontoon_length):
            raise InputError(f'par: every member must have the model\'s topology '
                             f'({model.pontoons} pontoons of {model.pontoon_length:g} m)')
        if par.flags.writeable or par is given and not given.flags.owndata:
            par = par.copy()      # a private copy: the caller cannot change it later
    par.setflags(write=False)
    if given is None or not given.flags.writeable:
        _LAST[:] = [model, given, par]
    return par


def check_step(model, ens, dt) -> tuple[int, float]:
    """The member count M and the step dt (s; None: ``model.dt``) of a step of ``ens`` on
    ``model``, checked (an EnsembleState with the model's coordinates, dt in (0, 0.05] s);
    shared by :func:`step_ensemble` and the bem ensemble's step."""
    if not isinstance(ens, EnsembleState):
        raise InputError(f'ens must be an EnsembleState, got {type(ens).__name__}')
    M, n = ens.q.shape
    if n != model.n_coordinates:
        raise InputError(f'ens.q must have {model.n_coordinates} coordinates per member for '
                         f'{model.pontoons} pontoons, got shape {ens.q.shape}')
    dt = model.dt if dt is None else float(dt)
    if not (math.isfinite(dt) and 0.0 < dt <= 0.05):
        raise InputError(f'dt must be finite and in (0, 0.05] s, got {dt!r} s')
    return M, dt


def step_ensemble(model, ens: EnsembleState, dt: float | None = None,
                  par: np.ndarray | None = None) -> np.ndarray:
    """Advance every member of ``ens`` in place by one step dt (s, default ``model.dt``)
    in one compiled call; par (M, N_PARAMS) the members' parameters (:func:`member_params`;
    None: the model's for all). Returns the status (M,) int8: 0 stepped, else the code of
    :data:`STATUS_MESSAGES`; a failed member's state (and t, steps) is left untouched, the
    others step (:func:`raise_failed` turns failures into a NumericalError).

    Only ``engine: fast`` and ``hydro.model: coefficients`` (module doc)."""
    _check_model(model, 'step_ensemble')
    M, dt = check_step(model, ens, dt)
    par = _checked_par(model, par, M)
    status = np.empty(M, dtype=np.int8)
    ensemble_kernel(par, ens.q, ens.dq, ens.stop_side, ens.stop_impulse, ens.vehicles,
                    ens.n_vehicles, ens.t, ens.steps, dt, status, fast.QP_SWEEPS)
    return status


def raise_failed(status: np.ndarray, ens: EnsembleState | None = None) -> None:
    """Raise :class:`NumericalError` naming the failed members (and why) of a
    :func:`step_ensemble` status; return None when every member stepped."""
    bad = np.flatnonzero(np.asarray(status) != fl.OK)
    if bad.size == 0:
        return
    parts = [f'{int(i)} ({STATUS_MESSAGES.get(int(status[i]), "step failed")}'
             + (f' at t = {ens.t[i]:.6f} s' if ens is not None else '') + ')'
             for i in bad[:8]]
    more = f' and {bad.size - 8} more' if bad.size > 8 else ''
    raise NumericalError(f'{bad.size} of {len(status)} ensemble member(s) failed: '
                         f'{", ".join(parts)}{more} (fast engine)')


def warm_up() -> None:
    """Compile (or load from numba's cache) the ensemble kernel once, on a tiny bridge
    (two members, one with a convoy of two)."""
    from floating_bridge_twin.core.model import BridgeModel
    from floating_bridge_twin.core.state import equilibrium_state
    m = BridgeModel(pontoons=3, vehicle_footprint=0.0, hinge_play=1e-3)
    s0 = equilibrium_state(m, vehicle_x=-0.001, vehicle_speed=10.0)
    s1 = s0.copy()
    s1.extra_vehicles = np.array([[-5.0, 10.0, 0.0, 1000.0, 2.0]])
    ens = EnsembleState.from_states([s0, s1], m)
    par = member_params(m, 2, hinge_play_m=[1e-3, 2e-3])
    for _ in range(3):
        step_ensemble(m, ens, par=par)
    M, n1 = 2, m.pontoons + 1     # the prediction kernel of the ensemble advice
    cls = np.array([1.0, 0.0, 2.0, 9.0, -0.5])
    for tbl_x in (np.zeros(0), np.linspace(-1.0, 10.0, 3)):
        predict_kernel(par, ens.q, ens.dq, ens.stop_side, ens.stop_impulse, ens.vehicles,
                       ens.n_vehicles, ens.t, ens.steps, m.dt, 2, 0, 2, np.ones(M, np.bool_),
                       np.zeros(M, np.bool_), 30.0, 0.5, 0.6, np.inf, np.zeros((M, n1)),
                       np.zeros(M), np.zeros(M), np.zeros(M), cls, np.ones((5, 3)),
                       np.ones(5), tbl_x, np.zeros((2, 3, n1)), np.zeros((2, 3, n1 - 1)),
                       np.zeros(M, np.int64), np.zeros(M), np.zeros(M),
                       np.zeros(M, np.int64), np.zeros((M, 5)), np.zeros(M, np.bool_),
                       np.zeros(M, np.int8), fast.QP_SWEEPS)
