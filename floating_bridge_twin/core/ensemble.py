"""The state of an ensemble of M bridges of one topology (pure data, numpy only).

An :class:`EnsembleState` holds M members' states side by side so that one compiled call
(:func:`floating_bridge_twin.core.engines.ensemble.step_ensemble`) advances them all. Each
member is what a :class:`~floating_bridge_twin.core.state.State` holds: coordinates and
rates, the hinge stops of the last step, its vehicles (a convoy: the vehicle table of
:func:`floating_bridge_twin.core.vehicle.vehicle_table`, lead first), its own time and
step count. Members may carry different numbers of vehicles: ``vehicles`` is padded
with zero rows to the largest count K and ``n_vehicles`` says how many rows are real.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from floating_bridge_twin.core.errors import InputError
from floating_bridge_twin.core.state import State
from floating_bridge_twin.core.vehicle import N_VEHICLE_COLUMNS, VA, VM, VV, VX, vehicle_table

__all__ = ['EnsembleState']


@dataclass
class EnsembleState:
    """M bridge states (mutable; SI units).

    q, dq (M, n) coordinates ``(z1 m, th1 rad, a2..aN rad)`` and rates; stop_side
    (M, N-1) int8 (+1/-1: hinge held at its upper/lower stop in the last step);
    stop_impulse (M, N-1) N m s; vehicles (M, K, 5) rows ``(x m, speed m/s,
    accel m/s^2, mass kg, footprint m)``, lead first, rows ``n_vehicles[i]..K-1`` of
    member i zero padding; n_vehicles (M,) int64 (>= 1); t (M,) s and steps (M,) int64,
    per member (a member whose step failed keeps its own).
    """

    q: np.ndarray
    dq: np.ndarray
    stop_side: np.ndarray
    stop_impulse: np.ndarray
    vehicles: np.ndarray
    n_vehicles: np.ndarray
    t: np.ndarray
    steps: np.ndarray

    def __post_init__(self):
        self.q = np.array(self.q, dtype=np.float64)
        if self.q.ndim != 2 or self.q.shape[0] < 1 or self.q.shape[1] < 2:
            raise InputError(f'q must have shape (M, n) with M >= 1 members and n >= 2 '
                             f'coordinates (m, rad), got shape {self.q.shape}')
        M, n = self.q.shape
        h = n - 2
        self.dq = self._arr(self.dq, 'dq', (M, n), np.float64, 'm/s, rad/s')
        self.stop_side = self._arr(self.stop_side, 'stop_side', (M, h), np.int8, '-1, 0, +1')
        self.stop_impulse = self._arr(self.stop_impulse, 'stop_impulse', (M, h), np.float64,
                                      'N m s')
        veh = np.array(self.vehicles, dtype=np.float64)
        if veh.ndim != 3 or veh.shape[0] != M or veh.shape[1] < 1 \
                or veh.shape[2] != N_VEHICLE_COLUMNS:
            raise InputError(f'vehicles must have shape ({M}, K >= 1, {N_VEHICLE_COLUMNS}) '
                             f'(x m, speed m/s, accel m/s^2, mass kg, footprint m), got '
                             f'shape {veh.shape}')
        self.vehicles = veh
        K = veh.shape[1]
        nv = self._arr(self.n_vehicles, 'n_vehicles', (M,), np.int64, 'vehicles')
        if np.any(nv < 1) or np.any(nv > K):
            raise InputError(f'n_vehicles must be in [1, {K}] (rows of vehicles), got '
                             f'{nv.tolist()}')
        self.n_vehicles = nv
        self.t = self._arr(self.t, 't', (M,), np.float64, 's')
        self.steps = self._arr(self.steps, 'steps', (M,), np.int64, 'steps')

    @staticmethod
    def _arr(value, name, shape, dtype, unit):
        try:
            arr = np.array(np.broadcast_to(value, shape) if np.ndim(value) == 0 else value,
                           dtype=dtype)
        except (TypeError, ValueError) as err:
            raise InputError(f'{name} must be numbers of shape {shape} ({unit}), got '
                             f'{value!r}') from err
        if arr.shape != shape:
            raise InputError(f'{name} must have shape {shape} ({unit}), got shape {arr.shape}')
        return arr

    @property
    def members(self) -> int:
        """M, the number of members."""
        return self.q.shape[0]

    @classmethod
    def from_states(cls, states, model) -> 'EnsembleState':
        """Members from a list of :class:`State` of ``model`` (copied; the lead vehicle's
        footprint is ``model.vehicle_footprint``, as in ``vehicle_table``)."""
        states = list(states)
        if not states:
            raise InputError('states must hold at least one State, got an empty list')
        n = model.n_coordinates
        tables = []
        for i, s in enumerate(states):
            if not isinstance(s, State):
                raise InputError(f'states[{i}] must be a floating_bridge_twin State, got '
                                 f'{type(s).__name__}')
            if s.q.shape != (n,):
                raise InputError(f'states[{i}].q must have shape ({n},) for '
                                 f'{model.pontoons} pontoons, got {s.q.shape}')
            if s.radiation is not None:
                raise InputError(f'states[{i}] carries a radiation state (hydro.model: bem); '
                                 f'ensembles step the coefficient model only')
            tables.append(vehicle_table(model, s))
        M = len(states)
        K = max(tb.shape[0] for tb in tables)
        veh = np.zeros((M, K, N_VEHICLE_COLUMNS))
        for i, tb in enumerate(tables):
            veh[i, :tb.shape[0]] = tb
        return cls(np.array([s.q for s in states]), np.array([s.dq for s in states]),
                   np.array([s.stop_side for s in states], dtype=np.int8).reshape(M, n - 2),
                   np.array([s.stop_impulse for s in states]).reshape(M, n - 2), veh,
                   np.array([tb.shape[0] for tb in tables], dtype=np.int64),
                   np.array([s.t for s in states], dtype=float),
                   np.array([s.steps for s in states], dtype=np.int64))

    def member(self, i: int) -> State:
        """Member i as a new :class:`State` (copies; the lead's footprint is dropped, a
        State takes it from the model)."""
        M = self.members
        if not isinstance(i, (int, np.integer)) or not -M <= i < M:
            raise InputError(f'member index must be an integer in [0, {M}), got {i!r}')
        i = int(i) % M
        rows = self.vehicles[i, :self.n_vehicles[i]]
        lead = rows[0]
        return State(float(self.t[i]), self.q[i].copy(), self.dq[i].copy(), float(lead[VX]),
                     float(lead[VV]), float(lead[VM]), float(lead[VA]),
                     self.stop_side[i].copy(), self.stop_impulse[i].copy(),
                     int(self.steps[i]), rows[1:].copy())

    def copy(self) -> 'EnsembleState':
        """A deep copy (the constructor copies every array)."""
        return EnsembleState(self.q, self.dq, self.stop_side, self.stop_impulse,
                             self.vehicles, self.n_vehicles, self.t, self.steps)
