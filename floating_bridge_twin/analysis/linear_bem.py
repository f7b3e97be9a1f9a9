"""Linear analysis with the BEM water at each mode's own frequency (docs/physics.md
sections 7 and 10).

Under ``hydro.model: bem`` :func:`analysis.linear.linearise` puts the infinite-frequency
added mass ``G^T A_inf G`` in the mass matrix (the water's instantaneous part); the rest
of the water, the frequency dependence of the added mass and the radiation damping, is
the memory force. For a mode oscillating at omega that memory is, exactly, an added mass
``A(omega) - A_inf`` and a damping ``B(omega)``. This module takes both at each
free-hinge mode's own frequency:

- **added mass**: mode j's frequency solves ``omega = omega_j(M0 + G^T A(omega) G)``
  (``omega_j`` the j-th undamped frequency, ascending, of ``K v = omega^2 M v``; M0 the
  rigid inertia, G the DOF Jacobian of core/cummins.py); the root is found by Brent's
  method, bracketed downwards from the A_inf frequency;
- **damping**: at that frequency, the modal damping ratio
  ``zeta_j = v^T (Cd + G^T B(omega_j) G) v / (2 omega_j v^T M(omega_j) v)`` (v the
  mode's eigenvector; the off-diagonal modal couplings of B are neglected, the
  classical modal approximation), with its radiation part beside it, and the damped
  period ``T_j / sqrt(1 - zeta_j^2)`` (None when ``zeta_j >= 1``).

A(omega) and B(omega) come from the database itself (linear interpolation of its
samples) when it has the bridge's pontoon count, else from the radiation realisation
the time domain integrates (:class:`core.radiation.Radiation`, extended along the
chain): ``A_inf + dA(omega)`` and ``B(omega)`` from its poles and residues. The two
differ by the realisation's fit error (about 1.4 % of A in the Frobenius norm at the
reference bridge's mode frequencies), which the root amplifies by ``1 / (1 - slope)``
(``slope = d omega_j / d omega`` at the root, about 0.8 for the longest modes: A(omega)
falls steeply there), so the two sources' longest periods differ by about 3 %.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import eigh

from floating_bridge_twin.analysis.linear_model import half_waves, linearise
from floating_bridge_twin.core.errors import InputError

__all__ = ['water_at', 'frequency_dependent']


#: Sources of A(omega) and B(omega): the database itself, or the realisation the time
#: domain integrates.
WATER_SOURCES = ('database', 'realisation')


def water_at(model, omega_rad_s: float, source: str = 'database', database=None
             ) -> tuple[np.ndarray, np.ndarray]:
    """(A(omega), B(omega)), each (2N, 2N) in kg.. and N s/m.., of ``model``'s BEM water
    (``hydro.model: bem``) at omega (rad/s, > 0).

    ``source='database'``: linear interpolation of the database's samples (the first
    sample below its range, as in its Ogilvie check; above it A_inf and B = 0); needs a database of the bridge's
    own pontoon count. ``'realisation'``: ``A_inf + dA(omega)``, ``B(omega)`` of the
    radiation realisation (:func:`core.radiation.realised_frequency_response`), defined
    for any omega and for a bridge longer than the database (extended along the chain).
    ``database``: a :class:`core.hydro_db.HydroDatabase` of this bridge to use instead of
    ``hydro.database`` (``source='database'`` only; e.g. another water depth whose
    radiation has no passive realisation for the time domain).
    """
    if model.hydro_model != 'bem' and database is None:
        raise InputError(f'hydro.model = {model.hydro_model!r}: the frequency-dependent water '
                         'needs hydro.model: bem')
    w = float(omega_rad_s)
    if not (math.isfinite(w) and w > 0.0):
        raise InputError(f'omega = {omega_rad_s!r} rad/s: expected a finite frequency > 0')
    if source == 'realisation':
        from floating_bridge_twin.core.radiation import realised_frequency_response
        rad = model.radiation
        dA, B = realised_frequency_response(rad.poles, rad.dense_residues(), np.array([w]))
        return rad.A_inf + dA[0], B[0]
    if source != 'database':
        raise InputError(f'source = {source!r}: expected one of {WATER_SOURCES}')
    db = _database(model) if database is None else database
    om = db.omega
    if w >= om[-1]:
        return (db.added_mass[-1], db.radiation_damping[-1]) if w == om[-1] else \
            (db.added_mass_inf, np.zeros_like(db.added_mass_inf))
    if w <= om[0]:
        return db.added_mass[0], db.radiation_damping[0]
    k = int(np.searchsorted(om, w))
    f = (w - om[k - 1]) / (om[k] - om[k - 1])
    return ((1 - f) * db.added_mass[k - 1] + f * db.added_mass[k],
            (1 - f) * db.radiation_damping[k - 1] + f * db.radiation_damping[k])


_DB_CACHE: dict = {}


def _database(model):
    from floating_bridge_twin.core.hydro_db import check_matches, load_database
    key = str(model.hydro_database)
    db = _DB_CACHE.get(key)
    if db is None:
        db = load_database(model.hydro_database)
        _DB_CACHE.clear()
        _DB_CACHE[key] = db
    check_matches(db, model)
    if db.n_pontoons != model.pontoons:
        raise InputError(f'hydro.database {db.path}: n_pontoons = {db.n_pontoons}, the bridge has '
                         f'{model.pontoons}; use source="realisation" (extended along the chain)')
    return db


def _jacobian(model, q0):
    from floating_bridge_twin.core.cummins import dof_jacobian
    from floating_bridge_twin.core.kinematics import kinematics
    return dof_jacobian(model, kinematics(q0, np.zeros_like(q0), model.pontoon_length))[0]


def frequency_dependent(model, lin=None, *, source: str | None = None, tol: float = 1e-10,
                        database=None) -> dict:
    """Free-hinge modes with A(omega) and B(omega) at each mode's own frequency.

    ``lin``: the :class:`analysis.linear.LinearModel` of ``model`` (computed if None);
    ``source``: where A and B come from (:func:`water_at`; None: the database when it is
    the bridge's own size, else the realisation). Returns ``modes`` (one dict per
    free-hinge mode, ascending omega: ``omega_rad_s``, ``period_s``,
    ``omega_A_inf_rad_s``, ``kappa_rad_m``, ``phase_speed_m_s``, ``damping_ratio``,
    ``radiation_damping_ratio``, ``damped_period_s``, ``slope``), ``wave_speed_m_s``
    (the least phase speed, as :func:`analysis.linear.analyse`'s), ``periods_s``
    (descending), ``source`` and ``method``. ``database``: a
    :class:`core.hydro_db.HydroDatabase` of the same bridge (pontoon count and hull as
    the model's) whose A(omega), B(omega) and A_inf replace ``hydro.database``'s, so a
    database the time domain cannot realise can still be analysed (``model`` may then be
    any water model of this bridge: its own water is not used).

    Each mode's frequency is the root of ``f(omega) = omega_j(A(omega)) - omega``
    (Brent's method, relative tolerance ``tol``), bracketed from the A_inf frequency
    downwards (A(omega) > A_inf below it for this hull); ``slope`` is
    ``d omega_j / d omega`` at the root: a relative error e in A moves the root by about
    ``e / (2 (1 - slope))`` of the modal added-mass fraction.
    """
    from scipy.optimize import brentq

    from floating_bridge_twin.core.dynamics import mass_matrix
    if database is not None:
        from floating_bridge_twin.core.hydro_db import check_matches
        check_matches(database, model)
        if database.n_pontoons != model.pontoons:
            raise InputError(f'database {database.path}: n_pontoons = {database.n_pontoons}, '
                             f'the bridge has {model.pontoons}')
        source = 'database'
    elif model.hydro_model != 'bem':
        raise InputError(f'hydro.model = {model.hydro_model!r}: the frequency-dependent modes '
                         'need hydro.model: bem')
    if source is None:
        from floating_bridge_twin.core.hydro_db import load_database
        own = load_database(model.hydro_database).n_pontoons == model.pontoons
        source = 'database' if own else 'realisation'
    if database is not None:
        # the structure (stiffness, rigid inertia, damping ratios) of the bridge without
        # any water inertia; the water is the database's alone
        model_w = model.replace(hydro_model='coefficients', added_mass_coefficient=0.0,
                                added_pitch_inertia_coefficient=0.0)
    lin = linearise(model if database is None else model_w) if lin is None else lin
    q0 = lin.q_eq
    G = _jacobian(model, q0)
    M0 = mass_matrix(model, q0, added=False)    # rigid inertia only
    N, l = model.pontoons, model.pontoon_length
    A_inf = model.radiation.A_inf if database is None else database.added_mass_inf
    w_inf = np.sqrt(eigh(lin.K, M0 + G.T @ A_inf @ G, eigvals_only=True))

    def water(w):
        return water_at(model, w, source, database)

    def omega_j(w, j):
        A, _ = water(w)
        w2, V = eigh(lin.K, M0 + G.T @ A @ G)
        return math.sqrt(w2[j]), V[:, j]

    out = []
    for j, w0 in enumerate(w_inf):
        f = lambda w: omega_j(w, j)[0] - w      # noqa: E731
        hi = float(w0) * 1.0000001
        if f(hi) > 0:                           # A(omega) below A_inf here: search upwards
            lo, hi = hi, hi * 1.25
            while f(hi) > 0:
                lo, hi = hi, hi * 1.25
                if hi > 1e3 * w0:
                    raise InputError(f'mode {j}: no root of omega = omega(A(omega)) up to '
                                     f'{hi:.3g} rad/s')
        else:
            lo = hi * 0.8
            while f(lo) < 0:
                hi, lo = lo, lo * 0.8
                if lo < 1e-3 * w0:
                    raise InputError(f'mode {j}: no root of omega = omega(A(omega)) down to '
                                     f'{lo:.3g} rad/s')
        w = brentq(f, lo, hi, xtol=1e-14, rtol=tol)
        h = 1e-4 * w
        slope = (omega_j(w + h, j)[0] - omega_j(w - h, j)[0]) / (2 * h)
        _, v = omega_j(w, j)
        A, B = water(w)
        mm = float(v @ (M0 + G.T @ A @ G) @ v)
        z_rad = float(v @ (G.T @ B @ G) @ v) / (2 * w * mm)
        zeta = float(v @ lin.C @ v) / (2 * w * mm) + z_rad
        shape = lin.Phi @ v
        kappa = float(math.pi * half_waves(shape[None, :] / np.max(np.abs(shape)))[0] / (N * l))
        out.append({'omega_rad_s': w, 'period_s': 2 * math.pi / w,
                    'omega_A_inf_rad_s': float(w0), 'kappa_rad_m': kappa,
                    'phase_speed_m_s': w / kappa if kappa > 0 else None,
                    'damping_ratio': zeta, 'radiation_damping_ratio': z_rad,
                    'damped_period_s': (2 * math.pi / (w * math.sqrt(1 - zeta * zeta))
                                        if zeta < 1.0 else None),
                    'slope': slope})
    speeds = [m['phase_speed_m_s'] for m in out if m['phase_speed_m_s'] is not None]
    return {'modes': out, 'wave_speed_m_s': min(speeds) if speeds else None,
            'periods_s': sorted((m['period_s'] for m in out), reverse=True),
            'source': source,
            'method': f'A(omega) and B(omega) ({source}) at each free-hinge mode\'s own '
                      'frequency: the root of omega = omega_j(A(omega)) (Brent); modal damping '
                      'ratio from Cd + G^T B(omega_j) G'}
