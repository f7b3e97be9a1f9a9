"""The node's ensemble Kalman filter in a child process, on the machine's other core.

At N = 15 with 32 members the assimilation costs about 0.4-1.3 s of CPU per second of
data (benchmarks/README.md, ``bench_estimator.py`` and ``bench_node_sensors.py``): more
than the 100 Hz tick's whole budget if it ran inside the tick. An
:class:`AssimilationWorker` runs the same
:class:`~floating_bridge_twin.runtime.assimilation.SensorAssimilator`, unchanged, in a
child process with its own interpreter, as :mod:`~floating_bridge_twin.runtime.advice_worker`
runs the speed advice: the node hands it the sensor messages and vehicle samples received
since the last request and the clock time to advance to, and picks the posterior up,
without blocking, in a later tick. The posterior then lags the clock by the
assimilator's latency window plus the child's time per request (``posterior_lag_s`` on
diagnostics).

The child is started with ``spawn`` (the parent runs middleware threads), serves one
request at a time over a pipe and exits when the pipe closes (a parent killed by SIGKILL
leaves no worker behind); it ignores SIGINT and is niced (``WORKER_NICE``): on a busy
machine the tick keeps its rate and the posterior lags instead. When its ensemble is built and its kernels are loaded it sends ``('ready', None)``
(:meth:`AssimilationWorker.wait_ready`). Requests: ``('batch', Batch)`` ->
``('ok', AssimilationSnapshot | None, rejected, busy_s)`` or ``('error', text)``;
``('reset', None)`` -> ``('ok', None, 0, 0.0)``. No rclpy here.
"""

from __future__ import annotations

import bisect
import os
import signal
import time
from dataclasses import dataclass

from floating_bridge_twin.core.errors import BridgeTwinError
from floating_bridge_twin.runtime.child_worker import ChildWorker

__all__ = ['AssimilationWorker', 'Batch', 'VehicleHistory', 'apply_batch']

#: niceness the child adds to itself: on a busy machine the node's tick keeps its rate
#: and the posterior lags instead (benchmarks/README.md, bench_node_sensors.py)
WORKER_NICE = 10


class VehicleHistory:
    """The vehicle's samples ``(t s, x m, speed m/s)`` on the assimilation's time base, as
    the twin's tracker gave them at its ticks (mutable). ``self(t)`` is the latest sample
    at or before t advanced by its speed (the first one, moved back, before any): a
    vehicle that appears (from the far-off "no vehicle" place) is never interpolated
    across the jump."""

    def __init__(self):
        self._t: list[float] = []
        self._xv: list[tuple[float, float]] = []

    def add(self, t_s: float, x_m: float, speed_m_s: float) -> None:
        if self._t and t_s <= self._t[-1]:
            return                      # never out of order (the clock only advances)
        self._t.append(float(t_s))
        self._xv.append((float(x_m), float(speed_m_s)))

    def prune(self, before_s: float) -> None:
        """Forget the samples older than the last one at or before ``before_s`` (s)."""
        k = 0
        while k + 1 < len(self._t) and self._t[k + 1] <= before_s:
            k += 1
        if k:
            del self._t[:k], self._xv[:k]

    def __len__(self) -> int:
        return len(self._t)

    def __call__(self, t_s: float) -> tuple[float, float]:
        if not self._t:
            return -1.0e6, 0.0
        i = max(bisect.bisect_right(self._t, t_s) - 1, 0)
        x, v = self._xv[i]
        return x + v * (t_s - self._t[i]), v


@dataclass
class Batch:
    """One request: ``messages`` [('imu', stamp s, pontoon, ax, az, gy) | ('gnss', stamp
    s, x m, z m)], ``vehicle`` [(t s, x m, speed m/s)], advance to ``t_s`` (s), the
    warning's ``warn_m`` and ``lookahead_m`` (m) and the vehicle's place now ``x_m`` (m)
    for the snapshot."""

    messages: list
    vehicle: list
    t_s: float
    warn_m: float
    lookahead_m: float
    x_m: float


