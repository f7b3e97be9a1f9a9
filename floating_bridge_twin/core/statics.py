"""An independent static solve: force and moment balance of every pontoon.

This is the reference that the dynamic twin is checked against (docs/physics.md section 9).
It shares nothing with the generalised-coordinate formulation: unknowns are the
left end's height, the absolute pitch of every pontoon, the shear force at every
interior hinge and the moment at every hinge held at a stop; equations are, for
each pontoon, vertical force balance and moment balance about its left node,
plus per hinge either "no moment" (inside the play) or "angle at the stop".
Buoyancy is integrated on a fine trapezoid grid of the clamped immersion.
The hinge states are found by an active-set loop: a hinge opened past its play
is locked there; a locked hinge whose moment pulls away from the stop is released.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import root

from floating_bridge_twin.core.errors import NumericalError

__all__ = ['StaticSolution', 'static_equilibrium']

G = 9.81


@dataclass(frozen=True)
class StaticSolution:
    """node_z (N+1,) m node heights; theta (N,) rad pitches; hinge_angle (N-1,) rad;
    side (N-1,) int8 stops (+1/-1/0); shear (N-1,) N; moment (N-1,) N m."""

    node_z: np.ndarray
    theta: np.ndarray
    hinge_angle: np.ndarray
    side: np.ndarray
    shear: np.ndarray
    moment: np.ndarray


def _geometry(model, z0, theta):
    l = model.pontoon_length
    x = np.concatenate([[0.0], np.cumsum(l * np.cos(theta))])
    z = np.concatenate([[z0], z0 + np.cumsum(-l * np.sin(theta))])
    return x, z


def _pontoon_loads(model, x, z, theta, vehicle_x, vehicle_mass, grid):
    """Per pontoon: total upward applied force (N) and its moment about the left node (N m)."""
    N = model.pontoons
    l, D, hh = model.pontoon_length, model.pontoon_depth, model.hinge_height
    s = np.linspace(0.0, l, grid)
    c, sn = np.cos(theta)[:, None], np.sin(theta)[:, None]
    keel_x = x[:-1, None] + c * s - sn * hh
    keel_z = z[:-1, None] - sn * s - c * hh
    d = -keel_z
    if model.buoyancy == 'nonlinear':
        d = np.clip(d, 0.0, D)
    f = model.water_density * G * model.pontoon_width * d
    F = np.trapezoid(f, s, axis=1)
    Mom = np.trapezoid(-(keel_x - x[:-1, None]) * f, s, axis=1)
    # weight at the centroid
    cx = model.centroid_in_pontoon[0]
    cz = model.centroid_in_pontoon[2]
    xc = x[:-1] + np.cos(theta) * cx + np.sin(theta) * cz
    W = model.pontoon_mass * G
    F = F - W
    Mom = Mom + (xc - x[:-1]) * W
    # vehicle (the static load of either vehicle model)
    if vehicle_mass > 0.0:
        lv = model.vehicle_footprint
        if lv > 0.0:
            xs = np.linspace(vehicle_x - lv / 2, vehicle_x + lv / 2, 2001)
            w = np.full(xs.shape, vehicle_mass * G / (xs.size - 1))
            w[0] *= 0.5
            w[-1] *= 0.5
        else:
            xs, w = np.array([vehicle_x]), np.array([vehicle_mass * G])
        inside = (xs >= 0.0) & (xs <= N * l)
        xs, w = xs[inside], w[inside]
        k = np.minimum((xs // l).astype(int), N - 1)
        sv = xs - k * l
        e = model.deck_z_in_pontoon
        xw = x[k] + np.cos(theta[k]) * sv + np.sin(theta[k]) * e
        np.add.at(F, k, -w)
        np.add.at(Mom, k, (xw - x[k]) * w)
    # end springs relative to the unloaded node height
    z_eq = model.hinge_height - model.draft
    (kl, _), (kr, _) = model.end_constants()
    F[0] += -kl * (z[0] - z_eq)
    F[-1] += -kr * (z[-1] - z_eq)
    Mom[-1] += -(x[-1] - x[-2]) * (-kr * (z[-1] - z_eq))
    return F, Mom


def static_equilibrium(model, vehicle_x: float | None = None, vehicle_mass: float | None = None,
                       *, grid: int = 4001, max_rounds: int = 60) -> StaticSolution:
    """Static equilibrium with the vehicle parked at deck abscissa vehicle_x (m)."""
    N = model.pontoons
    vx = model.vehicle_start_x if vehicle_x is None else vehicle_x
    vm = model.vehicle_mass if vehicle_mass is None else vehicle_mass
    alpha0 = model.hinge_play
    side = np.zeros(N - 1, dtype=np.int8)
    scale = model.pontoon_mass * G
    l = model.pontoon_length

    def residual(u, side, vm):
        z0 = u[0]
        theta = u[1:N + 1]
        V = np.concatenate([[0.0], u[N + 1:2 * N] * scale, [0.0]])
        m = np.concatenate([[0.0], u[2 * N:3 * N - 1] * scale * l, [0.0]])
        x, z = _geometry(model, z0, theta)
        F, Mom = _pontoon_loads(model, x, z, theta, vx, vm, grid)
        dx = x[1:] - x[:-1]
        r_f = F + V[:-1] - V[1:]
        r_m = Mom + m[:-1] - m[1:] + dx * V[1:]
        a = theta[1:] - theta[:-1]
        r_h = np.where(side == 0, m[1:-1] / (scale * l), a - side * (alpha0 or 0.0))
        return np.concatenate([r_f / scale, r_m / (scale * l), r_h])

    def solve_at(u, side, vm):
        for _ in range(max_rounds):
            sol = root(residual, u, args=(side, vm), method='hybr', options={'xtol': 1e-13})
            if not sol.success or np.max(np.abs(sol.fun)) > 1e-8:
                sol = root(residual, sol.x, args=(side, vm), method='lm', options={'xtol': 1e-14})
                if np.max(np.abs(sol.fun)) > 1e-7:
                    sol = root(residual, u0, args=(side, vm), method='hybr', options={'xtol': 1e-13})
                if np.max(np.abs(sol.fun)) > 1e-7:
                    raise NumericalError(f'static solve did not converge: {sol.message}')
            u = sol.x
            theta = u[1:N + 1]
            a = theta[1:] - theta[:-1]
            m = u[2 * N:3 * N - 1]
            if alpha0 is None:
                break
            new = side.copy()
            over = (side == 0) & (np.abs(a) > alpha0 + 1e-12)
            new[over] = np.sign(a[over]).astype(np.int8)
            # contact moment on the right pontoon: at the upper stop it must be <= 0
            pull = (side != 0) & (side * m > 1e-12)
            new[pull] = 0
            if np.array_equal(new, side):
                break
            if over.any():     # lock the worst first, release all pulling
                worst = np.argmax(np.where(over, np.abs(a), -1.0))
                new = side.copy()
                new[pull] = 0
                new[worst] = np.sign(a[worst])
            side = new
        else:
            raise NumericalError('static hinge active set did not settle')
        return u, side

    u0 = np.zeros(3 * N - 1)
    u0[0] = model.hinge_height - model.draft
    u = u0.copy()
    # continuation in the vehicle's mass: robust through hinge locking and immersion
    fractions = [1.0] if vm <= 0.0 else list(np.linspace(0.0, 1.0, 9)[1:])
    for frac in fractions:
        u, side = solve_at(u, side, vm * frac)
    theta = u[1:N + 1]
    a = theta[1:] - theta[:-1]
    m = u[2 * N:3 * N - 1]
    x, z = _geometry(model, u[0], theta)
    return StaticSolution(z, theta, a, side, u[N + 1:2 * N] * scale, m * scale * l)
