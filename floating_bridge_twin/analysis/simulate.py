"""Offline simulation of a crossing: the twin's core run without ROS.

The vehicle enters at ``start_x`` at t = 0 on the bridge in its unloaded static
equilibrium and drives at constant speed (or follows a schedule); the run records
node displacements (m, relative to the unloaded equilibrium, up positive) at every
step and summarises, per node j = 0..N, the accumulation (largest upward
displacement while the vehicle has not reached the node: docs/physics.md section 8),
the minimum and the maximum.
"""

from __future__ import annotations

import csv
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from floating_bridge_twin import __version__
from floating_bridge_twin.analysis.accumulation import AccumulationTracker
from floating_bridge_twin.core.errors import InputError
from floating_bridge_twin.core.engines import ensure_loaded, step
from floating_bridge_twin.core.state import State, equilibrium_state, node_displacements

__all__ = ['SimulationResult', 'simulate', 'default_duration', 'write_csv', 'parse_vehicles',
           'PROGRESS_EVERY_STEPS', 'compiled_loop', 'StepObserver']

#: ``observer(i, state, ddq)``, called by :func:`simulate` after step i (1..n_steps) with
#: the state at its end (``t`` s, ``q`` (n,), ``dq`` (n,), ``vehicle_x`` m, ...; read it,
#: do not change it) and ``ddq`` (n,), the step's mean acceleration ``(dq_after -
#: dq_before) / dt`` (hinge-stop impulses included).
StepObserver = Callable[[int, State, np.ndarray], None]

#: simulate() reports progress every this many steps.
PROGRESS_EVERY_STEPS = 1000

_VEHICLE_KEYS = {'mass': 'kg', 'start_x': 'm', 'speed': 'm/s', 'footprint': 'm'}


def parse_vehicles(items, model, speed_m_s: float) -> list[dict]:
    """A convoy given as a list of vehicles (a YAML list of mappings with ``mass`` kg,
    ``start_x`` m, optional ``speed`` m/s (default speed_m_s) and ``footprint`` m
    (default ``vehicle.footprint``)); the first is the lead, the state's own vehicle,
    whose footprint must be the model's. Returns the checked rows as dicts."""
    if not isinstance(items, (list, tuple)) or not items:
        raise InputError(f'vehicles must be a non-empty list of mappings, got {items!r}')
    out = []
    for i, it in enumerate(items):
        if not isinstance(it, dict):
            raise InputError(f'vehicles[{i}] must be a mapping (mass, start_x, speed, '
                             f'footprint), got {it!r}')
        unknown = sorted(set(it) - set(_VEHICLE_KEYS))
        if unknown:
            raise InputError(f'vehicles[{i}]: unknown key(s) {unknown}; known: '
                             f'{sorted(_VEHICLE_KEYS)}')
        row = {'speed': speed_m_s, 'footprint': model.vehicle_footprint, **it}
        for key in ('mass', 'start_x'):
            if key not in row:
                raise InputError(f'vehicles[{i}]: {key} ({_VEHICLE_KEYS[key]}) is required')
        for key, unit in _VEHICLE_KEYS.items():
            try:
                row[key] = float(row[key])
            except (TypeError, ValueError) as err:
                raise InputError(f'vehicles[{i}].{key} must be a number ({unit}), got '
                                 f'{row[key]!r}') from err
            if not math.isfinite(row[key]):
                raise InputError(f'vehicles[{i}].{key} must be finite ({unit})')
        if not 0.0 <= row['mass'] <= 1.0e7:
            raise InputError(f'vehicles[{i}].mass must be in [0, 1e7] kg, got {row["mass"]:g}')
        if row['footprint'] < 0.0:
            raise InputError(f'vehicles[{i}].footprint must be >= 0 m, got {row["footprint"]:g}')
        out.append(row)
    if out[0]['footprint'] != model.vehicle_footprint:
        raise InputError(f'vehicles[0] (the lead) must have the footprint of the model, '
                         f'vehicle.footprint = {model.vehicle_footprint:g} m, got '
                         f'{out[0]["footprint"]:g} m')
    return out


def default_duration(model, speed_m_s: float, start_x_m: float) -> float:
    """Time (s) for the vehicle to cross from start_x to the right end, plus 5 s."""
    if speed_m_s <= 0.0:
        return 5.0
    return max(model.bridge_length - start_x_m, 0.0) / speed_m_s + 5.0


@dataclass
class SimulationResult:
    """History and summary of one run: t (K,) s, vehicle_x (K,) m, disp (K, N+1) m."""

    t: np.ndarray
    vehicle_x: np.ndarray
    disp: np.ndarray
    summary: dict
    final_state: State


