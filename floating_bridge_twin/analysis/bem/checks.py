"""Symmetry and definiteness of the BEM matrices, and the repair of ``A_inf``.

Potential-flow theory gives symmetric A(w) and B(w) (Green's theorem on the radiation
potentials), B(w) positive semi-definite (the power radiated to infinity,
``1/2 w^2 x^H B x``, is never negative) and A_inf positive definite (the kinetic
energy of the fluid at infinite frequency). A panel method obeys the first two only
to discretisation error (the indirect method gives ``A_ij != A_ji`` by about the mesh
error), and a finite-depth solve has no infinite-frequency problem at all in
Capytaine. The functions here measure both, and give ``A_inf`` two stated ways:

* :func:`ogilvie_added_mass_inf`: Ogilvie's relation (Ogilvie 1964, the Kramers-Kronig
  pair of Cummins' kernel), ``A_inf = A(w) + (1/w) int_0^inf K(t) sin(w t) dt`` with
  ``K(t) = (2/pi) int_0^inf B(v) cos(v t) dv``. Exchanging the integrals gives the
  same relation without a time grid, ``A_inf = A(w) + (2/pi) PV int_0^inf
  B(v) / (w^2 - v^2) dv``, which is what is evaluated (B piecewise linear through the
  samples, constant below the first frequency, 0 beyond the last), at every sampled w, and
  then the median over the lower half of the frequencies is taken.
* :func:`nearest_positive_definite`: the nearest symmetric matrix, in the Frobenius
  norm, whose eigenvalues are all at least ``floor`` (eigenvalue clipping; Higham 1988).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ['MatrixReport', 'matrix_report', 'symmetrised', 'nearest_positive_definite',
           'ogilvie_added_mass_inf', 'ogilvie_estimates']


@dataclass(frozen=True)
class MatrixReport:
    """Symmetry and definiteness of a stack of square matrices (K, n, n) or one (n, n).

    ``asymmetry``: max over the stack of ``max|M - M^T| / max|M|`` (1);
    ``min_eig_rel``: min over the stack of the smallest eigenvalue of ``(M + M^T)/2``
    divided by its largest absolute eigenvalue (1; >= 0 means PSD).
    """

    asymmetry: float
    min_eig_rel: float

    def as_dict(self) -> dict:
        return {'asymmetry': self.asymmetry, 'min_eig_rel': self.min_eig_rel}


def matrix_report(m: np.ndarray) -> MatrixReport:
    """The :class:`MatrixReport` of ``m``, (n, n) or (K, n, n)."""
    m = np.asarray(m, dtype=float)
    stack = m[None] if m.ndim == 2 else m
    asym, mineig = 0.0, np.inf
    for mk in stack:
        scale = np.abs(mk).max()
        if scale == 0.0:
            continue
        asym = max(asym, float(np.abs(mk - mk.T).max() / scale))
        ev = np.linalg.eigvalsh(0.5 * (mk + mk.T))
        mineig = min(mineig, float(ev[0] / np.abs(ev).max()))
    return MatrixReport(asym, mineig if np.isfinite(mineig) else 0.0)


def symmetrised(m: np.ndarray) -> np.ndarray:
    """``(M + M^T) / 2`` over the last two axes."""
    m = np.asarray(m, dtype=float)
    return 0.5 * (m + np.swapaxes(m, -1, -2))


def nearest_positive_definite(m: np.ndarray, *, floor_rel: float = 1e-6) -> tuple[np.ndarray, bool]:
    """The symmetric matrix nearest to ``m`` with eigenvalues >= ``floor_rel * max|eig|``.

    Returns ``(matrix, changed)``. ``changed`` is False (and ``m`` symmetrised is
    returned as is) when every eigenvalue is already above the floor.
    """
    s = symmetrised(m)
    w, v = np.linalg.eigh(s)
    floor = floor_rel * np.abs(w).max()
    if w[0] >= floor:
        return s, False
    wc = np.maximum(w, floor)
    out = (v * wc) @ v.T
    return symmetrised(out), True


def _pv_integral(nu: np.ndarray, b: np.ndarray, w: float, *, sub: int = 12) -> np.ndarray:
    """``PV int_0^inf b(v) / (w^2 - v^2) dv`` for b (M, ...) piecewise linear on nu (M,).

    ``b`` is taken as constant from v = 0 to ``nu[0]`` and 0 beyond ``nu[-1]``. Written
    as the regular integral of ``(b(v) - b(w)) / (w^2 - v^2)`` (finite at v = w; the
    trapezoidal rule on ``sub`` points per sample interval, the point v = w left out)
    plus ``b(w) PV int_0^inf dv / (w^2 - v^2) = 0``; the part of the latter beyond
    nu[-1] (where b is 0, not b(w)) is added back in closed form. ``w`` must be a
    sample below ``nu[-1]``.
    """
    grid = np.concatenate([[0.0], nu])
    flat = np.concatenate([b[:1], b]).reshape(len(grid), -1)
    t = np.arange(sub) / sub
    fine = (grid[:-1, None] * (1 - t) + grid[1:, None] * t).ravel()
    bf = (flat[:-1, None, :] * (1 - t)[None, :, None]
          + flat[1:, None, :] * t[None, :, None]).reshape(-1, flat.shape[1])
    fine = np.append(fine, grid[-1])
    bf = np.vstack([bf, flat[-1:]])
    kw = int(np.argmin(np.abs(grid - w)))
    bw = flat[kw]
    keep = np.abs(fine - w) > 1e-9 * grid[-1]
    fine, bf = fine[keep], bf[keep]
    integrand = (bf - bw) / (w * w - fine * fine)[:, None]
    regular = np.trapezoid(integrand, fine, axis=0)
    top = grid[-1]
    # beyond the top b = 0: int_top^inf (0 - b(w)) / (w^2 - v^2) dv = b(w) int dv/(v^2 - w^2)
    tail = bw * np.log((top + w) / (top - w)) / (2.0 * w)
    return (regular + tail).reshape(b.shape[1:])


def ogilvie_estimates(omega: np.ndarray, a: np.ndarray, b: np.ndarray,
                      count: int | None = None) -> np.ndarray:
    """``A(w_k) + (2/pi) PV int B(v) / (w_k^2 - v^2) dv`` at w_k, k < K - 1: (K - 1, n, n).

    Each slice is an estimate of A_inf (SI); they agree where B is resolved and has
    decayed by the last frequency (their spread measures that). The last frequency has
    none (B's cut-off to 0 there makes the principal value diverge). ``count``: only
    the first ``count`` estimates.
    """
    omega = np.asarray(omega, dtype=float)
    ks = range(len(omega) - 1 if count is None else min(count, len(omega) - 1))
    return np.stack([a[k] + (2.0 / np.pi) * _pv_integral(omega, b, float(omega[k])) for k in ks])


def ogilvie_added_mass_inf(omega: np.ndarray, a: np.ndarray, b: np.ndarray,
                           *, fraction: float = 0.5) -> tuple[np.ndarray, float]:
    """A_inf by Ogilvie's relation: the median of the estimates of the lower frequencies.

    The estimates from the lower frequencies are the most reliable (there the
    unresolved tail of B above the last frequency weighs least, as ``1/v^2``), so the
    lowest ``fraction`` of the samples is used; the element-wise median discards the
    lowest one or two, which depend on B below the first sample (only extrapolated).
    Returns ``(A_inf (n, n), spread)``, with ``spread`` the half inter-quartile range
    of the used estimates over ``max|A_inf|`` (1).
    """
    n_use = max(1, int(round(fraction * (len(omega) - 1))))
    sel = ogilvie_estimates(omega, a, b, count=n_use)
    mid = symmetrised(np.median(sel, axis=0))
    q1, q3 = np.percentile(sel, [25, 75], axis=0)
    spread = float(0.5 * np.abs(q3 - q1).max() / np.abs(mid).max())
    return mid, spread
