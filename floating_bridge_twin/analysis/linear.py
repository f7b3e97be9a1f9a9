"""Linear analysis about the unloaded equilibrium (docs/physics.md section 7).

``Mq ddq + Cd dq + K q = 0`` about the unloaded static equilibrium (no vehicle):

- ``Mq`` from :func:`dynamics.mass_matrix` (rigid + added mass and inertia; under
  ``hydro.model: bem`` rigid + ``G^T A_inf G``, docs/physics.md section 10; with
  A(omega) and B(omega) at each mode's own frequency in
  :mod:`floating_bridge_twin.analysis.linear_bem`, ``frequency_dependent`` in
  :func:`analyse`);
- ``K = -d(Q - C)/dq`` and ``Cd = -d(Q - C)/d(dq)`` by central finite differences of
  the generalised forces of :func:`dynamics.assemble` (buoyancy, gravity, end
  supports, damping), so the linear model is the twin's own, not a re-derivation;
  at the equilibrium every pontoon floats at its draft inside (0, D), where the
  nonlinear buoyancy is smooth.

Two hinge states:

- ``free_hinges``: all n = N + 1 coordinates (the play is open: no hinge moment);
- ``locked_hinges``: every hinge at a stop moves nothing relative to its
  neighbour, i.e. ``a2..aN`` are removed and the bridge is **one rigid body**
  with heave z1 and pitch th1 (2 modes). The twin's pontoons and stops are rigid,
  so a locked stretch is a beam of infinite bending stiffness: its deflection-wave
  speed ``(4 k EI / m'^2)^(1/4)`` is infinite and is not reported.

Undamped periods ``2 pi / omega`` (descending) come from the symmetric-definite
problem ``K v = omega^2 Mq v``; damped ones from the eigenvalues of the first-order
system (``2 pi / |Im lambda|`` of the oscillatory pairs, descending, with their
damping ratios ``-Re lambda / |lambda|``). Mode shapes are node displacements
(N+1 per mode, m per unit modal amplitude, largest |value| scaled to +1).

Deflection waves of the free-hinge chain: the dispersion formula of section 7

    omega^2 = (l^2 cos^2(kappa l/2) k_z + 4 sin^2(kappa l/2) k_th)
            / (l^2 cos^2(kappa l/2) m   + 4 sin^2(kappa l/2) I)

(m = m_s + dm, I = I_c + dI) and, from the eigen-solution, each mode's wave number
``kappa = pi * (half-waves of its node shape) / (N l)`` (:func:`half_waves`). The phase speed ``omega/kappa``
is least at the zone edge ``kappa = pi/l``; that least phase speed is the speed a
moving load must reach to run with a free deflection wave (the "critical" speed
of the source's wave accumulation) and is the reported ``wave_speed_m_s``
(eigen-solution; the formula's value beside it). Group speeds ``d omega / d kappa``
come from both too (between eigen-modes of consecutive wave numbers, and by
differentiating the formula).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import eig, eigh

from floating_bridge_twin.analysis.linear_bem import frequency_dependent
from floating_bridge_twin.analysis.linear_model import LinearModel, half_waves, linearise
from floating_bridge_twin.core.errors import InputError

__all__ = ['LinearModel', 'linearise', 'ModalResult', 'modes', 'dispersion_omega', 'half_waves',
           'phase_speed', 'group_speed', 'analyse', 'speed_ratio']


@dataclass(frozen=True)
class ModalResult:
    """Modal data of one hinge state; periods in s (descending), shapes (modes, N+1)."""

    periods_s: np.ndarray
    omega_rad_s: np.ndarray
    mode_shapes: np.ndarray
    damped_periods_s: np.ndarray
    damping_ratios: np.ndarray
    wave_numbers_rad_m: np.ndarray | None = None

    def to_dict(self) -> dict:
        d = {'periods_s': self.periods_s.tolist(),
             'frequencies_hz': (self.omega_rad_s / (2 * math.pi)).tolist(),
             'mode_shapes': np.round(self.mode_shapes, 6).tolist(),
             'damped_periods_s': self.damped_periods_s.tolist(),
             'damping_ratios': self.damping_ratios.tolist()}
        if self.wave_numbers_rad_m is not None:
            d['wave_numbers_rad_m'] = self.wave_numbers_rad_m.tolist()
        return d


def _normalise(shapes: np.ndarray) -> np.ndarray:
    out = shapes.copy()
    for r in out:
        j = int(np.argmax(np.abs(r)))
        if r[j] != 0.0:
            r /= r[j]
    return out


def modes(lin: LinearModel, T: np.ndarray | None = None, pontoon_length_m: float = 1.0,
          n_pontoons: int | None = None) -> ModalResult:
    """Eigen-solution of the linear model reduced by q = T r (T (n, r); None = all free)."""
    T = np.eye(lin.M.shape[0]) if T is None else T
    M, C, K = (T.T @ A @ T for A in (lin.M, lin.C, lin.K))
    w2, V = eigh(K, M)
    if np.any(w2 <= 0.0):
        raise InputError(f'the equilibrium is not stable: omega^2 = {w2.min():.3g} rad^2/s^2 '
                         '(a mode without restoring force)')
    order = np.argsort(w2)                   # ascending omega = descending period
    w = np.sqrt(w2[order])
    shapes = _normalise((lin.Phi @ T @ V[:, order]).T)
    r = M.shape[0]
    A = np.block([[np.zeros((r, r)), np.eye(r)],
                  [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    lam = eig(A, right=False)
    osc = lam[lam.imag > 1e-9]
    osc = osc[np.argsort(np.abs(osc.imag))]
    dper = 2 * math.pi / np.abs(osc.imag)
    zeta = -osc.real / np.abs(osc)
    kappa = None
    if n_pontoons is not None:
        kappa = math.pi * half_waves(shapes) / (n_pontoons * pontoon_length_m)
    return ModalResult(2 * math.pi / w, w, shapes, dper, zeta, kappa)


def _chain_constants(model):
    m = model.pontoon_mass + model.added_mass
    I = model.pitch_inertia + model.added_pitch_inertia
    return model.pontoon_length, model.heave_stiffness, model.pitch_stiffness, m, I


def dispersion_omega(model, kappa_rad_m) -> np.ndarray:
    """omega (rad/s) of the infinite free-hinge chain at wave numbers kappa (rad/m)."""
    l, kz, kt, m, I = _chain_constants(model)
    c2 = np.cos(0.5 * np.asarray(kappa_rad_m, float) * l) ** 2
    s2 = 1.0 - c2
    return np.sqrt((l * l * c2 * kz + 4 * s2 * kt) / (l * l * c2 * m + 4 * s2 * I))


def phase_speed(model, kappa_rad_m) -> np.ndarray:
    """omega / kappa (m/s) from the dispersion formula."""
    k = np.asarray(kappa_rad_m, float)
    return dispersion_omega(model, k) / k


def group_speed(model, kappa_rad_m, h: float = 1e-6) -> np.ndarray:
    """d omega / d kappa (m/s) from the dispersion formula (central difference)."""
    k = np.asarray(kappa_rad_m, float)
    return (dispersion_omega(model, k + h) - dispersion_omega(model, k - h)) / (2 * h)


def analyse(model) -> dict:
    """Everything ``floating-bridge-twin modes`` prints (SI units, JSON-ready)."""
    lin = linearise(model)
    n = lin.M.shape[0]
    N, l = model.pontoons, model.pontoon_length
    free = modes(lin, None, l, N)
    locked = modes(lin, np.eye(n)[:, :2], l, None)
    k = free.wave_numbers_rad_m
    wave = k > 0
    c_eig = free.omega_rad_s[wave] / k[wave]
    # group speed from the eigen-solution: d omega / d kappa between chain modes of
    # consecutive wave numbers. The chain branch is the spectrum below its first gap
    # of more than 1.5x (stiff end supports add modes far above it); one mode per kappa.
    w_all = free.omega_rad_s
    gap = np.flatnonzero(w_all[1:] / w_all[:-1] > 1.5)
    chain = np.arange(w_all.size) <= (gap[0] if gap.size else w_all.size)
    kk_u = np.unique(k[chain])
    w_u = np.array([w_all[chain & (k == x)].min() for x in kk_u])
    cg_eig = np.diff(w_u) / np.diff(kk_u) if kk_u.size > 1 else np.zeros(0)
    kk = np.linspace(1e-3, math.pi / l, 2001)
    cg = group_speed(model, kk)
    edge = math.pi / l
    out = {
        'free_hinges': free.to_dict(),
        'locked_hinges': locked.to_dict(),
        'wave_speed_m_s': float(np.min(c_eig)) if c_eig.size else None,
        'wave_speed_dispersion_m_s': float(phase_speed(model, edge)),
        'max_group_speed_dispersion_m_s': float(np.max(cg)),
        'max_group_speed_m_s': float(np.max(cg_eig)) if cg_eig.size else None,
        'band_rad_s': [float(dispersion_omega(model, 0.0)), float(dispersion_omega(model, edge))],
        'locked_wave_speed_m_s': None,
        'hydro_model': model.hydro_model,
        'notes': {
            'wave_speed_m_s': 'least phase speed omega/kappa over the free-hinge modes '
                              '(kappa from the half-waves of each mode shape); a moving load at this '
                              'speed runs with a free deflection wave',
            'locked_hinges': 'a2..aN removed: the whole bridge as one rigid body (heave, '
                             'pitch); rigid pontoons and stops give a beam of infinite '
                             'bending stiffness, so no finite locked wave speed',
        },
    }
    if model.hydro_model == 'bem':
        # the periods above carry A_inf; these, A(omega) and B(omega) at each mode's own
        # frequency (analysis/linear_bem.py)
        out['frequency_dependent'] = frequency_dependent(model, lin)
        out['notes']['frequency_dependent'] = out['frequency_dependent']['method']
        out['notes']['wave_speed_m_s'] += ('; under hydro.model: bem with A_inf in the mass '
                                           'matrix (frequency_dependent: with A(omega))')
    return out


def speed_ratio(speed_m_s: float, wave_speed_m_s: float | None) -> float:
    """Vehicle speed over the deflection-wave speed (1); nan when unknown."""
    if wave_speed_m_s is None or not wave_speed_m_s > 0 or not math.isfinite(speed_m_s):
        return math.nan
    return abs(speed_m_s) / wave_speed_m_s
