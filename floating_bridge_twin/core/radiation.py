"""Radiation memory of the Cummins equation (docs/physics.md section 10), plain numpy/scipy.

- :func:`retardation_kernels`: ``K(t) = (2/pi) int_0^inf B(w) cos(w t) dw`` (m x m per t)
  by exact (Filon) integration of the piecewise-linear interpolant of B, with B(0) = 0 and
  the tail ``B(w) = B(w_K) (w_K / w)^2`` beyond the database's last frequency, out to
  :data:`TAIL_FACTOR` w_K (what is left beyond is below 1/TAIL_FACTOR of ``B(w_K) w_K``).
- :func:`reconstruct`: ``B(w) = int_0^T K cos``, ``A(w) = A_inf - (1/w) int_0^T K sin``,
  exact for a piecewise-linear K on its grid (the tests hold them to the database).
- :func:`fit_state_space`: common poles for every kernel by the eigensystem realisation
  algorithm (ERA, Juang & Pappa 1985) on the stacked Hankel matrix of the sampled kernels,
  residues per kernel by linear least squares: ``K_ij(t) ~ Re sum_p C_ijp e^(lambda_p t)``.
- :class:`Radiation`: the realisation on the bridge (pontoon blocks within the coupling
  range, Toeplitz extension of a shorter database), its zero-order-hold discretisation and
  the memory force; :func:`convolve` is the direct convolution it replaces (the slow
  reference of the tests and the benchmark).

DOF order ``[heave_0, pitch_0, heave_1, pitch_1, ...]`` (m, rad); K (t) in SI per DOF
pair (B's units per second: N/m/s, N/s, N m/s).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from threadpoolctl import threadpool_limits

from floating_bridge_twin.core.errors import ConfigError

__all__ = ['retardation_kernels', 'reconstruct', 'fit_state_space', 'StateSpaceFit',
           'realised_frequency_response', 'frequency_residues', 'Radiation', 'build_radiation', 'convolve',
           'convolution_weights', 'known_system_database', 'known_kernel', 'TAIL_FACTOR', 'KERNEL_DT_S',
           'KERNEL_T_S', 'FIT_RTOL']

#: The tail of B(w) is integrated out to this multiple of the last database frequency.
TAIL_FACTOR = 16.0
#: Sampling step (s) and length (s) of the kernels used for the fit.
KERNEL_DT_S = 0.1
KERNEL_T_S = 25.0
#: Target of the fit: max |K - K_fit| over all kernels and times / max |K| (the reference
#: database needs 54 real states for it; at 1e-2 its realisation is not passive).
FIT_RTOL = 1e-3
#: Least eigenvalue of B_fit(w), relative to its largest, that still counts as passive.
PASSIVITY_RTOL = 1e-6
#: A realisation less passive than this (least eigenvalue of B_fit relative to its largest)
#: is refused: its memory force could feed energy into the bridge.
PASSIVITY_LIMIT = 5e-3
#: Largest state-space order tried (poles, counting a complex pair twice).
MAX_ORDER = 60


def _sinc(x):
    """sin(x)/x, 1 at 0."""
    return np.sinc(x / np.pi)


def _with_tail(omega, B):
    """Frequency grid with 0 prepended (B = 0) and the w^-2 tail appended."""
    wK = omega[-1]
    tail = wK * np.geomspace(1.0, TAIL_FACTOR, 40)[1:]
    w = np.concatenate([[0.0], omega, tail])
    Bt = B[-1][None] * (wK / tail)[:, None, None] ** 2
    return w, np.concatenate([np.zeros_like(B[:1]), B, Bt], axis=0)


def retardation_kernels(omega: np.ndarray, B: np.ndarray, t: np.ndarray) -> np.ndarray:
    """K(t) (T, m, m) from B(omega) (K, m, m) N s/m.. at omega (K,) rad/s, times t (T,) s.

    Exact integral of the piecewise-linear B (B(0) = 0, w^-2 tail, see the module):
    ``int f cos(wt) dw = [f w sinc(wt)] - sum_k s_k 2 m_k h_k sinc(m_k t) sinc(h_k t)`` with
    segment slopes s_k, midpoints m_k and half-widths h_k (well conditioned at t = 0).
    """
    w, Bw = _with_tail(np.asarray(omega, float), np.asarray(B, float))
    m = Bw.shape[1]
    t = np.asarray(t, float)
    mid = 0.5 * (w[1:] + w[:-1])
    hw = 0.5 * (w[1:] - w[:-1])
    slope = (Bw[1:] - Bw[:-1]) / (2.0 * hw)[:, None, None]
    Wseg = 2.0 * mid * hw * _sinc(np.outer(t, mid)) * _sinc(np.outer(t, hw))   # (T, S)
    K = (w[-1] * _sinc(t * w[-1]))[:, None] * Bw[-1].reshape(1, m * m) \
        - Wseg @ slope.reshape(-1, m * m)
    return (2.0 / np.pi) * K.reshape(t.size, m, m)


def reconstruct(omega: np.ndarray, A_inf: np.ndarray, t: np.ndarray, K: np.ndarray):
    """(A(omega), B(omega)) (W, m, m) from A_inf (m, m) and K (T, m, m) on t (T,) s,
    K piecewise linear on t and zero after t[-1]; omega (W,) > 0 rad/s."""
    omega = np.asarray(omega, float)
    m = K.shape[1]
    Kf = K.reshape(t.size, m * m)
    mid = 0.5 * (t[1:] + t[:-1])
    h = 0.5 * (t[1:] - t[:-1])
    s = (Kf[1:] - Kf[:-1]) / (2.0 * h)[:, None]
    wm, wh = np.outer(omega, mid), np.outer(omega, h)
    w2 = (omega ** 2)[:, None]
    T = t[-1]
    # int K cos = [K sin(wt)/w] - sum s 2 sin(w m) sin(w h) / w^2
    cos_int = (np.outer(np.sin(omega * T), Kf[-1]) - np.outer(np.sin(omega * t[0]), Kf[0])) \
        / omega[:, None] - (2.0 * np.sin(wm) * np.sin(wh) / w2) @ s
    # int K sin = [-K cos(wt)/w] + sum s 2 cos(w m) sin(w h) / w^2
    sin_int = (np.outer(np.cos(omega * t[0]), Kf[0]) - np.outer(np.cos(omega * T), Kf[-1])) \
        / omega[:, None] + (2.0 * np.cos(wm) * np.sin(wh) / w2) @ s
    A = A_inf[None] - (sin_int / omega[:, None]).reshape(-1, m, m)
    return A, cos_int.reshape(-1, m, m)


@dataclass(frozen=True)
class StateSpaceFit:
    """``K_s(t) ~ Re sum_p C[s, p] exp(lambda_p t)`` for every kernel s: poles (r,) complex
    (one per conjugate pair, Im >= 0), residues C (S, r) complex, the fit's relative error
    ``max |K - K_fit| / max |K|`` on the samples, and the order (real states)."""

    poles: np.ndarray
    residues: np.ndarray
    rel_error: float
    order: int


def _basis(poles, t):
    """Real basis (T, 2r') of the poles: Re, Im of exp(lambda t) (Im part only if complex)."""
    E = np.exp(np.outer(t, poles))
    cols = [E.real]
    cx = np.abs(poles.imag) > 0.0
    cols.append(-E.imag[:, cx])
    return np.concatenate(cols, axis=1), cx


def _residues(poles, t, Y):
    """Least-squares complex residues (S, r) of the signals Y (T, S) on the poles."""
    Phi, cx = _basis(poles, t)
    coef, *_ = np.linalg.lstsq(Phi, Y, rcond=None)
    r = poles.size
    C = coef[:r].T.astype(complex)
    C[:, cx] += 1j * coef[r:].T
    fit = Phi @ coef
    return C, fit


def fit_state_space(t: np.ndarray, Y: np.ndarray, *, rtol: float = FIT_RTOL,
                    max_order: int = MAX_ORDER, rows: int = 24) -> StateSpaceFit:
    """Common-pole realisation of the kernels Y (T, S) sampled at uniform t (T,) s.

    ERA: the Hankel matrices ``H_s[i, j] = Y[i + j + 1, s]`` stacked over the signals,
    its SVD (by the Gram matrix) truncated to order r, ``A_d = S^-1/2 U^T H' V S^-1/2``
    (singular values below 1e-7 of the largest end the search) with H' shifted by one
    sample; the eigenvalues of A_d are ``exp(lambda dt)``. Unstable poles are reflected
    (``Re lambda -> -|Re lambda|``). The order grows (2, 4, ...) until the residue fit
    reaches rtol or max_order; the best fit is returned.
    """
    dt = float(t[1] - t[0])
    T, S = Y.shape
    scale = float(np.max(np.abs(Y))) or 1.0
    Yn = Y / scale
    cols = T - rows - 1
    if cols < 4:
        raise ConfigError(f'kernel samples too short for the fit: {T} samples, need > {rows + 5}')
    idx = np.arange(rows)[:, None] + np.arange(cols)[None, :]
    H0 = Yn[1 + idx].transpose(2, 0, 1).reshape(S * rows, cols)
    H1 = Yn[2 + idx].transpose(2, 0, 1).reshape(S * rows, cols)
    # SVD of H0 through its Gram matrix (cols x cols; H0 is tall): H0 = U S V^T,
    # U^T H1 = S^-1 V^T (H0^T H1)
    ev, V = np.linalg.eigh(H0.T @ H0)
    order = np.argsort(ev)[::-1]
    sv = np.sqrt(np.maximum(ev[order], 0.0))
    V = V[:, order]
    M01 = H0.T @ H1
    best = None
    for r in range(2, min(max_order, sv.size) + 1, 2):
        if sv[r - 1] <= 1e-7 * sv[0]:
            break
        si = 1.0 / np.sqrt(sv[:r])
        Ad = (si[:, None] ** 3 * (V[:, :r].T @ M01 @ V[:, :r])) * si[None, :]
        mu = np.linalg.eigvals(Ad)
        lam = np.log(mu.astype(complex)) / dt
        lam = -np.abs(lam.real) + 1j * lam.imag
        keep = lam.imag >= 0.0
        # one pole per conjugate pair; real poles once
        poles = np.unique(np.round(lam[keep], 12))
        C, fit = _residues(poles, t, Yn)
        err = float(np.max(np.abs(fit - Yn)))
        cand = StateSpaceFit(poles, C * scale, err, int(np.sum(np.where(
            np.abs(poles.imag) > 0, 2, 1))))
        if best is None or err < best.rel_error:
            best = cand
        if err <= rtol:
            break
    return best


def frequency_residues(poles: np.ndarray, omega: np.ndarray, dA: np.ndarray, B: np.ndarray):
    """Residues (S, r) complex on fixed poles by linear least squares against the database:
    ``B_s(w) = Re sum_p C_sp (-lambda_p)/(lambda_p^2 + w^2)`` and
    ``A_s(w) - A_inf,s = -Re sum_p C_sp / (lambda_p^2 + w^2)`` at the frequencies omega (K,),
    dA and B (K, S); the A rows are weighted by max|B| / max|dA| so both count alike."""
    w2 = (np.asarray(omega, float) ** 2)[:, None]
    den = poles[None, :] ** 2 + w2
    zb = -poles[None, :] / den
    za = -1.0 / den
    wa = (np.max(np.abs(B)) or 1.0) / (np.max(np.abs(dA)) or 1.0)
    cx = np.abs(poles.imag) > 0.0
    Z = np.concatenate([zb, wa * za], axis=0)
    Phi = np.concatenate([Z.real, -Z.imag[:, cx]], axis=1)
    Y = np.concatenate([B, wa * dA], axis=0)
    coef, *_ = np.linalg.lstsq(Phi, Y, rcond=None)
    r = poles.size
    C = coef[:r].T.astype(complex)
    C[:, cx] += 1j * coef[r:].T
    return C


def realised_frequency_response(poles: np.ndarray, C: np.ndarray, omega: np.ndarray):
    """(A(w) - A_inf, B(w)) (W, ...) of ``K(t) = Re sum_p C[..., p] e^(lambda_p t)``:
    ``int_0^inf e^(lambda t) cos(w t) dt = -lambda / (lambda^2 + w^2)``, ``... sin = w / (...)``."""
    w = np.asarray(omega, float)[:, None]
    den = poles[None, :] ** 2 + w ** 2
    cosk = -poles[None, :] / den
    sink = w / den
    B = np.real(np.tensordot(cosk, C, axes=([1], [-1])))
    dA = -np.real(np.tensordot(sink, C, axes=([1], [-1]))) / np.asarray(omega, float).reshape(
        (-1,) + (1,) * (C.ndim - 1))
    return dA, B


@dataclass
class Radiation:
    """The bridge's memory force realisation (SI), immutable after construction.

    N pontoons, coupling range R (pontoons): ``blocks`` (N, 2R+1, 2, 2, r) complex, block
    ``[i, d]`` the residues of the 2x2 kernel of pontoon i's DOFs on pontoon ``i + d - R``'s
    (zero outside the bridge or the range); poles (r,). A_inf (2N, 2N) kg.., symmetric PD.
    fit_error: the ERA fit's max |K - K_fit| / max |K|; db_error: the realisation's
    max |B_fit - B| / max |B| or max |dA_fit - dA| / max |dA| (the larger) against the
    database at its frequencies; passivity: the least eigenvalue of B_fit(w) relative to
    its largest over 0.01 rad/s .. 10 w_K (>= -PASSIVITY_LIMIT, else refused).
    The radiation state z (2N, r) complex: ``z_jp' = lambda_p z_jp + u_j``, u the DOF
    velocities; force ``F_i = -Re sum_jp C_ijp z_jp``.
    """

    n_pontoons: int
    coupling_range: int
    poles: np.ndarray
    blocks: np.ndarray
    A_inf: np.ndarray
    fit_error: float
    db_error: float = float('nan')
    passivity: float = float('nan')
    _disc: dict = field(default_factory=dict, repr=False, compare=False)
    _dense: list = field(default_factory=list, repr=False, compare=False)

    @property
    def n_states(self) -> int:
        return self.poles.size

    def dense_residues(self) -> np.ndarray:
        """C (2N, 2N, r) complex, the blocks laid out densely (the reference engine's form)."""
        if self._dense:
            return self._dense[0]
        N, R, r = self.n_pontoons, self.coupling_range, self.poles.size
        C = np.zeros((N, 2, N, 2, r), complex)
        for i in range(N):
            for d in range(2 * R + 1):
                j = i + d - R
                if 0 <= j < N:
                    C[i, :, j, :, :] = self.blocks[i, d]
        C = C.reshape(2 * N, 2 * N, r)
        self._dense.append(C)
        return C

    def discrete(self, dt: float):
        """Zero-order-hold coefficients for step dt (s): ``(e (r,), g (r,), D0 (2N, 2N))``:
        ``z(t+dt) = e z + g u``, ``e = exp(lambda dt)``, ``g = (e - 1)/lambda``; the step-mean
        force is ``-(1/dt) Re C (g z + h u)``, ``h = (g - dt)/lambda``, so ``D0 = Re C h``
        (kg..) is the implicit part that joins A_inf (docs/physics.md section 10)."""
        hit = self._disc.get(dt)
        if hit is not None:
            return hit
        lam = self.poles
        e = np.exp(lam * dt)
        small = np.abs(lam * dt) < 1e-6
        with np.errstate(divide='ignore', invalid='ignore'):
            g = np.where(small, dt * (1 + lam * dt / 2), (e - 1.0) / lam)
            h = np.where(small, dt * dt / 2 * (1 + lam * dt / 3), (g - dt) / lam)
        band = np.real(self.blocks @ h)                            # (N, 2R+1, 2, 2)
        N, R = self.n_pontoons, self.coupling_range
        D0 = np.zeros((N, 2, N, 2))                # from the band: no dense residues (2N, 2N, r)
        for i in range(N):
            lo, hi = max(0, i - R), min(N - 1, i + R)
            D0[i, :, lo:hi + 1, :] = band[i, lo - i + R:hi - i + R + 1].transpose(1, 0, 2)
        D0 = D0.reshape(2 * N, 2 * N)
        out = (e, g, h, D0, band)
        self._disc[dt] = out
        return out

    def step_force(self, z: np.ndarray, dt: float) -> np.ndarray:
        """Explicit part of the step-mean memory force (2N,) N, N m: ``-(1/dt) Re C g z``."""
        g = self.discrete(dt)[1]
        return -np.real(np.einsum('ijp,jp->i', self.dense_residues(), g[None, :] * z)) / dt

    def advance(self, z: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        """The radiation state after a step with DOF velocities u (2N,) held: (2N, r)."""
        e, g, *_ = self.discrete(dt)
        return e[None, :] * z + g[None, :] * u[:, None]

    def zero_state(self) -> np.ndarray:
        return np.zeros((2 * self.n_pontoons, self.poles.size), complex)


def _sample_kernels(db):
    t = np.arange(0.0, KERNEL_T_S + 0.5 * KERNEL_DT_S, KERNEL_DT_S)
    return t, retardation_kernels(db.omega, db.radiation_damping, t)


def _extend(A, N, R):
    """Map a (N0, 2, N0, 2, ...) pontoon-pair array onto N pontoons within range R: the
    pair (i, j) of the long bridge takes the database pair at the same distance |i - j|
    placed as it is relative to its nearer bridge end, as far as the database allows (an
    interior pair lands in the middle of the database); then symmetrised over
    (i, a) <-> (j, b)."""
    N0 = A.shape[0]
    tail_shape = A.shape[4:]
    out = np.zeros((N, 2, 2 * R + 1, 2) + tail_shape, A.dtype)
    for i in range(N):
        for d in range(-R, R + 1):
            j = i + d
            if not 0 <= j < N:
                continue
            lo, span = min(i, j), abs(d)
            room = N0 - 1 - span                       # free places for the pair in the db
            left, right = lo, N - 1 - (lo + span)
            lo_db = min(left, room // 2) if left <= right else room - min(right, room - room // 2)
            ip, jp = (lo_db, lo_db + span) if d >= 0 else (lo_db + span, lo_db)
            out[i, :, d + R, :] = A[ip, :, jp, :]
    # symmetrise: block (i, d) and block (i + d, -d) transposed
    sym = out.copy()
    for i in range(N):
        for d in range(-R, R + 1):
            j = i + d
            if 0 <= j < N:
                sym[i, :, d + R, :] = 0.5 * (out[i, :, d + R, :]
                                             + np.swapaxes(out[j, :, -d + R, :], 0, 1))
    return sym


def build_radiation(db, n_pontoons: int, coupling_range: int | None = None) -> Radiation:
    """The realisation on ``n_pontoons`` from a validated database (N0 <= N pontoons).

    Kernels from B(omega), one common-pole fit of every distinct kernel, blocks within
    ``coupling_range`` (default: every distance the database has, N0 - 1); a longer bridge
    gets the database's rows by :func:`_extend` (translation invariance along the chain).

    The fit runs with one BLAS thread (threadpoolctl): its matrices are small (the Gram
    matrix of the Hankel rows, ~1000 x 1000), so threads gain little alone, and with two
    processes starting at once on two cores OpenBLAS's busy-waiting threads made it 7x
    slower than one thread (benchmarks/README.md, bench_bem_startup.py). Same arithmetic
    either way up to BLAS's summation order (test_radiation checks the realisation).
    """
    with threadpool_limits(limits=1, user_api='blas'):
        return _build_radiation(db, n_pontoons, coupling_range)


def _build_radiation(db, n_pontoons: int, coupling_range: int | None) -> Radiation:
    N0 = db.n_pontoons
    R = N0 - 1 if coupling_range is None else int(coupling_range)
    if not 0 <= R <= N0 - 1:
        raise ConfigError(f'hydro.coupling_range must be between 0 and {N0 - 1} pontoons (the '
                          f'database has {N0}), got {coupling_range!r}')
    t, K = _sample_kernels(db)
    m = 2 * N0
    iu = np.triu_indices(m)
    fit = fit_state_space(t, K[:, iu[0], iu[1]])
    r = fit.poles.size
    # residues of the database itself (A and B at its frequencies) on the ERA poles,
    # kept when they are passive (B_fit PSD to PASSIVITY_RTOL) and reproduce the database
    # better than the time-domain ones
    dA_db = (db.added_mass - db.added_mass_inf[None])[:, iu[0], iu[1]]
    B_db = db.radiation_damping[:, iu[0], iu[1]]
    w_chk = np.geomspace(1e-2, 10.0 * db.omega[-1], 200)
    ranked = []
    for k, cand in enumerate((fit.residues, frequency_residues(fit.poles, db.omega, dA_db, B_db))):
        dA, B = realised_frequency_response(fit.poles, cand, db.omega)
        err = max(np.abs(B - B_db).max() / (np.abs(B_db).max() or 1.0),
                  np.abs(dA - dA_db).max() / (np.abs(dA_db).max() or 1.0))
        Cf = np.zeros((m, m, r), complex)
        Cf[iu[0], iu[1]] = cand
        Cf[iu[1], iu[0]] = cand
        ev = np.linalg.eigvalsh(realised_frequency_response(fit.poles, Cf, w_chk)[1])
        worst = float(ev[:, 0].min() / (ev[:, -1].max() or 1.0))
        ranked.append((worst < -PASSIVITY_LIMIT, worst < -PASSIVITY_RTOL, err, k, cand, worst))
    ranked.sort(key=lambda x: x[:4])
    *_, best_err, _, res, worst = ranked[0]
    if worst < -PASSIVITY_LIMIT:
        raise ConfigError(f'hydro.database {getattr(db, "path", "")}: its radiation damping has no '
                          f'passive realisation (least eigenvalue of B_fit {worst:.3g} of the '
                          f'largest, limit {-PASSIVITY_LIMIT:g}; fit error {best_err:.3g} '
                          f'of the database): the memory force could add energy; check the '
                          f'database (irregular frequencies, quadrature) or its frequency range')
    C = np.zeros((m, m, r), complex)
    C[iu[0], iu[1]] = res
    C[iu[1], iu[0]] = res
    C4 = C.reshape(N0, 2, N0, 2, r)
    A4 = db.added_mass_inf.reshape(N0, 2, N0, 2)
    if n_pontoons == N0 and R == N0 - 1:
        blocks = np.zeros((N0, 2 * R + 1, 2, 2, r), complex)
        for i in range(N0):
            for d in range(-R, R + 1):
                if 0 <= i + d < N0:
                    blocks[i, d + R] = C4[i, :, i + d, :]
        A_inf = db.added_mass_inf.copy()
    else:
        blocks = np.ascontiguousarray(_extend(C4, n_pontoons, R).transpose(0, 2, 1, 3, 4))
        Ab = _extend(A4, n_pontoons, R)
        A_inf = np.zeros((n_pontoons, 2, n_pontoons, 2))
        for i in range(n_pontoons):
            for d in range(-R, R + 1):
                if 0 <= i + d < n_pontoons:
                    A_inf[i, :, i + d, :] = Ab[i, :, d + R, :]
        A_inf = A_inf.reshape(2 * n_pontoons, 2 * n_pontoons)
    lo = np.linalg.eigvalsh(A_inf)[0] if n_pontoons <= 2000 else 1.0
    if lo <= 0.0:
        raise ConfigError(f'hydro.coupling_range = {R}: the extended added_mass_inf is not '
                          f'positive definite (least eigenvalue {lo:.3g} kg); use a longer '
                          f'database or another range')
    return Radiation(n_pontoons, R, fit.poles, blocks, A_inf, fit.rel_error, float(best_err),
                     worst)


def convolution_weights(K: np.ndarray, dt: float) -> np.ndarray:
    """Step-mean weights W (H, m, m) of the direct convolution from K (H+1, m, m) sampled at
    ``k dt``, K linear between samples: the force averaged over step n+1 for velocities
    u_m held over steps m is ``-(1/dt) sum_k W[k] u_(n+1-k)``, ``W[k] = int int K`` over the
    two steps (``dt^2 (K_(k-1) + 4 K_k + K_(k+1)) / 6``, ``dt^2 (2 K_0 + K_1) / 6`` at k = 0)."""
    W = np.empty((K.shape[0] - 1,) + K.shape[1:])
    W[0] = dt * dt * (2 * K[0] + K[1]) / 6.0
    W[1:] = dt * dt * (K[:-2] + 4 * K[1:-1] + K[2:]) / 6.0
    return W


def convolve(W: np.ndarray, history: np.ndarray, dt: float) -> np.ndarray:
    """Step-mean memory force (m,) for the velocity history (H', m), newest last (the
    current step's velocity included): ``-(1/dt) sum_k W[k] u_(-1-k)``."""
    H = min(W.shape[0], history.shape[0])
    return -np.einsum('kij,kj->i', W[:H], history[::-1][:H]) / dt


def known_system_database(n_pontoons: int = 3, *, omega=None, length_m: float = 6.7,
                          width_m: float = 8.1, draft_m: float = 0.0978, rho: float = 1025.0,
                          seed: int = 0, coupled: bool = True):
    """A database (dict of npz arrays) of a known passive system, for tests and benchmarks.

    ``K(t) = sum_p M_p (1/b_p) d/dt (exp(-a_p t) sin(b_p t))`` with ``M_p = T(rho_p) (x) S_p``
    (T the Kac-Murdock-Szego Toeplitz matrix rho^|i-j| over pontoons, PD; S_p a 2x2 PSD
    heave/pitch matrix): translation invariant, with closed forms
    ``B = sum M_p (w / 2b) (L(w - b) - L(w + b))`` >= 0, ``L(x) = a / (a^2 + x^2)``, B(0) = 0
    and B ~ w^-2 as in deep water, and
    ``A = A_inf + sum M_p ((b + w)/(a^2 + (b + w)^2) + (b - w)/(a^2 + (b - w)^2)) / 2b``.
    ``coupled=False``: S_p diagonal (heave and pitch uncoupled, as a single symmetric hull).
    """
    rng = np.random.default_rng(seed)
    omega = np.arange(0.05, 40.0001, 0.05) if omega is None else np.asarray(omega, float)
    N = n_pontoons
    d = np.abs(np.subtract.outer(np.arange(N), np.arange(N)))
    mass = rho * length_m * width_m * draft_m
    terms = []
    for a, b, rho_p, amp in ((0.8, 3.0, 0.45, 1.0), (1.6, 5.5, -0.3, 0.6), (0.5, 1.5, 0.6, 0.4)):
        R = rng.standard_normal((2, 2)) * np.array([1.0, length_m / 3.0])
        S = amp * (R @ R.T + np.diag([1.0, length_m ** 2 / 12.0])) * mass
        if not coupled:
            S = np.diag(np.diag(S))
        terms.append((a, b, np.kron(rho_p ** d, S)))
    Sa = np.diag([2.5 * mass, 2.5 * mass * length_m ** 2 / 12.0])
    A_inf = np.kron(0.3 ** d, Sa)
    w = omega[:, None, None]
    B = np.zeros((omega.size, 2 * N, 2 * N))
    A = np.repeat(A_inf[None], omega.size, axis=0)
    for a, b, M in terms:
        B += w / (2 * b) * (a / (a * a + (w - b) ** 2) - a / (a * a + (w + b) ** 2)) * M
        A += ((b + w) / (a * a + (b + w) ** 2) + (b - w) / (a * a + (b - w) ** 2)) * M / (2 * b)
    return {
        'omega': omega, 'added_mass': A, 'radiation_damping': B, 'added_mass_inf': A_inf,
        'depth_m': np.array(np.inf), 'rho_kg_m3': np.array(rho), 'g_m_s2': np.array(9.81),
        'n_pontoons': np.array(N), 'pontoon_length_m': np.array(length_m),
        'pontoon_width_m': np.array(width_m), 'draft_m': np.array(draft_m),
        'x_centres_m': (np.arange(N) + 0.5) * length_m, 'panel_size_m': np.array(0.0),
        'n_panels': np.array(0), 'config_hash': np.array('known-system'),
        'capytaine_version': np.array('none'), 'repair': np.array('none'),
        '_kernel_terms': np.array([[a, b] for a, b, _ in terms]),
        '_kernel_M': np.stack([M for *_, M in terms]),
    }


def known_kernel(db: dict, t: np.ndarray) -> np.ndarray:
    """The exact K(t) (T, m, m) of :func:`known_system_database`."""
    ab = db['_kernel_terms']
    M = db['_kernel_M']
    t = np.asarray(t, float)[:, None, None]
    return sum(Mp * np.exp(-a * t) * (np.cos(b * t) - a / b * np.sin(b * t))
               for (a, b), Mp in zip(ab, M))
