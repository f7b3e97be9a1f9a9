"""The end of every engine's step: the step's result stored in the state, the vehicles moved.

:func:`commit` is shared by the reference and the fast engine (and re-exported by
:mod:`floating_bridge_twin.core.engines`, ``engines.commit``); it sits below both, so the
engines import it without importing the package's dispatcher back.
"""

from __future__ import annotations

__all__ = ['commit']


def commit(state, q, dq, stop_side, stop_impulse, dt: float, *, radiation=None):
    """Store one step's result in ``state`` (q, dq (n,), stop sides (N-1,) int8, stop
    impulses (N-1,) N m s) and advance the vehicle (and a convoy's other vehicles,
    ``state.extra_vehicles``) kinematically over dt (s):
    ``x += v dt + a dt^2 / 2``, ``v += a dt``, then t and the step count. Both engines
    end their step with it, so they update a state the same way; ``radiation`` (2N, r)
    complex, if given, is the radiation state after the step (``hydro.model: bem``);
    returns the state."""
    state.q = q
    state.dq = dq
    state.stop_side = stop_side
    state.stop_impulse = stop_impulse
    if radiation is not None:
        state.radiation = radiation
    state.vehicle_x = state.vehicle_x + state.vehicle_speed * dt + 0.5 * state.vehicle_accel * dt * dt
    state.vehicle_speed = state.vehicle_speed + state.vehicle_accel * dt
    ev = state.extra_vehicles
    if ev.shape[0]:
        ev[:, 0] = ev[:, 0] + ev[:, 1] * dt + 0.5 * ev[:, 2] * dt * dt
        ev[:, 1] = ev[:, 1] + ev[:, 2] * dt
    state.t = state.t + dt
    state.steps += 1
    return state
