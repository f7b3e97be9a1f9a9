"""Fixed-step Moreau-Jean time stepping (docs/physics.md sections 5-6).

One step of length dt (s, default the model's 1 ms; never wall-clock time)::

    v_free = v + Mq^-1 (dt (Q - C) + p_kink)
    v_next = hinge projection of v_free (plastic stops, :mod:`hinges`)
    q_next = q + dt v_next

``p_kink`` is the generalised impulse of a point moving-mass vehicle crossing an
interior node, where the deck's slope jumps: the vehicle's vertical speed
changes from ``j dq + g_- v`` to ``j dq + g_+ v`` (``g = -sin th`` the deck slope,
j the node's Jacobian row, continuous across it), so generalised momentum
conservation gives ``Mq dq_+ = Mq dq_- - m_v j^T (g_+ - g_-) v``. A point vehicle
arriving from the shore lands with vertical speed 0 (impulse
``-m_v j^T (j dq + g v)``). A footprint vehicle gets the same effects as
continuous forces (see :func:`dynamics.assemble`). The vehicle itself advances
kinematically: ``x += v dt + a dt^2/2``, ``v += a dt``. A convoy's vehicles
(:func:`vehicle.vehicle_table`) each get these loads and impulses, summed.
Under ``hydro.model: bem`` the
Cummins terms of :func:`cummins.bem_terms` join Mq and ``Q - C`` and the radiation state
advances with the step's DOF rates ``G v_next`` (docs/physics.md section 10).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import LinAlgError, cho_factor, cho_solve

from floating_bridge_twin.core.cummins import bem_terms
from floating_bridge_twin.core.dynamics import VehicleLoad, assemble, jacobian_row
from floating_bridge_twin.core.engines.state_commit import commit
from floating_bridge_twin.core.errors import NumericalError
from floating_bridge_twin.core.hinges import project_velocity
from floating_bridge_twin.core.kinematics import kinematics
from floating_bridge_twin.core.vehicle import vehicle_table

__all__ = ['step', 'kink_impulse']


def kink_impulse(model, kin, vehicle: VehicleLoad, x_next_m: float) -> np.ndarray | None:
    """Generalised impulse (n,) of a point moving mass crossing a node in [x, x_next), or None."""
    foot = model.vehicle_footprint if vehicle.footprint_m is None else vehicle.footprint_m
    if model.vehicle_model != 'moving_mass' or foot > 0.0 or vehicle.mass_kg <= 0.0:
        return None
    l = model.pontoon_length
    N = model.pontoons
    x0 = vehicle.x_m
    v = vehicle.speed_m_s
    k0 = np.floor(x0 / l)
    k1 = np.floor(x_next_m / l)
    if k1 == k0 or x_next_m < 0.0 or x0 > N * l:
        return None
    impulse = np.zeros(N + 1)
    lo, hi = (int(k0) + 1, int(k1)) if k1 > k0 else (int(k1) + 1, int(k0))
    for node in range(max(lo, 1), min(hi, N - 1) + 1):
        jrow = jacobian_row(kin, node - 1, kin.node_x[node])
        left, right = (node - 1, node) if v >= 0 else (node, node - 1)
        dg = -np.sin(kin.theta[right]) + np.sin(kin.theta[left])
        impulse -= vehicle.mass_kg * jrow * dg * v
    return impulse


def step(model, state, dt: float | None = None):
    """Advance ``state`` in place by one fixed step dt (s); returns the state.

    Raises :class:`NumericalError` (state untouched) when the step is not finite or
    the mass matrix is not positive definite. This is the dense reference engine; the
    O(N) engine with the same physics is :func:`floating_bridge_twin.core.engines.fast.step`,
    and :func:`floating_bridge_twin.core.engines.step` picks one by ``model.engine``.
    """
    dt = model.dt if dt is None else dt
    q, dq = state.q, state.dq
    kin = kinematics(q, dq, model.pontoon_length)
    vehicles, landings = [], []
    for x, v, a, m, foot in vehicle_table(model, state):
        veh = VehicleLoad(x, v, a, m, foot)
        x_next = x + v * dt + 0.5 * a * dt * dt
        point_mm = model.vehicle_model == 'moving_mass' and foot <= 0.0 and m > 0.0
        landing = point_mm and x < 0.0 <= x_next
        if landing:
            veh = VehicleLoad(0.0, v, a, m, foot)
        vehicles.append(veh)
        landings.append((landing, x_next))
    asm = assemble(model, kin, vehicles)
    bem = model.hydro_model == 'bem'
    if bem:   # Cummins: A_inf and the memory force (docs/physics.md section 10)
        Madd, rhs_add, G = bem_terms(model, kin, dq, state.radiation, dt)
        asm.Mq += Madd
        asm.rhs += rhs_add
    p = dt * asm.rhs
    for veh, (landing, x_next) in zip(vehicles, landings):
        if landing:
            j = jacobian_row(kin, 0, kin.node_x[0])
            u = float(j @ dq) - np.sin(kin.theta[0]) * veh.speed_m_s
            p = p - veh.mass_kg * j * u
        else:
            imp = kink_impulse(model, kin, veh, x_next)
            if imp is not None:
                p = p + imp
    try:
        cho = cho_factor(asm.Mq, lower=False, check_finite=True)
    except (LinAlgError, ValueError) as err:
        raise NumericalError(f'mass matrix not positive definite or not finite at t = '
                             f'{state.t:.6f} s') from err
    v_free = dq + cho_solve(cho, p)
    if model.has_stops and model.pontoons > 1:
        v_next, side, imp = project_velocity(cho, v_free, q[2:], model.hinge_play, dt,
                                                warm=state.stop_side)
    else:
        v_next, side, imp = v_free, np.zeros(max(model.pontoons - 1, 0), np.int8), \
            np.zeros(max(model.pontoons - 1, 0))
    q_next = q + dt * v_next
    if not (np.all(np.isfinite(q_next)) and np.all(np.isfinite(v_next))):
        raise NumericalError(f'non-finite state after the step at t = {state.t:.6f} s')
    if bem:
        rad = model.radiation
        z = rad.zero_state() if state.radiation is None else state.radiation
        return commit(state, q_next, v_next, side, imp, dt, radiation=rad.advance(z, G @ v_next, dt))
    return commit(state, q_next, v_next, side, imp, dt)