def simulate(model, *, speed_m_s: float | None = None, mass_kg: float | None = None,
             duration_s: float | None = None, start_x_m: float | None = None,
             schedule: Callable[[float], tuple[float, float, float] | None] | None = None,
             keep_history: bool = True, vehicles=None,
             progress: Callable[[float], None] | None = None,
             compiled: bool | None = None,
             observer: StepObserver | None = None) -> SimulationResult:
    """Run one crossing with fixed steps of ``model.dt``.

    speed (m/s), mass (kg), start_x (m) default to the model's vehicle section;
    duration (s) to :func:`default_duration`. ``schedule(t)`` may return
    ``(x m, speed m/s, mass kg)`` to set the vehicle before each step (bag replay).
    ``progress(dt_s)`` is told every ``PROGRESS_EVERY_STEPS`` steps (and at the end) how
    much simulated time (s) has passed since its last call (a progress bar).
    ``vehicles``: a convoy (:func:`parse_vehicles`; the lead's mass, start and speed
    replace mass_kg, start_x and speed); accumulation is counted ahead of the lead.
    ``compiled``: None (default) runs the steps in the compiled crossing loop where it
    applies (:func:`compiled_loop`), False in the Python loop (same results bit for bit;
    the independent check), True requires the compiled loop.
    ``observer`` (:data:`StepObserver`): sees every step's state (the sensor sampler of
    the truth runs); it runs the Python loop (the compiled loop has no per-step call
    back), whose results are the compiled loop's bit for bit.
    """
    if compiled not in (None, True, False):
        raise InputError(f'compiled must be None, True or False, got {compiled!r}')
    if observer is not None and not callable(observer):
        raise InputError(f'observer must be a callable (i, state, ddq), got {observer!r}')
    if compiled and (observer is not None or not compiled_loop(model, schedule)):
        raise InputError(f'compiled=True needs solver.engine fast, hydro.model coefficients, '
                         f'no schedule and no observer, got engine {model.engine!r}, '
                         f'hydro.model {model.hydro_model!r}, schedule '
                         f'{"set" if schedule else "none"}, observer '
                         f'{"set" if observer is not None else "none"}')
    convoy = None
    if vehicles is not None:
        convoy = parse_vehicles(vehicles, model, model.vehicle_speed if speed_m_s is None
                                else float(speed_m_s))
        speed_m_s, mass_kg, start_x_m = (convoy[0]['speed'], convoy[0]['mass'],
                                         convoy[0]['start_x'])
    v = model.vehicle_speed if speed_m_s is None else float(speed_m_s)
    m = model.vehicle_mass if mass_kg is None else float(mass_kg)
    x0 = model.vehicle_start_x if start_x_m is None else float(start_x_m)
    for name, val, unit, lo, hi in (('speed', v, 'm/s', 0.0, 100.0),
                                    ('mass', m, 'kg', 0.0, 1.0e7)):
        if not math.isfinite(val) or not lo <= val <= hi:
            raise InputError(f'vehicle {name} must be finite and in [{lo:g}, {hi:g}] {unit}, '
                             f'got {val!r}')
    x_last = x0 if convoy is None else min(r['start_x'] for r in convoy)
    v_min = v if convoy is None else min(r['speed'] for r in convoy)
    dur = default_duration(model, v_min, x_last) if duration_s is None else float(duration_s)
    if not math.isfinite(dur) or dur <= 0.0 or dur > 86400.0:
        raise InputError(f'duration must be in (0, 86400] s, got {duration_s!r}')
    state = equilibrium_state(model, vehicle_x=x0, vehicle_speed=v, vehicle_mass=m)
    if convoy is not None and len(convoy) > 1:
        state.extra_vehicles = np.array([[r['start_x'], r['speed'], 0.0, r['mass'],
                                          r['footprint']] for r in convoy[1:]])
    n_steps = int(round(dur / model.dt))
    N1 = model.pontoons + 1
    K = n_steps + 1 if keep_history else 1
    t_hist = np.empty(K)
    x_hist = np.empty(K)
    d_hist = np.empty((K, N1))
    acc = AccumulationTracker(N1, model.pontoon_length, model.vehicle_footprint)
    disp = node_displacements(model, state.q)
    acc.update(disp, state.vehicle_x, 0.0)
    t_hist[0], x_hist[0], d_hist[0] = 0.0, state.vehicle_x, disp
    wall0 = time.perf_counter()
    if compiled is not False and observer is None and compiled_loop(model, schedule):
        disp, max_stops = _compiled_loop(model, state, acc, n_steps, keep_history,
                                         (t_hist, x_hist, d_hist), progress)
    else:
        disp, max_stops = _python_loop(model, state, acc, n_steps, keep_history,
                                       (t_hist, x_hist, d_hist), progress, schedule, observer)
    wall = time.perf_counter() - wall0
    if not keep_history:
        t_hist[0], x_hist[0], d_hist[0] = state.t, state.vehicle_x, disp
    nodes = [{'node': j, 'x_m': float(acc.node_x[j]), 'accumulation_m': float(acc.accumulation[j]),
              'min_m': float(acc.minimum[j]), 'max_m': float(acc.maximum[j])}
             for j in range(N1)]
    jmax = int(np.argmax(acc.accumulation))
    summary = {
        'nodes': nodes,
        'max_accumulation_m': float(acc.accumulation[jmax]),
        'max_accumulation_node': jmax,
        'run': {
            'version': __version__, 'pontoons': model.pontoons,
            'vehicle_model': model.vehicle_model, 'vehicle_mass_kg': m,
            'vehicle_speed_m_s': v, 'vehicle_start_x_m': x0,
            'vehicle_footprint_m': model.vehicle_footprint,
            'duration_s': n_steps * model.dt, 'dt_s': model.dt, 'steps': n_steps,
            'wall_time_s': wall,
            'real_time_factor': (n_steps * model.dt / wall) if wall > 0 else None,
            'max_hinges_at_stops': max_stops, 'buoyancy': model.buoyancy,
            **({'vehicles': len(convoy)} if convoy is not None else {}),
            'damping_model': model.damping_model,
        },
        'model': model.to_dict(),
    }
    return SimulationResult(t_hist, x_hist, d_hist, summary, state)


