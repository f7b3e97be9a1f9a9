"""Live views of a running twin for operators: what the node hands them each tick, and the fan-out.

The node (``ros/node.py``) builds one :class:`LiveViews` from its parameters
(``foxglove_port``, ``rerun_connect``) and calls :meth:`LiveViews.tick` with each tick's
outputs (the runtime's ``Outputs``: ``q``, ``kin``, ``vehicle_x_m``, ``has_vehicle``,
``assessment``, ``markers``) and the wave warning and node health exactly as it published
them (:func:`status_fields` of the DiagnosticStatus: level, name, message, hardware_id
and every key/value, so fields added to the warning reach the views unchanged). The
views draw at the markers rate (``outputs.markers``) from :class:`LiveFrame`, one pose
frame in the geometry of :mod:`floating_bridge_twin.viz.geometry` (the same as the
rerun replay's). No rclpy here; each view's library is imported only when it is asked for.

The tick only computes the frame (~0.1 ms at N = 15, 0.2 ms at N = 1000) and queues it:
the views build and send their messages in a worker thread (building a SceneUpdate of
1000 cubes or a rerun frame costs milliseconds, ``benchmarks/bench_live.py``), from a
queue of at most ``QUEUE_MAX`` items; when it is full (views slower than the ticks) new
items are dropped and counted (``dropped``).
"""

from __future__ import annotations

import math
import queue
import threading
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from floating_bridge_twin.core.state import node_displacements
from floating_bridge_twin.viz.geometry import centroids_from_chain

__all__ = ['LiveFrame', 'LiveViews', 'QUEUE_MAX', 'live_frame', 'status_fields']

#: Items (one per tick with something to show) the views' worker may lag behind.
QUEUE_MAX = 50


@dataclass(frozen=True)
class LiveFrame:
    """One pose frame of the bridge at clock time ``t_ns`` (ns): pontoon centroids (N, 3)
    m and pitch (N,) rad (frame ``frame_id``), node displacements (N + 1,) m, the vehicle
    (x m along the deck, NaN without one) and the detector's accumulation (height m, x m,
    distance ahead of the vehicle m)."""

    t_ns: int
    centroids_m: np.ndarray
    theta_rad: np.ndarray
    displacements_m: np.ndarray
    vehicle_x_m: float
    accumulation_m: float
    accumulation_x_m: float
    accumulation_ahead_m: float


def live_frame(model, outputs: Any, t_ns: int) -> LiveFrame:
    """The :class:`LiveFrame` of one tick's ``outputs`` (copied: the twin's arrays change)."""
    a = outputs.assessment
    vx = float(outputs.vehicle_x_m) if outputs.has_vehicle else math.nan
    return LiveFrame(int(t_ns), centroids_from_chain(model, outputs.kin),
                     np.array(outputs.kin.theta, dtype=float),
                     node_displacements(model, outputs.q), vx, float(a.accumulation_m),
                     float(a.accumulation_x_m), float(a.accumulation_x_m - a.vehicle_x_m))


def status_fields(status: Any) -> dict:
    """A diagnostic status (``diagnostic_msgs/DiagnosticStatus`` or anything with its
    attributes) as plain data: ``level`` (int 0..3), ``name``, ``message``,
    ``hardware_id`` and ``values`` (key -> value string, in order)."""
    level = status.level
    level = level[0] if isinstance(level, (bytes, bytearray)) else int(level)
    return {'level': level, 'name': str(status.name), 'message': str(status.message),
            'hardware_id': str(getattr(status, 'hardware_id', '')),
            'values': {str(kv.key): str(kv.value) for kv in status.values}}


class LiveViews:
    """The live views a node asked for: a Foxglove WebSocket server (``foxglove_port`` >
    0) and a rerun stream (``rerun_connect`` a URL). A view that fails to start or while
    running is logged once and dropped; the twin runs on.

    :param model: the bridge model; :param frame_id: the frame of every entity;
    :param name: the node's name (server name, rerun application); ``log(level, text)``.
    """

    def __init__(self, model, *, frame_id: str, name: str, foxglove_port: int = 0,
                 foxglove_host: str = '127.0.0.1', rerun_connect: str = '',
                 log: Callable[[str, str], None] | None = None):
        self.model, self.frame_id = model, frame_id
        self._log = log or (lambda level, text: None)
        self.views: list = []
        self.errors: list[str] = []
        if foxglove_port:
            self._start('Foxglove', lambda: _foxglove(model, frame_id, name, foxglove_host,
                                                      foxglove_port))
        if rerun_connect:
            self._start('rerun', lambda: _rerun(model, frame_id, name, rerun_connect))
        self._level = None
        self.dropped = 0
        self._queue: queue.Queue = queue.Queue(QUEUE_MAX)
        self._worker = None
        if self.views:
            self._worker = threading.Thread(target=self._work, name='live-views', daemon=True)
            self._worker.start()

    def _start(self, what: str, make: Callable[[], Any]) -> None:
        try:
            view = make()
        except Exception as err:        # noqa: BLE001 - a view never stops the twin
            self._fail(what, err, 'not started')
            return
        self.views.append(view)
        self._log('info', f'{what} live view: {view.describe()}')

    def _fail(self, what: str, err: Exception, how: str = 'stopped') -> None:
        text = f'{what} live view {how}: {type(err).__name__}: {err}'
        self.errors.append(text)
        self._log('error', text + '; the twin runs on without it')

    @property
    def active(self) -> bool:
        return bool(self.views)

    def tick(self, t_ns: int, outputs: Any, warning: dict | None = None,
             health: dict | None = None) -> None:
        """One tick: the warning and health when published (fields of
        :func:`status_fields`), the scene when the markers are due (queued for the views)."""
        if not self.views or outputs is None:
            return
        frame = live_frame(self.model, outputs, t_ns) if outputs.markers else None
        if warning is not None:
            self._level = warning['level']
        if frame is not None or warning is not None or health is not None:
            self._put((t_ns, frame, self._level, warning, health))

    def event(self, t_ns: int, status: dict) -> None:
        """A one-off status (a reset, a numerical error): shown as health."""
        if self.views:
            self._put((t_ns, None, self._level, None, status))

    def _put(self, item) -> None:
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            self.dropped += 1

    def _work(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            t_ns, frame, level, warning, health = item
            for view in list(self.views):
                try:
                    if warning is not None:
                        view.warning(t_ns, warning)
                    if health is not None:
                        view.health(t_ns, health)
                    if frame is not None:
                        view.scene(frame, level)
                except Exception as err:    # noqa: BLE001 - a view never stops the twin
                    self.views.remove(view)
                    self._fail(type(view).__name__, err)
                    _close(view)

    def close(self, timeout_s: float = 5.0) -> None:
        """Let the worker send what is queued (at most ``timeout_s``), then stop every
        view (idempotent)."""
        worker, self._worker = self._worker, None
        if worker is not None:
            try:
                self._queue.put(None, timeout=timeout_s)
            except queue.Full:
                pass
            worker.join(timeout=timeout_s)
        views, self.views = self.views, []
        for view in views:
            _close(view)


def _close(view) -> None:
    try:
        view.close()
    except Exception:                   # noqa: BLE001 - closing a broken view
        pass


def _foxglove(model, frame_id, name, host, port):
    from floating_bridge_twin.viz.foxglove_live import FoxgloveLive
    return FoxgloveLive(model, frame_id=frame_id, name=name, host=host, port=port)


def _rerun(model, frame_id, name, url):
    from floating_bridge_twin.viz.rerun_live import RerunLive
    return RerunLive(model, url, name=name)