def apply_batch(sa, history: VehicleHistory, batch: Batch):
    """Feed ``batch`` to the assimilator ``sa``; returns (snapshot or None if nothing was
    analysed or forecast, messages it refused). The inline path and the child run this
    same function (the same posterior either way)."""
    for t, x, v in batch.vehicle:
        history.add(t, x, v)
    before = sa.rejected
    for m in batch.messages:
        if m[0] == 'imu':
            sa.add_imu(m[1], m[2], m[3], m[4], m[5])
        else:
            sa.add_gnss(m[1], m[2], m[3])
    sa.warn_m, sa.lookahead_m = batch.warn_m, batch.lookahead_m
    t_before = sa.est.t
    analyses = sa.advance(batch.t_s, history)
    history.prune(sa.est.t - 1.0)
    # the members' exceedance after an analysis only (20 Hz by default): the M detector
    # measures cost more than the rest of the snapshot
    snap = sa.snapshot(batch.x_m, probability=analyses > 0) if sa.est.t != t_before else None
    return snap, sa.rejected - before


def _serve(conn, build: dict) -> None:
    """The child's loop: one batch per request until the pipe closes or None comes."""
    from floating_bridge_twin.analysis.estimation.sensors import SensorLayout
    from floating_bridge_twin.core.model import BridgeModel
    from floating_bridge_twin.runtime.assimilation import SensorAssimilator
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        os.nice(WORKER_NICE)
    except OSError:
        pass
    model = BridgeModel.from_dict(build['model'], source='assimilation worker')
    layout = SensorLayout.from_mapping(build['layout'], source='assimilation worker')

    def make():
        return SensorAssimilator(model, layout, build['settings'], **build['kw'])

    try:
        # a scratch ensemble stepped once: the compiled kernels load (or compile) now,
        # before the node's first tick, not in the first request
        warm = make()
        warm.est.forecast_to(warm.est.dt)
        warm.snapshot(0.0)
        sa = make()
    except BridgeTwinError as err:
        sa = None
        failure = f'{type(err).__name__}: {err}'
    try:
        conn.send(('ready', None))
    except (EOFError, OSError):
        return
    history = VehicleHistory()
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        kind, body = msg
        t0 = time.perf_counter()
        try:
            if sa is None:
                out = ('error', failure)
            elif kind == 'reset':
                sa, history = make(), VehicleHistory()
                out = ('ok', None, 0, 0.0)
            else:
                snap, rejected = apply_batch(sa, history, body)
                out = ('ok', snap, rejected, time.perf_counter() - t0)
        except BridgeTwinError as err:
            out = ('error', f'{type(err).__name__}: {err}')
        except Exception as err:              # noqa: BLE001 - reported, the node goes on
            out = ('error', f'unexpected {type(err).__name__}: {err}')
        try:
            conn.send(out)
        except (EOFError, OSError):
            return


class AssimilationWorker(ChildWorker):
    """One child process running a SensorAssimilator for (model, layout, settings, kw).

    ``submit(kind, body)`` starts a request when none is in flight (False otherwise);
    ``poll()`` returns the finished reply once, else None; ``close()`` is idempotent.
    """

    label = 'assimilation worker'

    def __init__(self, model, layout, settings, **kw):
        build = {'model': model.to_dict(), 'layout': layout.to_mapping(),
                 'settings': settings, 'kw': kw}
        super().__init__(_serve, (build,), 'twin-assimilation')
        self.ready = False

    def wait_ready(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` (s) for the child's ready message; whether it came
        (if not, :meth:`poll` takes it later)."""
        if not self.ready and not self._closed:
            try:
                if self._conn.poll(timeout_s):
                    self.ready = self._conn.recv()[0] == 'ready'
            except (EOFError, OSError):
                return False
        return self.ready

    def submit(self, kind: str, body) -> bool:
        if self._closed:
            raise BridgeTwinError('AssimilationWorker.submit after close()')
        if self.busy:
            return False
        try:
            self._conn.send((kind, body))
        except (OSError, EOFError) as err:       # the child is gone: the caller fails over
            raise BridgeTwinError(f'{self.label} gone ({type(err).__name__})') from err
        self._sent()
        return True

    def _receive(self, timeout_s: float):
        out = self._conn.recv()
        if out[0] == 'ready':                 # came after wait_ready gave up: the reply next
            self.ready = True
            if not self._conn.poll(timeout_s):
                return None
            out = self._conn.recv()
        return out