def compiled_loop(model, schedule=None) -> bool:
    """Whether :func:`simulate` runs this crossing in the compiled loop
    (:mod:`floating_bridge_twin.core.engines.fast_crossing`): the fast engine with the
    coefficient water and no schedule. Bag replay (a Python ``schedule``), the reference
    engine and ``hydro.model: bem`` take the Python loop; both loops give the same
    results bit for bit (``test/test_fast_crossing.py``)."""
    return schedule is None and model.engine == 'fast' and model.hydro_model != 'bem'


def _python_loop(model, state, acc, n_steps, keep_history, hist, progress, schedule,
                 observer=None):
    """Steps 1..n_steps in Python: schedule, step, observer, displacements, tracker,
    history. Returns (last displacements (N+1,) m, most hinges at their stops)."""
    t_hist, x_hist, d_hist = hist
    disp = d_hist[0]
    max_stops = 0
    reported = 0
    dt = model.dt
    for i in range(1, n_steps + 1):
        if schedule is not None:
            cmd = schedule(state.t)
            if cmd is not None:
                state.vehicle_x, state.vehicle_speed, state.vehicle_mass = cmd
        if observer is not None:
            dq_before = state.dq.copy()
            step(model, state)
            observer(i, state, (state.dq - dq_before) / dt)
        else:
            step(model, state)
        disp = node_displacements(model, state.q)
        acc.update(disp, state.vehicle_x, state.t)
        max_stops = max(max_stops, int(np.count_nonzero(state.stop_side)))
        if keep_history:
            t_hist[i], x_hist[i], d_hist[i] = state.t, state.vehicle_x, disp
        if progress is not None and (i % PROGRESS_EVERY_STEPS == 0 or i == n_steps):
            progress((i - reported) * model.dt)
            reported = i
    return disp, max_stops


def _compiled_loop(model, state, acc, n_steps, keep_history, hist, progress):
    """The same steps in compiled chunks of ``PROGRESS_EVERY_STEPS`` (progress and
    KeyboardInterrupt between chunks); the state is written back at the end (also on an
    error or an interrupt). Returns what :func:`_python_loop` returns."""
    ensure_loaded('fast')      # the compile notice, on a fresh cache
    from floating_bridge_twin.core.engines.fast_crossing import CompiledCrossing
    t_hist, x_hist, d_hist = hist
    run = CompiledCrossing(model, state, node_x=acc.node_x, half_footprint_m=acc.half_footprint,
                           accumulation=acc.accumulation, accumulation_time=acc.accumulation_time,
                           minimum=acc.minimum, maximum=acc.maximum, t_hist=t_hist,
                           x_hist=x_hist, d_hist=d_hist, keep_history=keep_history)
    disp = d_hist[0].copy()
    try:
        for i0 in range(1, n_steps + 1, PROGRESS_EVERY_STEPS):
            i1 = min(i0 + PROGRESS_EVERY_STEPS, n_steps + 1)
            run.advance(i0, i1)
            disp = run.displacements
            if progress is not None:
                progress((i1 - i0) * model.dt)
    finally:
        run.finish()
    return disp, run.max_stops


def write_csv(result: SimulationResult, path: str | Path) -> None:
    """History as CSV: ``t, vehicle_x, node_0 .. node_N`` (s, m, m)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    n = result.disp.shape[1]
    with p.open('w', newline='') as f:
        w = csv.writer(f)
        w.writerow(['t', 'vehicle_x'] + [f'node_{j}' for j in range(n)])
        data = np.column_stack([result.t, result.vehicle_x, result.disp])
        for row in data:
            w.writerow([f'{row[0]:.6f}', f'{row[1]:.6f}'] + [f'{v:.9e}' for v in row[2:]])
