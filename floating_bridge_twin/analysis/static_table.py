"""The quasi-static response: what a parked vehicle does to the deck, tabled per bridge.

A vehicle of mass m (kg) parked at deck abscissa x (m) bends the bridge: the
hinges it loads close onto their stops and lever the deck ahead of it up (about
3 cm at 50 t on the reference bridge, before anything moves). Speed does not
change that part; what speed adds is the **dynamic excess** (dynamic minus static,
:mod:`floating_bridge_twin.analysis.split`).

**The solve.** The static equilibrium of the twin's own equations: the core step
(:func:`floating_bridge_twin.core.engines.step`, hinge stops and all) on the same
bridge made critically damped (damping forces vanish at rest, so the equilibrium
is the model's own), with the vehicle parked, run until every coordinate rate is
below 1e-6 (m/s, rad/s). :mod:`floating_bridge_twin.core.statics` solves the same
problem independently (force and moment balance per pontoon, its own hinge active
set); test_static_table checks the two agree (2e-6 m at 50 t on the reference bridge).

**The table.** :class:`StaticTable` holds the node heights (N+1,) and pitches (N,)
on a grid of positions and masses; between grid points it interpolates bilinearly.
The static lever is periodic in x with the pontoon length (which hinges a parked
load closes changes within each bay: on the reference bridge the static uplift 30 m
ahead of 50 t goes 1.6 .. 4.3 cm within one bay), so the default grid is an eighth of
a pontoon (interpolating at half a pontoon errs by 1.6 cm). Each mass column is
settled by continuation along x from the previous position's solution (~0.1 s a point
on a loaded 2-core machine at N = 15: the node builds only the columns of the masses
it meets).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from floating_bridge_twin.core.engines import step
from floating_bridge_twin.core.errors import InputError, NumericalError
from floating_bridge_twin.core.kinematics import node_heights
from floating_bridge_twin.core.state import State, equilibrium_state

__all__ = ['static_state', 'settling_model', 'StaticTable', 'StaticResponse']


#: Damping ratio of the settling model (critical: the slowest mode settles fastest).
SETTLE_DAMPING_RATIO = 1.0
#: Step (s) of the settling run and its largest simulated time (s).
SETTLE_DT_S, SETTLE_MAX_S = 0.01, 60.0


def settling_model(model):
    """The model the static solve settles: same bridge, critically damped (damping
    forces vanish at rest, so the equilibrium is the model's), step SETTLE_DT_S, and
    the coefficient water model: the water's dynamics (added mass, radiation memory)
    vanish at rest too, and under ``hydro.model: bem`` the memory would only slow the
    settling (no change for a coefficient model: the same object's values)."""
    return model.replace(heave_damping_ratio=SETTLE_DAMPING_RATIO,
                         pitch_damping_ratio=SETTLE_DAMPING_RATIO, dt=SETTLE_DT_S,
                         damping_model='critical_fraction', hydro_model='coefficients')


def _settle_gen(sm, x_m, mass_kg, start, tol_m_s=1e-6, chunk=25):
    """:func:`static_state` as a generator yielding every ``chunk`` steps."""
    st = equilibrium_state(sm, vehicle_x=x_m, vehicle_speed=0.0, vehicle_mass=mass_kg) \
        if start is None else start.copy()
    st.vehicle_x, st.vehicle_speed, st.vehicle_accel = float(x_m), 0.0, 0.0
    st.vehicle_mass = float(mass_kg)
    n_max = int(SETTLE_MAX_S / sm.dt)
    n = 0
    while n < n_max:
        for _ in range(chunk):
            step(sm, st)
        n += chunk
        if np.max(np.abs(st.dq)) < tol_m_s:
            return st
        yield None
    raise NumericalError(f'static solve: the bridge did not settle within {SETTLE_MAX_S:g} s '
                         f'at x = {x_m:g} m, mass = {mass_kg:g} kg')


def _settle(sm, x_m, mass_kg, start, tol_m_s=1e-6):
    gen = _settle_gen(sm, x_m, mass_kg, start, tol_m_s)
    try:
        while True:
            next(gen)
    except StopIteration as done:
        return done.value


def static_state(model, x_m: float, mass_kg: float, start: State | None = None, *,
                 tol_m_s: float = 1e-6) -> State:
    """The static equilibrium of the twin's own equations with a vehicle of ``mass_kg``
    (kg) parked at deck abscissa ``x_m`` (m): the state of ``settling_model(model)``
    (critically damped; the hinge stops' plastic contact as in the dynamics) run from
    ``start`` (default: the unloaded equilibrium; a neighbouring solution converges
    faster) until every coordinate rate is below ``tol_m_s`` (m/s, rad/s).
    Raises :class:`NumericalError` when it does not settle within SETTLE_MAX_S."""
    return _settle(settling_model(model), x_m, mass_kg, start, tol_m_s)


@dataclass(frozen=True)
class StaticResponse:
    """The quasi-static bridge at one (x, mass): node heights (N+1,) m, pitches (N,) rad."""

    node_z: np.ndarray
    theta: np.ndarray


class StaticTable:
    """Static node heights and pitches over positions x (X,) m and masses (M,) kg.

    ``x_m`` and ``mass_kg`` must be increasing; masses start at 0. Outside the grid the
    position is clamped (a vehicle off the bridge is at the nearest end of the table:
    build it from ``-footprint/2`` to ``L + footprint/2`` for footprint loads) and a
    mass above the last one raises :class:`InputError`. ``build=False`` leaves the
    grid to :meth:`fill` (``complete`` says when it is done).
    """

    def __init__(self, model, x_m, mass_kg, *, build: bool = True):
        x = np.asarray(x_m, dtype=float)
        ms = np.asarray(mass_kg, dtype=float)
        if x.ndim != 1 or x.size < 2 or not np.all(np.diff(x) > 0):
            raise InputError(f'x_m must be >= 2 increasing positions (m), got {x_m!r}')
        if ms.ndim != 1 or ms.size < 2 or ms[0] != 0.0 or not np.all(np.diff(ms) > 0):
            raise InputError(f'mass_kg must be >= 2 increasing masses (kg) from 0, got '
                             f'{mass_kg!r}')
        self.model = model
        self.x_m, self.mass_kg = x, ms
        N = model.pontoons
        self.node_z = np.empty((ms.size, x.size, N + 1))
        self.theta = np.empty((ms.size, x.size, N))
        self.side = np.zeros((ms.size, x.size, max(N - 1, 0)), dtype=np.int8)
        self.complete = False
        if build:
            gen = self.fill()
            for _ in gen:
                pass

    def fill(self):
        """Settle every grid point, a generator yielding every 25 core steps (so a
        real-time caller can spread the build over its ticks); sets ``complete``."""
        model, x, ms = self.model, self.x_m, self.mass_kg
        sm = settling_model(model)
        first = None
        for i, m in enumerate(ms):
            # continuation: along x from the neighbour, each mass from the lighter one's
            # solution at the first position
            st = first
            for j, xv in enumerate(x):
                st = yield from _settle_gen(sm, xv, m, st)
                self.node_z[i, j] = node_heights(st.q, model.pontoon_length)
                self.theta[i, j] = np.cumsum(st.q[1:])
                self.side[i, j] = st.stop_side
                if j == 0:
                    first = st
        self.complete = True

    @classmethod
    def for_model(cls, model, masses_kg, *, per_pontoon: int = 8,
                  build: bool = True) -> 'StaticTable':
        """The table for these masses (kg; 0 is added): x every ``l / per_pontoon`` over
        the bridge (padded by half a footprint each side)."""
        ms = sorted({0.0, *(float(m) for m in masses_kg)})
        if not all(math.isfinite(m) and m >= 0.0 for m in ms):
            raise InputError(f'masses_kg must be finite and >= 0 kg, got {masses_kg!r}')
        if len(ms) < 2:
            raise InputError('masses_kg: give at least one mass > 0 kg')
        L = model.bridge_length
        half = 0.5 * model.vehicle_footprint
        n = model.pontoons * int(per_pontoon) + 1
        x = np.linspace(-half, L + half, n) if half > 0 else np.linspace(0.0, L, n)
        return cls(model, x, ms, build=build)

    def _weights(self, grid, v, name, unit):
        if v > grid[-1] and name == 'mass':
            raise InputError(f'{name} {v:g} {unit} is above the static table\'s largest '
                             f'({grid[-1]:g} {unit})')
        v = min(max(v, grid[0]), grid[-1])
        j = min(int(np.searchsorted(grid, v, side='right')) - 1, grid.size - 2)
        t = (v - grid[j]) / (grid[j + 1] - grid[j])
        return j, t

    def response(self, x_m: float, mass_kg: float) -> StaticResponse:
        """Bilinear interpolation of node heights and pitches at (x m, mass kg)."""
        if not (math.isfinite(x_m) and math.isfinite(mass_kg)) or mass_kg < 0.0:
            raise InputError(f'static table: x must be finite (m) and mass finite and >= 0 '
                             f'(kg), got x = {x_m!r}, mass = {mass_kg!r}')
        j, tx = self._weights(self.x_m, float(x_m), 'x', 'm')
        i, tm = self._weights(self.mass_kg, float(mass_kg), 'mass', 'kg')

        def mix(a):
            lo = (1 - tx) * a[i, j] + tx * a[i, j + 1]
            hi = (1 - tx) * a[i + 1, j] + tx * a[i + 1, j + 1]
            return (1 - tm) * lo + tm * hi
        return StaticResponse(mix(self.node_z), mix(self.theta))
