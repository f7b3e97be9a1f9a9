"""The ensemble Kalman filter's analysis step on plain arrays: a local ETKF (LETKF).

Which filter and why
--------------------
A deterministic square-root filter, the ensemble transform Kalman filter (ETKF) in the
local form of Hunt, Kostelich and Szunyogh (2007, Physica D 230, "Efficient data
assimilation for spatiotemporal chaos: a local ensemble transform Kalman filter"), not the
stochastic (perturbed-observation) EnKF: with the few members a real-time twin can afford
(32), perturbed observations add sampling noise of the size of the analysis error itself;
the ETKF's analysis ensemble has exactly the Kalman posterior mean and covariance of its
prior sample, and its cost is one p x p eigen-problem of the weighted observation perturbations per
analysis location, O(p^3 + p^2 M) (never an M x M one). All locations are solved in one batched
call.

The analysis, for an ensemble ``X`` (M, n) with mean ``xb`` and perturbations ``Xp``,
predicted observations ``Y`` (M, p) with mean ``yb`` and perturbations ``Yp``,
observations ``y`` (p,) with error variances ``r`` (p,), and for each analysis location l:

    A_l   = (M - 1) / rho I + Yp diag(w_l / r) Yp^T          (M, M)
    wbar  = A_l^-1 Yp diag(w_l / r) (y - yb)                   (M,)
    W_l   = [(M - 1) A_l^-1]^(1/2)  (symmetric square root)    (M, M)
    Xa[k] = xb + Xp^T (wbar + W_l[:, k])                       for the variables at l

- ``rho`` >= 1 is multiplicative prior inflation (Hunt et al. section 2.3: the same as
  inflating ``Xp`` by sqrt(rho)); RTPS (relaxation to prior spread, Whitaker and Hamill
  2012) then scales each variable's analysis perturbations by
  ``1 + alpha (sigma_b - sigma_a) / sigma_a``.
- Localisation (R-localisation): ``w_l[j] = GC(d(l, j) / c)``, the Gaspari-Cohn (1999,
  QJRMS 125, eq. 4.10) fifth-order compactly supported correlation of the distance d (in
  pontoons, along the chain) between the location l and sensor j, half-width c pontoons
  (zero beyond 2c). A variable at location NaN (a global parameter: the vehicle mass, the
  hinge play, a damping scale) is analysed with w = 1 for every sensor.
- Without localisation and inflation (c = inf, rho = 1) this is the Kalman update of the
  prior sample's mean and covariance exactly, for a linear observation operator
  (``test/test_enkf.py`` checks it to round-off, and the convergence of a whole cycling
  filter to the exact Kalman filter as M grows).

Observation quality
-------------------
An observation is excluded, and reported with a reason code in :class:`Analysis`, when it
is missing (NaN), when the caller marks it stale or dead (``exclude``), or when its
normalised innovation ``|y - yb| / sqrt(r + var(Y))`` exceeds the gate (outlier). The
normalised innovation squared of the used observations,
``NIS = d^T (Yp^T Yp rho / (M - 1) + R)^-1 d``, has the chi-square distribution with
``dof`` = their number when the filter is consistent; :class:`NisMonitor` keeps its
running mean.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from floating_bridge_twin.core.errors import InputError, NumericalError

__all__ = ['FilterSettings', 'Analysis', 'NisMonitor', 'ObsErrorEstimator', 'gaspari_cohn',
           'analyse',
           'ensemble_mean_std', 'OBS_USED', 'OBS_MISSING', 'OBS_STALE', 'OBS_DEAD', 'OBS_GATED',
           'OBS_REASONS']

#: Observation status codes of :attr:`Analysis.status` (and of ``exclude``).
OBS_USED, OBS_MISSING, OBS_STALE, OBS_DEAD, OBS_GATED = 0, 1, 2, 3, 4
#: Code -> word, for reports.
OBS_REASONS = {OBS_USED: 'used', OBS_MISSING: 'missing', OBS_STALE: 'stale', OBS_DEAD: 'dead',
               OBS_GATED: 'gated'}


@dataclass(frozen=True)
class FilterSettings:
    """The analysis' tuning (immutable).

    inflation: multiplicative prior inflation rho (>= 1, dimensionless);
    rtps: relaxation to prior spread alpha in [0, 1];
    localisation_pontoons: Gaspari-Cohn half-width c in pontoons (> 0; inf = none);
    gate_sigma: outlier gate on the normalised innovation (> 0; inf = none).
    """

    inflation: float = 1.0
    rtps: float = 0.0
    localisation_pontoons: float = math.inf
    gate_sigma: float = math.inf

    def __post_init__(self):
        checks = (('inflation', self.inflation, self.inflation >= 1.0, '>= 1'),
                  ('rtps', self.rtps, 0.0 <= self.rtps <= 1.0, 'in [0, 1]'),
                  ('localisation_pontoons', self.localisation_pontoons,
                   self.localisation_pontoons > 0, '> 0 pontoons'),
                  ('gate_sigma', self.gate_sigma, self.gate_sigma > 0, '> 0 (sigma)'))
        for name, value, ok, want in checks:
            if not (isinstance(value, (int, float)) and not math.isnan(value) and ok):
                raise InputError(f'FilterSettings.{name} must be {want}, got {value!r}')


@dataclass(frozen=True)
class Analysis:
    """One analysis' diagnostics.

    status (p,) int8: an ``OBS_*`` code per observation; innovation (p,): ``y - yb`` in the
    observation's unit (NaN where missing); normalised (p,): innovation over
    ``sqrt(r + var(Y))`` (dimensionless); nis: normalised innovation squared of the used
    observations; dof: their number; residual (p,): ``y - ya``, the observation minus the
    analysis in observation space, ``ya_j = yb_j + Yp[:, j] . wbar_l`` with the weights of
    observation j's own location (the LETKF's linear estimate; the exact Kalman analysis
    mean of a linear observation without localisation), for Desroziers et al.'s (2005)
    diagnostic ``E[(y - ya)(y - yb)] = R``; prior_var (p,): ``var(Y) rho``, the prior
    ensemble's variance in observation space (inflated).
    """

    status: np.ndarray
    innovation: np.ndarray
    normalised: np.ndarray
    nis: float
    dof: int
    residual: np.ndarray | None = None
    prior_var: np.ndarray | None = None

    def excluded(self) -> dict[int, str]:
        """Observation index -> reason, for every observation not used."""
        return {int(j): OBS_REASONS[int(s)] for j, s in enumerate(self.status) if s != OBS_USED}


@dataclass
class NisMonitor:
    """Running normalised-innovation-squared statistics (mutable).

    ``ratio()`` = sum NIS / sum dof over the analyses seen (1 for a consistent filter;
    > 1: the spread is too small, < 1: too large); ``count`` analyses with observations.
    """

    nis_sum: float = 0.0
    dof_sum: int = 0
    count: int = 0
    last: float = math.nan
    last_dof: int = 0
    gated: int = field(default=0)

    def update(self, analysis: Analysis) -> None:
        self.gated += int(np.count_nonzero(analysis.status == OBS_GATED))
        self.last, self.last_dof = analysis.nis, analysis.dof
        if analysis.dof:
            self.nis_sum += analysis.nis
            self.dof_sum += analysis.dof
            self.count += 1

    def ratio(self) -> float:
        return self.nis_sum / self.dof_sum if self.dof_sum else math.nan


@dataclass
class ObsErrorEstimator:
    """Observation-error variances estimated from the filter's own residuals (mutable).

    Desroziers, Berre, Chapnik and Poli (2005, QJRMS 131, "Diagnosis of observation,
    background and analysis-error statistics in observation space"): for an optimal
    analysis ``E[(y - ya)(y - yb)] = R``. The observations fall in classes (``classes``
    (p,) int in 0..C-1: e.g. accelerometer x, accelerometer z, gyro); per class, the sum of
    ``(y - ya)(y - yb)`` and the count over the used observations of each analysis are
    averaged with an exponential memory of ``memory`` analyses (e-folding; the statistic
    of one analysis is noisy, and the representation error changes along a crossing).
    :meth:`variances` gives the estimate per class (NaN while the class's weighted count of
    observations is below ``min_count``), bounded to
    [``lower``, ``upper``] (C,) unit^2 when given: the sensor noise alone below, the
    prescribed variance above. Iterating R -> the estimate, a linear-Gaussian filter's R
    comes from 9 times the truth to 1.18-1.32 of it at 32 members (the sample
    covariance's error is attributed to R; ``test/test_enkf.py``).
    """

    classes: np.ndarray
    memory: float = 50.0
    min_count: float = 0.0
    lower: np.ndarray | None = None
    upper: np.ndarray | None = None
    _ab: np.ndarray = field(init=False, repr=False)
    _n: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        self.classes = np.asarray(self.classes, dtype=int)
        if self.classes.ndim != 1 or (self.classes.size and self.classes.min() < 0):
            raise InputError(f'classes must be (p,) ints >= 0, got {self.classes!r}')
        if not (isinstance(self.memory, (int, float)) and self.memory >= 1):
            raise InputError(f'memory must be >= 1 (analyses), got {self.memory!r}')
        c = int(self.classes.max()) + 1 if self.classes.size else 0
        self._ab, self._n = np.zeros(c), np.zeros(c)

    def update(self, analysis: Analysis) -> None:
        """Add one analysis' residuals (its ``residual`` and ``innovation``)."""
        if analysis.residual is None:
            raise InputError('the Analysis has no residual (y - ya): made by an old analyse()')
        used = analysis.status == OBS_USED
        ab = np.where(used, analysis.residual * analysis.innovation, 0.0)
        keep = 1.0 - 1.0 / self.memory
        self._ab = keep * self._ab + np.bincount(self.classes, ab, self._ab.size)
        self._n = keep * self._n + np.bincount(self.classes, used, self._n.size)

    def variances(self) -> np.ndarray:
        """(C,) estimated error variances (unit^2), NaN for a class without enough data."""
        with np.errstate(invalid='ignore', divide='ignore'):
            ok = (self._n > 0) & (self._n >= self.min_count)
            v = np.where(ok, self._ab / np.where(ok, self._n, 1.0), np.nan)
        if self.lower is not None:
            v = np.where(np.isnan(v), v, np.maximum(v, self.lower))
        if self.upper is not None:
            v = np.where(np.isnan(v), v, np.minimum(v, self.upper))
        return v


def gaspari_cohn(distance, half_width):
    """Gaspari-Cohn (1999, eq. 4.10) correlation of ``distance`` (array, any unit) for
    half-width ``half_width`` (same unit, > 0, inf = 1 everywhere): 1 at 0, 5/24 at c, 0
    from 2c on; a fifth-order piecewise rational polynomial, positive definite in 3-D."""
    d = np.abs(np.asarray(distance, dtype=float))
    if not half_width > 0:
        raise InputError(f'half_width must be > 0, got {half_width!r}')
    z = d / half_width
    out = np.zeros_like(z)
    a = z <= 1.0
    b = (z > 1.0) & (z < 2.0)
    za, zb = z[a], z[b]
    out[a] = (-0.25 * za ** 5 + 0.5 * za ** 4 + 0.625 * za ** 3 - 5.0 / 3.0 * za ** 2 + 1.0)
    out[b] = (zb ** 5 / 12.0 - 0.5 * zb ** 4 + 0.625 * zb ** 3 + 5.0 / 3.0 * zb ** 2
              - 5.0 * zb + 4.0 - 2.0 / (3.0 * zb))
    return out


def ensemble_mean_std(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and sample standard deviation (ddof 1) over the members of ``X`` (M, ...)."""
    return X.mean(axis=0), X.std(axis=0, ddof=1)


def _check(X, Y, y, r, exclude):
    X = np.asarray(X, dtype=float)
    Y = np.asarray(Y, dtype=float)
    y = np.asarray(y, dtype=float)
    r = np.asarray(r, dtype=float)
    if X.ndim != 2 or X.shape[0] < 2:
        raise InputError(f'X must be an ensemble (M >= 2, n), got shape {X.shape}')
    m = X.shape[0]
    if Y.ndim != 2 or Y.shape[0] != m:
        raise InputError(f'Y must be (M={m}, p) predicted observations, got shape {Y.shape}')
    p = Y.shape[1]
    if y.shape != (p,) or r.shape != (p,):
        raise InputError(f'y and r must be (p={p},), got shapes {y.shape} and {r.shape}')
    if not np.all(np.isfinite(X)) or not np.all(np.isfinite(Y)):
        raise NumericalError('the ensemble X or its predicted observations Y are not finite')
    if np.any(~(r > 0)):
        raise InputError(f'r (observation error variances) must be > 0, got {r.tolist()}')
    status = np.zeros(p, dtype=np.int8)
    if exclude is not None:
        ex = np.asarray(exclude, dtype=np.int8)
        if ex.shape != (p,):
            raise InputError(f'exclude must be (p={p},) int codes, got shape {ex.shape}')
        status[:] = ex
    status[(status == OBS_USED) & ~np.isfinite(y)] = OBS_MISSING
    return X, Y, y, r, status


def _locations(loc, size, name):
    if loc is None:
        return np.full(size, np.nan)
    loc = np.asarray(loc, dtype=float)
    if loc.shape != (size,):
        raise InputError(f'{name} must be ({size},) pontoon coordinates, got shape {loc.shape}')
    return loc


def analyse(X, Y, y, r, *, settings: FilterSettings = FilterSettings(), state_loc=None,
            obs_loc=None, exclude=None) -> tuple[np.ndarray, Analysis]:
    """One LETKF analysis (module docstring): returns the analysis ensemble (M, n) and its
    :class:`Analysis`.

    X (M, n) prior ensemble; Y (M, p) the observation operator applied to each member;
    y (p,) observations (NaN = missing); r (p,) their error variances (unit^2, > 0);
    state_loc (n,) and obs_loc (p,): positions along the chain in pontoons (NaN: global,
    not localised; None: all NaN); exclude (p,) int8 ``OBS_*`` codes set by the caller
    (stale or dead sensors), 0 where available.
    """
    X, Y, y, r, status = _check(X, Y, y, r, exclude)
    m, n = X.shape
    p = Y.shape[1]
    s_loc = _locations(state_loc, n, 'state_loc')
    o_loc = _locations(obs_loc, p, 'obs_loc')
    rho = settings.inflation
    xb = X.mean(axis=0)
    Xp = X - xb
    yb = Y.mean(axis=0)
    Yp = Y - yb
    innov = y - yb
    var_y = np.einsum('mj,mj->j', Yp, Yp) * rho / (m - 1)
    normalised = innov / np.sqrt(r + var_y)
    gated = (status == OBS_USED) & (np.abs(normalised) > settings.gate_sigma)
    status[gated] = OBS_GATED
    used = status == OBS_USED
    nis, dof = _nis(Yp[:, used], innov[used], r[used], rho)

    # analysis locations: the distinct state and observation locations (NaN: one global
    # group); an observation's own location gives its analysis in observation space
    keys = np.where(np.isnan(s_loc), np.inf, s_loc)
    o_keys = np.where(np.isnan(o_loc), np.inf, o_loc)
    uniq, inv = np.unique(np.concatenate([keys, o_keys]), return_inverse=True)
    group, o_group = inv[:n], inv[n:]
    weights = np.zeros((uniq.size, p))
    if np.any(used):
        c = settings.localisation_pontoons
        dist = np.abs(uniq[:, None] - o_loc[None, :])
        glob = ~np.isfinite(dist)        # a global variable or a sensor without a place
        w = gaspari_cohn(np.where(glob, 0.0, dist), c) if math.isfinite(c) else np.ones_like(dist)
        weights = np.where(glob, 1.0, w) * used[None, :]
    rinv = weights / r[None, :]                                   # (L, p)
    # A_l = a I + G_l^T G_l with G_l = diag(sqrt(rinv_l)) Yp^T (p, M) of rank <= p: from the
    # eigen-decomposition G_l G_l^T = U diag(s2) U^T (p, p; the squared singular values of
    # G_l and its left vectors), A_l has eigenvalues a + s2 on the vectors G_l^T U / s and a
    # elsewhere, so (Woodbury) A_l^-1 = (I - G_l^T (a I + G_l G_l^T)^-1 G_l) / a and
    # [(M - 1) A_l^-1]^(1/2) = sqrt(M - 1) (I / sqrt(a) + G_l^T U diag(f) U^T G_l) with
    # f = (1 / sqrt(a + s2) - 1 / sqrt(a)) / s2, written without the division by s2
    # (finite where a sensor has no weight, s2 = 0): O(p^3 + p^2 M) per location, p x p
    # problems instead of a thin SVD of the (p, M) G_l (2.2x the cost at p = 15, M = 32)
    a = (m - 1) / rho
    sq = np.sqrt(rinv)                                            # (L, p)
    C = Yp.T @ Yp                                                 # (p, p)
    try:
        s2, U = np.linalg.eigh(sq[:, :, None] * C[None] * sq[:, None, :])
    except np.linalg.LinAlgError as err:
        raise NumericalError('the ETKF transform is not finite (eigh of the weighted '
                             'Yp^T Yp)') from err
    if not np.all(np.isfinite(s2)):
        raise NumericalError('the ETKF transform is not finite (eigh of the weighted Yp^T Yp)')
    s2 = np.maximum(s2, 0.0)
    b = (rinv * np.where(used, innov, 0.0)[None, :]) @ Yp.T        # (L, M) = Yp diag(rinv_l) d
    GtU = Yp[None, :, :] @ (sq[:, :, None] * U)                   # (L, M, p) = G_l^T U
    ub = np.einsum('lmk,lm->lk', GtU, b)                          # (L, p) = U^T G_l b
    wbar = (b - np.einsum('lmk,lk->lm', GtU, ub / (a + s2))) / a
    ra, rs = math.sqrt(a), np.sqrt(a + s2)
    f = -1.0 / (ra * rs * (ra + rs))                              # (L, p)
    W = math.sqrt(m - 1) * ((GtU * f[:, None, :]) @ GtU.transpose(0, 2, 1))
    W += math.sqrt((m - 1) / a) * np.eye(m)[None]
    W += wbar[:, :, None]
    # every state variable with its location's transform: Xa[:, c] = xb[c] + W_g(c)^T Xp[:, c]
    Xa = xb[None, :] + np.einsum('cmk,mc->kc', W[group], Xp)
    if settings.rtps > 0:
        Xa = _rtps(Xp, Xa, settings.rtps)
    ya = yb + np.einsum('mj,jm->j', Yp, wbar[o_group])
    return Xa, Analysis(status, innov, normalised, nis, dof, y - ya, var_y)


def _nis(Yp, d, r, rho):
    """Normalised innovation squared of the used observations (and their number)."""
    m, k = Yp.shape
    if k == 0:
        return math.nan, 0
    S = Yp.T @ Yp * (rho / (m - 1)) + np.diag(r)
    return float(d @ np.linalg.solve(S, d)), int(k)


def _rtps(Xp, Xa, alpha):
    """Relaxation to prior spread: each variable's analysis perturbations scaled so its
    spread moves the fraction alpha back to the prior's."""
    xa = Xa.mean(axis=0)
    Ap = Xa - xa
    sb = np.sqrt(np.einsum('mi,mi->i', Xp, Xp))
    sa = np.sqrt(np.einsum('mi,mi->i', Ap, Ap))
    scale = np.ones_like(sa)
    ok = sa > 0
    scale[ok] = 1.0 + alpha * (sb[ok] - sa[ok]) / sa[ok]
    return xa[None, :] + Ap * scale[None, :]
