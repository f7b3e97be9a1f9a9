"""The vehicle as a load on the deck (docs/physics.md section 4).

``x_v`` is the distance along the deck from the bridge's left end (an odometer
reading, m). A point vehicle at x_v is on pontoon ``k = floor(x_v / l)`` (0-based;
at a node, the pontoon to its right; at the right end, the last one), at the
material point ``s = x_v - k l`` of its deck. A footprint of length l_v spreads
the load uniformly over ``[x_v - l_v/2, x_v + l_v/2]``; the part off the bridge
rests on the shore. Load points are two-point Gauss points on each pontoon's
share of the footprint, so integrals of functions linear along a pontoon (the
deck's height and its Jacobian) are exact.

**Convoys.** K vehicles at once are rows of a vehicle table (K, 5) with the columns
``VX`` (deck abscissa, m), ``VV`` (speed, m/s), ``VA`` (along-deck acceleration,
m/s^2), ``VM`` (mass, kg) and ``VF`` (footprint, m); row 0 is the state's own vehicle
(``State.vehicle_*``, footprint ``vehicle.footprint``), rows 1.. its
``State.extra_vehicles``. Each row is loaded exactly as a lone vehicle is, and the
loads add (docs/physics.md section 4), so a convoy of one is today's vehicle bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from floating_bridge_twin.core.errors import InputError

__all__ = ['LoadPoints', 'load_points', 'nodes_under_footprint', 'VX', 'VV', 'VA', 'VM', 'VF',
           'N_VEHICLE_COLUMNS', 'vehicle_table', 'check_vehicles']

#: Columns of a vehicle table (K, 5): x (m), speed (m/s), acceleration (m/s^2), mass (kg),
#: footprint (m).
VX, VV, VA, VM, VF = range(5)
N_VEHICLE_COLUMNS = 5

_G = np.array([0.5 - 0.5 / np.sqrt(3.0), 0.5 + 0.5 / np.sqrt(3.0)])


@dataclass(frozen=True)
class LoadPoints:
    """Where the vehicle's weight goes: pontoon (P,) 0-based, s (P,) m along its deck,
    fraction (P,) of the vehicle's mass at each point (sums to the share on the bridge)."""

    pontoon: np.ndarray
    s: np.ndarray
    fraction: np.ndarray

    @property
    def empty(self) -> bool:
        return self.pontoon.size == 0


_EMPTY = LoadPoints(np.zeros(0, dtype=np.intp), np.zeros(0), np.zeros(0))


def load_points(x_v_m: float, footprint_m: float, n_pontoons: int, length_m: float) -> LoadPoints:
    """Load points of a vehicle at deck abscissa x_v (m) with footprint l_v (m)."""
    L = n_pontoons * length_m
    if footprint_m <= 0.0:
        if not 0.0 <= x_v_m <= L:
            return _EMPTY
        k = min(int(np.floor(x_v_m / length_m)), n_pontoons - 1)
        return LoadPoints(np.array([k], dtype=np.intp), np.array([x_v_m - k * length_m]),
                          np.array([1.0]))
    a = max(x_v_m - 0.5 * footprint_m, 0.0)
    b = min(x_v_m + 0.5 * footprint_m, L)
    if b <= a:
        return _EMPTY
    k0 = min(int(np.floor(a / length_m)), n_pontoons - 1)
    k1 = min(int(np.floor(b / length_m)), n_pontoons - 1)
    ks = np.arange(k0, k1 + 1)
    lo = np.maximum(a, ks * length_m)
    hi = np.minimum(b, (ks + 1) * length_m)
    keep = hi > lo
    ks, lo, hi = ks[keep], lo[keep], hi[keep]
    h = hi - lo
    s = (lo - ks * length_m)[:, None] + h[:, None] * _G
    frac = np.repeat(0.5 * h / footprint_m, 2)
    return LoadPoints(np.repeat(ks, 2).astype(np.intp), s.ravel(), frac)


def nodes_under_footprint(x_v_m: float, footprint_m: float, n_pontoons: int,
                          length_m: float) -> np.ndarray:
    """Interior nodes j (1..N-1) strictly inside a footprint (array of int)."""
    if footprint_m <= 0.0:
        return np.zeros(0, dtype=np.intp)
    a = x_v_m - 0.5 * footprint_m
    b = x_v_m + 0.5 * footprint_m
    j = np.arange(1, n_pontoons)
    xj = j * length_m
    return j[(xj > a) & (xj < b)]


def check_vehicles(rows, name: str = 'extra_vehicles') -> np.ndarray:
    """Validate a vehicle table: (K, 5) finite, masses and footprints >= 0 (kg, m).

    Returns a float64 C-contiguous copy; ``None`` or an empty list give (0, 5)."""
    if rows is None:
        return np.zeros((0, N_VEHICLE_COLUMNS))
    try:
        arr = np.array(rows, dtype=float).reshape(-1, N_VEHICLE_COLUMNS) if np.size(rows) \
            else np.zeros((0, N_VEHICLE_COLUMNS))
    except (TypeError, ValueError) as err:
        raise InputError(f'{name} must be rows of (x m, speed m/s, accel m/s^2, mass kg, '
                         f'footprint m), got {rows!r}') from err
    if not np.all(np.isfinite(arr)):
        raise InputError(f'{name}: every entry must be finite (m, m/s, m/s^2, kg, m)')
    for col, what, unit in ((VM, 'mass', 'kg'), (VF, 'footprint', 'm')):
        bad = np.flatnonzero(arr[:, col] < 0.0)
        if bad.size:
            raise InputError(f'{name}[{int(bad[0])}] {what} must be >= 0 {unit}, got '
                             f'{arr[bad[0], col]:g} {unit}')
    return np.ascontiguousarray(arr)


def vehicle_table(model, state) -> np.ndarray:
    """The vehicle table (K, 5) of a state: its own vehicle (row 0, footprint
    ``model.vehicle_footprint``) then its ``extra_vehicles``."""
    own = np.array([[state.vehicle_x, state.vehicle_speed, state.vehicle_accel,
                     state.vehicle_mass, model.vehicle_footprint]], dtype=float)
    extra = state.extra_vehicles
    return own if extra.shape[0] == 0 else np.concatenate([own, extra])
