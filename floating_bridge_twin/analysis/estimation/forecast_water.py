"""The water the estimator's forecast steps (issue 14 under issue 12's water; docs/estimation.md,
"Under bem water").

The estimator's members are stepped by one of three forecasts, chosen from the
configuration by :func:`choose_forecast`:

- ``coefficients``: the configured coefficient model, by the coefficient ensemble kernel
  (:func:`floating_bridge_twin.core.engines.ensemble.step_ensemble`, ~13 us per member-step
  at N = 15);
- ``bem``: the configured ``hydro.model: bem`` model itself, by the bem ensemble kernel
  (:func:`floating_bridge_twin.core.engines.ensemble_bem.step_bem_ensemble`): each member
  its own radiation state, the database's A_inf and realisation shared; about 8 times
  the coefficient member-step (benchmarks/README.md), so offline only. The added-mass
  scale is not estimated (it has no meaning for a database), nor the damping scale (the
  viscous share beside the radiation damping: weakly observed, it drifts);
- ``surrogate``: a coefficient model standing in for the bem water
  (:func:`coefficient_surrogate`), per-pontoon added-mass and added-pitch-inertia
  coefficients and two damping ratios, by one of four methods: ``band_mass`` (the
  default, measured better): the mean diagonal of A(omega_1), the bem
  database at the longest bem mode's own frequency (the band the loaded chain responds
  in), over the pontoon's mass and pitch inertia, the configured damping ratios;
  ``band``: the same added mass and damping constants matched to the bem model's
  viscous ones plus the diagonal of B(omega_1) (:func:`band_water`); ``a_inf``: the mean
  diagonal of A_inf (the water's instantaneous added mass, lighter than A(omega_1) for
  this hull), the configured damping ratios; ``modes``: all four chosen so that the free-hinge modes
  of the coefficient model's linearisation (:mod:`floating_bridge_twin.analysis.linear`)
  have the periods and modal damping ratios of the bem model's modes with A(omega),
  B(omega) at each mode's own frequency
  (:func:`floating_bridge_twin.analysis.linear_bem.frequency_dependent`), over the
  ``modes`` longest modes (least squares in log period and damping ratio). The filter's
  parameter random walks absorb the rest of the model
  error (the coupling through the water and the memory): the added-mass scale (the
  damping scale is held, as under ``bem``). Cheap: the coefficient kernel.

``water='auto'`` takes the configuration's own model when it is the coefficient model; under
bem it takes ``surrogate`` when ``realtime`` (the node) and ``bem`` offline (the ``estimate``
command), the choice measured in docs/estimation.md.

The ``modes`` fit is exact linear algebra on five linearisations: the linearised mass
matrix is affine in the two added-mass coefficients and the damping matrix affine in the
two damping constants (c_z, c_th; :attr:`BridgeModel.heave_damping`), so the fit's
objective needs no further linearisation (test/test_forecast_water.py checks the affine
reconstruction against a direct linearisation at the fitted point).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import eigh
from scipy.optimize import least_squares

from floating_bridge_twin.core.engines.ensemble import member_params, step_ensemble
from floating_bridge_twin.core.errors import InputError

__all__ = ['FORECAST_WATERS', 'DEFAULT_MODES', 'SURROGATE_METHODS', 'DEFAULT_SURROGATE',
           'SurrogateFit', 'coefficient_surrogate', 'band_water', 'Forecast',
           'choose_forecast']

#: The forecast waters :func:`choose_forecast` accepts.
FORECAST_WATERS = ('auto', 'coefficients', 'bem', 'surrogate')


@dataclass(frozen=True)
class SurrogateFit:
    """A coefficient model fitted to a bem model's modes (immutable).

    model: the coefficient :class:`BridgeModel` (the bem model with ``hydro.model:
    coefficients`` and the fitted keys); added_mass_coefficient, added_pitch_inertia_coefficient
    (1), heave_damping_ratio, pitch_damping_ratio (1): the fitted values; modes: how many of
    the longest modes were matched; periods_bem_s, periods_fit_s (modes,) s and
    damping_bem, damping_fit (modes,) (1): the targets and the fit's; a_inf_heave_ratio,
    a_inf_pitch_ratio: the mean diagonal of A_inf over the pontoon mass and inertia (the
    water's instantaneous added mass, for comparison)."""

    model: object
    added_mass_coefficient: float
    added_pitch_inertia_coefficient: float
    heave_damping_ratio: float
    pitch_damping_ratio: float
    modes: int
    periods_bem_s: np.ndarray
    periods_fit_s: np.ndarray
    damping_bem: np.ndarray
    damping_fit: np.ndarray
    a_inf_heave_ratio: float
    a_inf_pitch_ratio: float
    method: str = 'modes'

    def summary(self) -> dict:
        """The fit as JSON-ready numbers."""
        return {'method': self.method, 'added_mass_coefficient': self.added_mass_coefficient,
                'added_pitch_inertia_coefficient': self.added_pitch_inertia_coefficient,
                'heave_damping_ratio': self.heave_damping_ratio,
                'pitch_damping_ratio': self.pitch_damping_ratio, 'modes': self.modes,
                'periods_bem_s': self.periods_bem_s.tolist(),
                'periods_fit_s': self.periods_fit_s.tolist(),
                'damping_bem': self.damping_bem.tolist(),
                'damping_fit': self.damping_fit.tolist(),
                'a_inf_heave_ratio': self.a_inf_heave_ratio,
                'a_inf_pitch_ratio': self.a_inf_pitch_ratio}


class _AffineLinear:
    """M(c_m, c_I) and C(c_z, c_th) of the coefficient linearisation, from five
    linearisations (module doc): ``M = M0 + c_m dM_m + c_I dM_I``,
    ``C = C0 + c_z dC_z + c_th dC_th`` (c_z N s/m, c_th N m s/rad); K does not depend on
    them."""

    def __init__(self, base):
        from floating_bridge_twin.analysis.linear import linearise
        zero = base.replace(added_mass_coefficient=0.0, added_pitch_inertia_coefficient=0.0,
                            heave_damping_ratio=0.0, pitch_damping_ratio=0.0)
        self.base = zero
        l0 = linearise(zero)
        lm = linearise(zero.replace(added_mass_coefficient=1.0))
        li = linearise(zero.replace(added_pitch_inertia_coefficient=1.0))
        mz = zero.replace(heave_damping_ratio=0.5)
        mt = zero.replace(pitch_damping_ratio=0.5)
        lz, lt = linearise(mz), linearise(mt)
        self.K, self.M0, self.C0 = l0.K, l0.M, l0.C
        self.dM_m, self.dM_I = lm.M - l0.M, li.M - l0.M
        self.dC_z = (lz.C - l0.C) / mz.heave_damping
        self.dC_th = (lt.C - l0.C) / mt.pitch_damping

    def matrices(self, cm, ci, zh, zp):
        """(M, C) (n, n) of the coefficient model with these coefficients and ratios."""
        m = self.base.replace(added_mass_coefficient=cm, added_pitch_inertia_coefficient=ci,
                              heave_damping_ratio=zh, pitch_damping_ratio=zp)
        M = self.M0 + cm * self.dM_m + ci * self.dM_I
        C = self.C0 + m.heave_damping * self.dC_z + m.pitch_damping * self.dC_th
        return M, C

    def modes(self, cm, ci, zh, zp, k):
        """(periods (k,) s, modal damping ratios (k,)) of the k longest modes, the modal
        ratio ``v^T C v / (2 omega v^T M v)`` as :func:`linear_bem.frequency_dependent`."""
        M, C = self.matrices(cm, ci, zh, zp)
        w2, V = eigh(self.K, M)
        w = np.sqrt(w2[:k])
        V = V[:, :k]
        zeta = np.einsum('ij,ik,kj->j', V, C, V) / (2 * w * np.einsum('ij,ik,kj->j', V, M, V))
        return 2 * math.pi / w, zeta


_SURROGATES: dict = {}


#: Longest modes the surrogate matches by default (of 16 at N = 15: with 4 the pitch
#: coefficient is not identified, the fit sends it to 0 and the pitch damping ratio to 7).
DEFAULT_MODES = 8


#: The surrogate methods: ``a_inf``: the added-mass coefficients are the mean diagonal of
#: A_inf over the pontoon's mass and pitch inertia, the damping ratios the configured ones;
#: ``modes``: all four fitted to the longest modes' periods and modal damping ratios;
#: ``band``: the water at the bridge's response band, the longest bem mode's own
#: frequency omega_1 (:func:`band_water`): the mean diagonal of A(omega_1), and damping
#: ratios giving the bem model's viscous damping plus the mean diagonal of B(omega_1);
#: ``band_mass``: band's added mass with the configured ratios (as ``a_inf``).
SURROGATE_METHODS = ('a_inf', 'modes', 'band', 'band_mass')
#: The method :func:`choose_forecast`'s surrogate uses: ``band_mass`` (h15cal, measured
#: in docs/estimation.md "Under bem water" against bem truths: RMS error at the unmeasured
#: nodes 0.51-0.79 of the open loop's against ``a_inf``'s 0.79-0.94, spread-to-error
#: 0.61-0.79 against 0.41-0.67; the final mass -3 to +14 % against a_inf's -10 to 0 %).
DEFAULT_SURROGATE = 'band_mass'


def coefficient_surrogate(model, modes: int | None = None, method: str = 'modes'
                          ) -> SurrogateFit:
    """The coefficient model fitted to the bem ``model`` (module doc; cached per model's
    configuration): ``method='modes'``, its ``modes`` longest free-hinge modes (None:
    :data:`DEFAULT_MODES`, at most all of them); ``'a_inf'``, A_inf's mean diagonal and
    the configured damping ratios (the modes are then only reported, over ``modes``).
    InputError if model is not bem."""
    if model.hydro_model != 'bem':
        raise InputError(f'coefficient_surrogate: hydro.model {model.hydro_model!r} is not bem')
    if method not in SURROGATE_METHODS:
        raise InputError(f"method must be one of {', '.join(SURROGATE_METHODS)}, got {method!r}")
    if modes is not None and (isinstance(modes, bool) or not isinstance(modes, int)
                              or modes < 1):
        raise InputError(f'modes must be an integer >= 1 (the longest modes matched) or '
                         f'None, got {modes!r}')
    import json
    key = (json.dumps(model.to_dict(), sort_keys=True, default=str), modes, method)
    hit = _SURROGATES.get(key)
    if hit is not None:
        return hit
    from floating_bridge_twin.analysis.linear_bem import frequency_dependent
    fd = frequency_dependent(model)['modes']
    if modes is not None and modes > len(fd):
        raise InputError(f'modes must be at most {len(fd)} (the free-hinge modes of '
                         f'{model.pontoons} pontoons), got {modes}')
    modes = min(DEFAULT_MODES, len(fd)) if modes is None else modes
    fd = fd[:modes]
    T_b = np.array([m['period_s'] for m in fd])
    z_b = np.array([m['damping_ratio'] for m in fd])
    base = model.replace(hydro_model='coefficients')
    aff = _AffineLinear(base)
    A = model.radiation.A_inf
    a_h = float(np.mean(np.diag(A)[0::2]) / model.pontoon_mass)
    a_p = float(np.mean(np.diag(A)[1::2]) / model.pitch_inertia)

    def resid(x):
        T, z = aff.modes(*np.exp(x), modes)
        return np.r_[np.log(T / T_b), z - z_b]

    # start: A_inf's diagonal and the configured ratios
    x0 = np.log([a_h, a_p, max(model.heave_damping_ratio, 1e-3),
                 max(model.pitch_damping_ratio, 1e-3)])
    if method == 'modes':
        sol = least_squares(resid, x0, method='trf', x_scale=1.0, xtol=1e-12, ftol=1e-12)
        cm, ci, zh, zp = (float(v) for v in np.exp(sol.x))
    elif method in ('band', 'band_mass'):
        cm, ci, zh, zp = band_water(model, fd[0]['omega_rad_s'])[:4]
        if method == 'band_mass':
            zh, zp = model.heave_damping_ratio, model.pitch_damping_ratio
    else:
        cm, ci = a_h, a_p
        zh, zp = model.heave_damping_ratio, model.pitch_damping_ratio
    T_f, z_f = aff.modes(cm, ci, zh, zp, modes)
    fitted = base.replace(added_mass_coefficient=cm, added_pitch_inertia_coefficient=ci,
                          heave_damping_ratio=zh, pitch_damping_ratio=zp)
    out = SurrogateFit(fitted, cm, ci, zh, zp, modes, T_b, T_f, z_b, z_f, a_h, a_p, method)
    if len(_SURROGATES) >= 8:
        _SURROGATES.clear()
    _SURROGATES[key] = out
    return out


def band_water(model, omega_rad_s: float) -> tuple[float, float, float, float, float]:
    """The coefficient water standing in for the bem ``model``'s water at one frequency
    omega (rad/s, > 0; :data:`SURROGATE_METHODS` ``band``): (c_m, c_I, zeta_z, zeta_th,
    omega). c_m, c_I (1): the mean heave and pitch diagonal of A(omega)
    (:func:`~floating_bridge_twin.analysis.linear_bem.water_at`, the database
    interpolated; the realisation for a bridge longer than the database) over the
    pontoon's mass and pitch inertia; zeta_z, zeta_th (1): the damping ratios whose
    coefficient damping constants (``critical_fraction``: 2 zeta sqrt(k (m + c m)))
    equal the bem model's viscous constants (2 zeta_cfg sqrt(k m): under bem the
    configured ratio is on the dry mass) plus the mean diagonal of B(omega) (N s/m,
    N m s/rad). A mode oscillating at omega feels the memory force as exactly A(omega) -
    A_inf and B(omega) (analysis/linear_bem.py); the surrogate keeps only each pontoon's
    own (diagonal) part."""
    from floating_bridge_twin.analysis.linear_bem import water_at
    if model.damping_model != 'critical_fraction':
        raise InputError(f"band surrogate: bridge.damping_model {model.damping_model!r}: "
                         "only 'critical_fraction' is converted")
    try:
        A, B = water_at(model, omega_rad_s)
    except InputError:
        A, B = water_at(model, omega_rad_s, source='realisation')
    mp, ip = model.pontoon_mass, model.pitch_inertia
    cm = float(np.mean(np.diag(A)[0::2]) / mp)
    ci = float(np.mean(np.diag(A)[1::2]) / ip)
    kz, kt = model.heave_stiffness, model.pitch_stiffness
    c_z = model.heave_damping + float(np.mean(np.diag(B)[0::2]))
    c_t = model.pitch_damping + float(np.mean(np.diag(B)[1::2]))
    zh = c_z / (2.0 * math.sqrt(kz * mp * (1.0 + cm)))
    zp = c_t / (2.0 * math.sqrt(kt * ip * (1.0 + ci)))
    return cm, ci, zh, zp, float(omega_rad_s)


class Forecast:
    """How the estimator's members are stepped (immutable after construction).

    water: ``coefficients``, ``bem`` or ``surrogate``; model: the model the members step
    (the configured one, or the surrogate's coefficient model); estimates_added_mass:
    whether an added-mass scale has a meaning (not under ``bem``); estimates_damping:
    whether the damping scale is estimated (only for a coefficient configuration: under
    ``bem`` the damping ratios are only the viscous share beside the radiation damping,
    weakly observed; estimated, the scale drifted to 0.35 on a 10 m/s bag and the far
    nodes rang to 0.6 m of error; the surrogate's drifted to 0.81 there, with 0.084 m of
    error against 0.039 m held; docs/estimation.md, "Under bem water"); line: one line saying
    which forecast water is used (the ``estimate`` summary, the node's diagnostics);
    surrogate: the :class:`SurrogateFit` (``surrogate`` only); analyse_memory (mutable,
    default False): under ``bem`` whether the members' radiation states are analysed
    (:meth:`analysis_state`)."""

    #: analyse_memory of new forecasts (False; a study switches it to measure the option)
    analyse_memory_default = False

    def __init__(self, configured, water: str, surrogate: SurrogateFit | None = None):
        self.water = water
        self.configured = configured
        self.surrogate = surrogate
        self.model = surrogate.model if surrogate is not None else configured
        self.estimates_added_mass = water != 'bem'
        self.estimates_damping = water == 'coefficients'
        self.analyse_memory = self.analyse_memory_default
        self._z = None
        if water == 'coefficients':
            self.line = 'forecast water: coefficients (the configured coefficient model)'
        elif water == 'bem':
            self.line = ('forecast water: bem (the configured database, one radiation state '
                         'per member; added-mass and damping scales not estimated)')
        else:
            s = surrogate
            how = {'modes': f'fitted to the {s.modes} longest bem modes',
                   'band': 'A(omega), B(omega) at the longest bem mode',
                   'band_mass': 'A(omega) at the longest bem mode, the configured ratios',
                   'a_inf': 'the mean diagonal of A_inf'}[s.method]
            self.line = (f'forecast water: coefficient surrogate of bem (c_m '
                         f'{s.added_mass_coefficient:.3g}, c_I '
                         f'{s.added_pitch_inertia_coefficient:.3g}, damping ratios '
                         f'{s.heave_damping_ratio:.3g} / {s.pitch_damping_ratio:.3g}: {how})')

    def member_params(self, M: int, **kw) -> np.ndarray:
        """Per-member parameters (M, N_PARAMS) of the forecast's model (as
        :func:`ensemble.member_params`; under ``bem`` no added-mass scale)."""
        if self.water == 'bem':
            from floating_bridge_twin.core.engines.ensemble_bem import bem_member_params
            kw.pop('added_mass_scale', None)
            return bem_member_params(self.model, M, **kw)
        return member_params(self.model, M, **kw)

    def analysis_state(self, M: int) -> tuple[np.ndarray, np.ndarray]:
        """The forecast's own state as analysis columns (M, k) and their locations (k,)
        in pontoons: under ``bem`` the members' radiation states z (M, 2N, r) complex as
        real and imaginary parts, each DOF's at its pontoon's centre (k + 1/2, as the
        pontoon's sensors) when :attr:`analyse_memory`; k = 0 otherwise (or before the
        first step); M members. Off by default: analysing the memory with the rest, so
        that each member's memory force follows its analysed motion, was measured worse
        (RMS ratio to the open loop 1.10 against 0.51 without; docs/estimation.md, "Under
        bem water"): 32 members' regression of 1680 memory floats on 15 readings moves
        the memory force by more than it corrects."""
        if self._z is None or not self.analyse_memory:
            return np.zeros((M, 0)), np.zeros(0)
        M, m, r = self._z.shape
        cols = self._z.view(np.float64).reshape(M, m * 2 * r)
        loc = np.repeat(np.arange(m) // 2 + 0.5, 2 * r)
        return cols, loc

    def set_analysis_state(self, cols) -> None:
        """Write analysed columns (M, k) of :meth:`analysis_state` back (k = 0: nothing)."""
        cols = np.asarray(cols, dtype=float)
        if cols.shape[1] == 0:
            return
        if self._z is None:
            raise InputError('set_analysis_state: no forecast state to write (no step yet)')
        M, m, r = self._z.shape
        if cols.shape != (M, m * 2 * r):
            raise InputError(f'cols must have shape ({M}, {m * 2 * r}) (analysis_state), got '
                             f'{cols.shape}')
        self._z.view(np.float64).reshape(M, m * 2 * r)[:] = cols

    def step(self, ens, dt: float, par) -> np.ndarray:
        """One step dt (s) of every member of ``ens`` (and, under ``bem``, its radiation
        state, created at rest on the first step); returns the status (M,) int8."""
        if self.water != 'bem':
            return step_ensemble(self.model, ens, dt, par)
        from floating_bridge_twin.core.engines.ensemble_bem import (radiation_states,
                                                                    step_bem_ensemble)
        if self._z is None or self._z.shape[0] != ens.members:
            self._z = radiation_states(self.model, ens.members)
        return step_bem_ensemble(self.model, ens, self._z, dt, par)


def choose_forecast(model, water: str = 'auto', *, realtime: bool = True) -> Forecast:
    """The :class:`Forecast` for the configured ``model`` (module doc): ``water`` one of
    :data:`FORECAST_WATERS`; ``auto``: the configured model under coefficients, under bem
    the surrogate if ``realtime`` else the bem ensemble."""
    if water not in FORECAST_WATERS:
        raise InputError(f"forecast water must be one of {', '.join(FORECAST_WATERS)}, got "
                         f'{water!r}')
    bem = model.hydro_model == 'bem'
    if water == 'auto':
        water = ('surrogate' if realtime else 'bem') if bem else 'coefficients'
    if water in ('bem', 'surrogate') and not bem:
        raise InputError(f'forecast water {water!r} needs hydro.model: bem, the configuration '
                         f'has hydro.model: {model.hydro_model!r}')
    if water == 'coefficients' and bem:
        raise InputError("forecast water 'coefficients' needs hydro.model: coefficients; under "
                         "bem use 'bem' or 'surrogate'")
    return Forecast(model, water, coefficient_surrogate(model, method=DEFAULT_SURROGATE)
                    if water == 'surrogate' else None)
