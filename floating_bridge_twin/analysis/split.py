"""What speed changes and what it does not: the static/dynamic split at one instant.

At the vehicle's current position x (m) and mass (kg), from the live coordinates q and
the bridge's :class:`~floating_bridge_twin.analysis.static_table.StaticTable`:

- ``static_uplift_ahead_m``: the quasi-static deck uplift ahead (the parked vehicle's
  lever over the hinges), over the detector's window ``(x + l_v/2, x + lookahead]``;
- ``dynamic_uplift_ahead_m``: the same measure on the live deck
  (:func:`floating_bridge_twin.analysis.detector.deck_uplift_ahead`);
- ``excess_ahead_m``: dynamic minus static, the part speed makes (can be < 0);
- ``static_sag_m`` / ``dynamic_sag_m``: the deck's drop under the vehicle below its
  unloaded height, quasi-static and live; ``daf`` their ratio, the dynamic
  amplification factor (nan while the static sag is below 1 mm: no load to amplify).

A crossing's DAF (:func:`crossing_daf`) is the classical one: the largest dynamic sag
under the vehicle over the crossing divided by the largest static sag over the same
positions; it tends to 1 as the speed tends to 0 (test_split).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from floating_bridge_twin.analysis.detector import deck_uplift_ahead
from floating_bridge_twin.core.engines import step
from floating_bridge_twin.core.errors import InputError
from floating_bridge_twin.core.kinematics import node_heights
from floating_bridge_twin.core.state import equilibrium_node_height, equilibrium_state

__all__ = ['Split', 'split', 'deck_height', 'crossing_daf', 'MIN_SAG_M']

#: Below this static sag (m) the DAF is not defined (nan).
MIN_SAG_M = 1e-3


@dataclass(frozen=True)
class Split:
    """The static/dynamic split at one instant (SI units, see the module doc)."""

    static_uplift_ahead_m: float
    dynamic_uplift_ahead_m: float
    excess_ahead_m: float
    static_sag_m: float
    dynamic_sag_m: float
    daf: float


def deck_height(model, theta: np.ndarray, node_z: np.ndarray, x_m: float) -> float:
    """Deck height (m) at deck abscissa x (clamped to the bridge) for pitches theta (N,)
    and node heights node_z (N+1,)."""
    N, l = model.pontoons, model.pontoon_length
    x = min(max(x_m, 0.0), N * l)
    k = min(int(x // l), N - 1)
    th = float(theta[k])
    return float(node_z[k]) - math.sin(th) * (x - k * l) + model.deck_z_in_pontoon * math.cos(th)


def split(model, table, q: np.ndarray, vehicle_x_m: float, mass_kg: float,
          lookahead_m: float) -> Split:
    """The split at coordinates q (n,) for a vehicle of mass_kg (kg) at x (m)."""
    if not math.isfinite(vehicle_x_m):
        raise InputError(f'vehicle_x_m must be finite (m), got {vehicle_x_m!r}')
    theta = np.cumsum(q[1:])
    node_z = node_heights(q, model.pontoon_length)
    lo = vehicle_x_m + 0.5 * model.vehicle_footprint
    hi = vehicle_x_m + lookahead_m
    dyn = max(deck_uplift_ahead(model, theta, node_z, lo, hi)[0], 0.0)
    st = table.response(vehicle_x_m, mass_kg)
    sta = max(deck_uplift_ahead(model, st.theta, st.node_z, lo, hi)[0], 0.0)
    z0 = equilibrium_node_height(model) + model.deck_z_in_pontoon
    on = 0.0 <= vehicle_x_m <= model.bridge_length
    s_sag = z0 - deck_height(model, st.theta, st.node_z, vehicle_x_m) if on else 0.0
    d_sag = z0 - deck_height(model, theta, node_z, vehicle_x_m) if on else 0.0
    daf = d_sag / s_sag if s_sag >= MIN_SAG_M else math.nan
    return Split(sta, dyn, dyn - sta, s_sag, d_sag, daf)


def crossing_daf(model, table, speed_m_s: float, mass_kg: float, *, dt_s: float | None = None,
                 lookahead_m: float = 30.0) -> dict:
    """One crossing at constant speed from x = 0: the DAF (largest dynamic sag under the
    vehicle / largest static sag at the same positions) and the largest excess ahead (m)."""
    if not (math.isfinite(speed_m_s) and speed_m_s > 0.0):
        raise InputError(f'speed_m_s must be finite and > 0 m/s, got {speed_m_s!r}')
    dt = model.dt if dt_s is None else float(dt_s)
    st = equilibrium_state(model, vehicle_x=0.0, vehicle_speed=speed_m_s, vehicle_mass=mass_kg)
    L = model.bridge_length
    d_max = s_max = 0.0
    ex_max = -math.inf
    while st.vehicle_x <= L:
        step(model, st, dt)
        if st.vehicle_x > L:
            break
        sp = split(model, table, st.q, st.vehicle_x, mass_kg, lookahead_m)
        d_max = max(d_max, sp.dynamic_sag_m)
        s_max = max(s_max, sp.static_sag_m)
        ex_max = max(ex_max, sp.excess_ahead_m)
    return {'speed_m_s': float(speed_m_s), 'mass_kg': float(mass_kg),
            'max_dynamic_sag_m': d_max, 'max_static_sag_m': s_max,
            'daf': d_max / s_max if s_max >= MIN_SAG_M else math.nan,
            'max_excess_ahead_m': ex_max, 'steps': st.steps}
