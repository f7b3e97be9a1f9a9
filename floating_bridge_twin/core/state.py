"""The mutable simulation state (the "data" half of the model/data split)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from floating_bridge_twin.core.errors import InputError
from floating_bridge_twin.core.kinematics import node_heights
from floating_bridge_twin.core.vehicle import check_vehicles

__all__ = ['State', 'equilibrium_state', 'node_displacements', 'equilibrium_node_height']


@dataclass
class State:
    """Everything that changes while the twin runs (SI units).

    t (s); q, dq (n,) coordinates ``(z1 m, th1 rad, a2..aN rad)`` and rates;
    vehicle_x (m, deck abscissa from the left end), vehicle_speed (m/s),
    vehicle_accel (m/s^2, along the deck), vehicle_mass (kg);
    stop_side (N-1,) int8: +1/-1 for hinges held at their upper/lower stop in the
    last step; stop_impulse (N-1,) N m s; steps: steps taken;
    extra_vehicles (K-1, 5): the other vehicles of a convoy on the bridge, one row
    ``(x m, speed m/s, accel m/s^2, mass kg, footprint m)`` each
    (:func:`floating_bridge_twin.core.vehicle.vehicle_table`; empty for one vehicle);
    radiation: the radiation memory state (2N, r) complex under ``hydro.model: bem``
    (None: at rest since ever, docs/physics.md section 10).
    """

    t: float
    q: np.ndarray
    dq: np.ndarray
    vehicle_x: float
    vehicle_speed: float
    vehicle_mass: float
    vehicle_accel: float = 0.0
    stop_side: np.ndarray = field(default=None)
    stop_impulse: np.ndarray = field(default=None)
    steps: int = 0
    extra_vehicles: np.ndarray = field(default=None)
    radiation: np.ndarray | None = None

    def __post_init__(self):
        self.q = np.array(self.q, dtype=float)
        self.dq = np.array(self.dq, dtype=float)
        h = max(self.q.shape[0] - 2, 0)
        if self.stop_side is None:
            self.stop_side = np.zeros(h, dtype=np.int8)
        if self.stop_impulse is None:
            self.stop_impulse = np.zeros(h)
        self.extra_vehicles = check_vehicles(self.extra_vehicles)

    def copy(self) -> 'State':
        """A deep copy (for prediction from the current state)."""
        return State(self.t, self.q.copy(), self.dq.copy(), self.vehicle_x, self.vehicle_speed,
                     self.vehicle_mass, self.vehicle_accel, self.stop_side.copy(),
                     self.stop_impulse.copy(), self.steps, self.extra_vehicles.copy(),
                     None if self.radiation is None else self.radiation.copy())

    def is_finite(self) -> bool:
        return bool(np.all(np.isfinite(self.q)) and np.all(np.isfinite(self.dq))
                    and np.isfinite(self.vehicle_x) and np.isfinite(self.vehicle_speed)
                    and bool(np.all(np.isfinite(self.extra_vehicles))))


def equilibrium_node_height(model) -> float:
    """Height (m) of every node (hinge line) in the unloaded static equilibrium."""
    return model.hinge_height - model.draft


def equilibrium_state(model, *, vehicle_x: float | None = None, vehicle_speed: float | None = None,
                      vehicle_mass: float | None = None) -> State:
    """The unloaded static equilibrium: every pontoon at draft m/(rho B l), level.

    The vehicle defaults to the model's ``vehicle.start_x``, ``speed`` and ``mass``.
    """
    n = model.n_coordinates
    q = np.zeros(n)
    q[0] = equilibrium_node_height(model)
    vx = model.vehicle_start_x if vehicle_x is None else vehicle_x
    vv = model.vehicle_speed if vehicle_speed is None else vehicle_speed
    vm = model.vehicle_mass if vehicle_mass is None else vehicle_mass
    for name, val, unit in (('vehicle_x', vx, 'm'), ('vehicle_speed', vv, 'm/s'),
                            ('vehicle_mass', vm, 'kg')):
        if not np.isfinite(val):
            raise InputError(f'{name} must be finite ({unit}), got {val!r}')
    if vm < 0:
        raise InputError(f'vehicle_mass must be >= 0 kg, got {vm:g} kg')
    return State(0.0, q, np.zeros(n), float(vx), float(vv), float(vm))


def node_displacements(model, q: np.ndarray) -> np.ndarray:
    """Node displacements (N+1,) m: height minus the unloaded equilibrium height, up positive."""
    return node_heights(q, model.pontoon_length) - equilibrium_node_height(model)
