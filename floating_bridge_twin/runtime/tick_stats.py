"""Timing statistics of the twin's ticks: wall time ring (p50 / p99), overrun log, lag.

Fixed numpy rings, so a tick allocates nothing for its bookkeeping.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ['TickStats', 'TICK_WINDOW', 'OVERRUN_LOG']

#: Tick wall times kept for the p50 / p99 on diagnostics (ticks).
TICK_WINDOW = 1000
#: Overrun ticks kept for :meth:`TickStats.overrun_ticks_ns` (ticks).
OVERRUN_LOG = 4096


class TickStats:
    """Counters of the ticks' timing: ``overruns`` (ticks whose wall time exceeded the
    period, not under sim time, plus ticks that dropped steps), ``late_ticks`` (ticks that
    ended more than one period behind the clock), ``lag_ms`` / ``max_lag_ms`` (simulated
    time behind the clock at the end of the last tick / at worst, ms), the largest tick
    wall time (us) and the mean core step time (us)."""

    def __init__(self):
        self.overruns = 0
        self.late_ticks = 0
        self.lag_ms = 0.0
        self.max_lag_ms = 0.0
        self.tick_us_max = 0.0
        self._step_us_sum = 0.0
        self._step_us_n = 0
        self._tick_us = np.zeros(TICK_WINDOW)
        self._tick_i = 0
        self._overrun_log = np.zeros((OVERRUN_LOG, 2), dtype=np.int64)   # start ns, wall ns
        self._overrun_i = 0

    @property
    def mean_step_us(self) -> float:
        """Mean wall time of one core step (us; nan before the first)."""
        return self._step_us_sum / self._step_us_n if self._step_us_n else math.nan

    @property
    def has_steps(self) -> bool:
        return self._step_us_n > 0

    def add_steps(self, n: int, wall_s: float) -> None:
        """``n`` core steps took ``wall_s`` (s) together."""
        self._step_us_sum += wall_s * 1e6
        self._step_us_n += n

    def end_tick(self, lag_ns: int, period_s: float, tick_s: float, mono0_ns: int,
                 overrun: bool) -> None:
        """Account one tick: lag of the simulation behind the clock at its end (ns), the
        period (s), its wall time (s), its start (time.monotonic_ns) and whether it
        counts as an overrun."""
        self.lag_ms = max(lag_ns, 0) * 1e-6
        if self.lag_ms > self.max_lag_ms:
            self.max_lag_ms = self.lag_ms
        if self.lag_ms > period_s * 1e3:
            self.late_ticks += 1
        tick_us = tick_s * 1e6
        self._tick_us[self._tick_i % TICK_WINDOW] = tick_us
        self._tick_i += 1
        if tick_us > self.tick_us_max:
            self.tick_us_max = tick_us
        if overrun:
            self.overruns += 1
            row = self._overrun_log[self._overrun_i % OVERRUN_LOG]
            row[0], row[1] = mono0_ns, int(tick_s * 1e9)
            self._overrun_i += 1

    def percentiles_us(self) -> dict:
        """Tick wall time (us) {50: p50, 99: p99} over the last TICK_WINDOW ticks (nan
        before the first)."""
        k = min(self._tick_i, TICK_WINDOW)
        if k == 0:
            return {50: math.nan, 99: math.nan}
        p50, p99 = np.percentile(self._tick_us[:k], (50.0, 99.0))
        return {50: float(p50), 99: float(p99)}

    def overrun_ticks_ns(self) -> np.ndarray:
        """(K, 2) int64: time.monotonic_ns() at the start and wall time (ns) of the last
        (up to OVERRUN_LOG) overrun ticks, oldest first."""
        k = min(self._overrun_i, OVERRUN_LOG)
        if self._overrun_i <= OVERRUN_LOG:
            return self._overrun_log[:k].copy()
        i = self._overrun_i % OVERRUN_LOG
        return np.concatenate([self._overrun_log[i:], self._overrun_log[:i]])
