"""Per-vehicle speed advice and the column's minimum spacing for a convoy (no rclpy).

When the ``convoy/vehicles`` input (io/contract.py) carries a column, the twin advises
each vehicle a speed and the column a minimum spacing with the offline functions of
:mod:`floating_bridge_twin.analysis.crossing_run` (those of the ``advise`` command):

- per vehicle: the highest speed whose whole full-step crossing of the unloaded bridge
  stays in the normal class, for that vehicle's mass alone
  (:func:`~floating_bridge_twin.analysis.crossing_run.advise_speed`, with the static
  table of the mass), in the order of the message's rows;
- the column speed: the slowest of those (a column drives at its slowest vehicle's pace);
- at the column speed, a column of K vehicles of the heaviest mass (conservative for a
  mixed column) run at each spacing of ``spacings_m``
  (:func:`~floating_bridge_twin.analysis.crossing_run.spacing_table`): ``min_spacing_m``,
  the smallest spacing from which on every spacing tried keeps the column normal (nan:
  none does), and each spacing's class; :meth:`ConvoyAdvice.spacing_class` gives the
  class at the column's own spacing (that of the largest spacing tried not above it).

All of it depends on the model and the column's masses only, never on the live state,
so it is computed once per composition (the masses in row order), in a child process
(a one-worker ``multiprocessing`` pool, spawned and niced, started at the first convoy;
closing terminates it, and a parent that dies leaves it to exit after its computation): ~17 s of CPU for 4 x 50 t on the reference bridge at ``dt_s``
4 ms and four spacings. The ticks only ask :meth:`ConvoyAdvisor.update` whether it has
come (never blocking).
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
from dataclasses import dataclass

import numpy as np

from floating_bridge_twin.analysis.crossing import CLASS_NAMES, NORMAL
from floating_bridge_twin.analysis.crossing_run import SPACINGS_M
from floating_bridge_twin.core.errors import BridgeTwinError, InputError

__all__ = ['ConvoyAdvice', 'ConvoyAdvisor', 'convoy_advice', 'column_spacing_m']

#: niceness of the convoy advice's child: the node's tick and the speed advice first
CONVOY_NICE = 10
#: a column's measured spacing within this of a spacing tried counts as that spacing (m):
#: dead-reckoned positions put a column at 30.5 m at 30.499999999999996 m
SPACING_TOL_M = 1.0e-3


@dataclass(frozen=True)
class ConvoyAdvice:
    """The advice for one column composition (SI units in the names).

    ``masses_kg`` (K,) and ``speeds_m_s`` (K,) per vehicle in the rows' order,
    ``feasible`` (K,) per vehicle (False: not even the floor keeps it normal),
    ``column_speed_m_s`` the slowest advised speed, ``min_spacing_m`` (nan: none of the
    spacings tried keeps the column normal), ``spacings`` ((spacing m, class), ...)
    ascending, ``reason`` why (the limiting vehicle's or spacing's run)."""

    masses_kg: tuple
    speeds_m_s: tuple
    feasible: tuple
    column_speed_m_s: float
    min_spacing_m: float
    spacings: tuple
    reason: str

    def spacing_class(self, spacing_m: float) -> int | None:
        """The class of the column at ``spacing_m`` (m, front to front): that of the
        largest spacing tried not above it (within SPACING_TOL_M); None below the smallest
        tried (unknown)."""
        cls = None
        for sp, c in self.spacings:
            if sp <= spacing_m + SPACING_TOL_M:
                cls = c
        return cls


def convoy_advice(model, masses_kg, *, spacings_m=SPACINGS_M, floor_m_s: float = 1.0,
                  top_m_s: float = 15.0, tol_m_s: float = 0.25, dt_s: float | None = 0.004,
                  every: int = 10) -> ConvoyAdvice:
    """The advice for a column of these masses (kg, row order) on ``model`` (module doc);
    ``dt_s`` the full-step runs' step (s; None: the model's), the other arguments those
    of :func:`~floating_bridge_twin.analysis.crossing_run.advise_speed`."""
    from floating_bridge_twin.analysis.crossing_run import advise_speed, spacing_table
    from floating_bridge_twin.analysis.static_table import StaticTable
    masses = tuple(float(m) for m in masses_kg)
    if not masses or not all(math.isfinite(m) and m > 0.0 for m in masses):
        raise InputError(f'masses_kg must be > 0 kg each, got {masses_kg!r}')
    tables = {m: StaticTable.for_model(model, [m]) for m in sorted(set(masses))}
    per = {m: advise_speed(model, tables[m], m, floor_m_s=floor_m_s, top_m_s=top_m_s,
                           tol_m_s=tol_m_s, dt_s=dt_s, every=every) for m in tables}
    speeds = tuple(float(per[m]['advised_speed_m_s']) for m in masses)
    slowest = min(tables, key=lambda m: (per[m]['advised_speed_m_s'], -m))
    v = float(per[slowest]['advised_speed_m_s'])
    heavy = max(masses)
    sp = spacing_table(model, tables[heavy], v, heavy, len(masses), spacings_m, dt_s=dt_s,
                       every=every)
    rows = tuple((float(r['spacing_m']), int(r['class'])) for r in sp['rows'])
    ms = float(sp['min_spacing_m'])
    why = f'{slowest / 1000:g} t sets the column speed {v:.2f} m/s ({_limit(per[slowest])}); '
    if len(masses) == 1:
        why += 'one vehicle: no spacing'
    elif math.isfinite(ms):
        why += f'{len(masses)} at {v:.2f} m/s stay normal from {ms:g} m on'
    else:
        bad = [r for r in sp['rows'] if r['class'] != NORMAL]
        why += (f'no spacing tried keeps {len(masses)} at {v:.2f} m/s normal (at '
                f'{bad[-1]["spacing_m"]:g} m: {bad[-1]["reason"]})')
    return ConvoyAdvice(masses, speeds, tuple(bool(per[m]['feasible']) for m in masses), v,
                        ms if len(masses) > 1 else math.nan, rows, why)


def _limit(adv: dict) -> str:
    """What limits one vehicle's advice: the slowest of its runs that left the normal
    class (the bisection's last run may be a normal one)."""
    bad = [r for r in adv['runs'] if r['class'] != NORMAL]
    if not bad:
        return 'normal up to the highest speed tried'
    r = min(bad, key=lambda r: r['speed_m_s'])
    return f"at {r['speed_m_s']:g} m/s: {r['reason']}"


def column_spacing_m(x_m) -> float:
    """The column's spacing (m): the smallest front-to-front gap between neighbours of
    the positions x (K,) m; nan for fewer than two vehicles."""
    x = np.sort(np.asarray(x_m, dtype=float))
    return float(np.min(np.diff(x))) if x.size > 1 else math.nan


def _nice(level: int = CONVOY_NICE) -> None:
    try:
        os.nice(level)
    except OSError:
        pass


def _compute(model_dict: dict, masses: tuple, options: dict) -> ConvoyAdvice:
    from floating_bridge_twin.core.model import BridgeModel
    model = BridgeModel.from_dict(model_dict, source='convoy advice')
    return convoy_advice(model, masses, **options)


class ConvoyAdvisor:
    """Keeps the convoy advice of the current composition (module doc).

    :meth:`update` with the column's masses (kg, row order) submits their advice to the
    child when it is not known nor in flight (one request at a time; a composition that
    changed meanwhile is asked next) and returns the advice of exactly these masses, or
    None while it is being computed. ``errors`` / ``last_error`` count and keep failed
    computations (a failed composition is not asked again); ``options`` go to
    :func:`convoy_advice`; ``nice``: the child's niceness increment (default
    CONVOY_NICE; 0 for a test that waits for the answer on a loaded machine).
    """

    def __init__(self, model, log=None, nice: int = CONVOY_NICE, **options):
        self.model, self.options, self._log = model, options, log
        self.nice = int(nice)
        self._pool = None
        self._done: dict = {}                 # masses -> ConvoyAdvice or error text
        self._flight = None                   # (masses, AsyncResult)
        self.errors = 0
        self.last_error: str | None = None
        self.completed = 0

    @staticmethod
    def key(masses_kg) -> tuple:
        return tuple(round(float(m), 3) for m in masses_kg)

    def update(self, masses_kg) -> ConvoyAdvice | None:
        k = self.key(masses_kg)
        self._collect()
        got = self._done.get(k)
        if got is None and self._flight is None:
            self._submit(k)
        return got if isinstance(got, ConvoyAdvice) else None

    def _submit(self, k: tuple) -> None:
        try:
            if self._pool is None:
                self._pool = mp.get_context('spawn').Pool(1, initializer=_nice,
                                                          initargs=(self.nice,))
            self._flight = (k, self._pool.apply_async(
                _compute, (self.model.to_dict(), k, self.options)))
        except (OSError, RuntimeError, ValueError) as err:
            self._fail(k, f'convoy advice process not started ({err})')

    def _collect(self) -> None:
        if self._flight is None or not self._flight[1].ready():
            return
        k, res = self._flight
        self._flight = None
        try:
            self._done[k] = res.get(0)
            self.completed += 1
        except BridgeTwinError as err:
            self._fail(k, f'{type(err).__name__}: {err}')
        except Exception as err:             # noqa: BLE001 - reported, the node goes on
            self._fail(k, f'unexpected {type(err).__name__}: {err}')

    def _fail(self, k: tuple, text: str) -> None:
        self._done[k] = text
        self.errors += 1
        self.last_error = text
        if self._log is not None:
            self._log('warning', f'convoy advice for {list(k)} kg failed: {text}')

    def keys(self, advice: ConvoyAdvice | None, spacing_m: float) -> dict:
        """Key/values (units in the names) for the wave warning: the column's measured
        spacing and, once computed, the column speed, the minimum spacing, the class at
        the column's spacing and why."""
        out = {'convoy_spacing_m': float(spacing_m),
               'convoy_advice_available': advice is not None}
        if advice is None:
            return out
        c = advice.spacing_class(spacing_m) if math.isfinite(spacing_m) else None
        out.update({'convoy_column_speed_m_s': advice.column_speed_m_s,
                    'convoy_min_spacing_m': advice.min_spacing_m,
                    'convoy_spacing_class': 'untried' if c is None else CLASS_NAMES[c],
                    'convoy_advice_reason': advice.reason})
        return out

    def close(self) -> None:
        """Stop the child (idempotent; a computation in flight is abandoned)."""
        pool, self._pool = self._pool, None
        self._flight = None
        if pool is not None:
            pool.terminate()
            pool.join()
