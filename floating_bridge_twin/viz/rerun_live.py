"""The rerun live view of a running twin: the replay's scene, streamed to a viewer as it happens.

:class:`RerunLive` opens a :class:`rerun.RecordingStream` (never the global one) to a
viewer URL (the node's ``rerun_connect``, e.g. ``rerun+http://127.0.0.1:9876/proxy``,
the address of ``rerun`` or of ``floating-bridge-twin replay --spawn``'s viewer) with the
replay's blueprint, and feeds the replay's :class:`~floating_bridge_twin.viz.scene.Scene`
(same entities, colours and time lines ``time`` / ``t``) from the live frames: pontoon
boxes and hinges, node displacements, the vehicle, the warning (series, text log, the
hill arrow) and node health. Frames are sent in batches of ``BATCH_FRAMES`` (0.5 s at
the default 10 Hz markers rate: one ``send_columns`` per entity costs ~1.5 ms, so one
per frame would cost ~8 ms a frame, ``benchmarks/bench_live.py``).

rerun's gRPC sink keeps whatever it cannot deliver in memory, so the view checks the
viewer's port: at start (unreachable: the view does not start) and every
``WATCH_EVERY_S`` from a thread; unreachable for ``UNREACHABLE_STOP_S`` and the view
stops (the node logs it), which bounds what is held to that many seconds of data.
"""

from __future__ import annotations

import math
import socket
import threading
import time
import uuid
from types import SimpleNamespace
from urllib.parse import urlsplit

import numpy as np
import rerun as rr

from floating_bridge_twin.viz.replay import APP_ID
from floating_bridge_twin.viz.scene import DEFAULT_NODES, Scene, blueprint
from floating_bridge_twin.viz.summary import ReplaySummary

__all__ = ['RerunLive', 'CLOSE_TIMEOUT_S', 'UNREACHABLE_STOP_S', 'WATCH_EVERY_S']

#: Longest wait (s) for the viewer to take the last data when the view closes.
CLOSE_TIMEOUT_S = 2.0
#: The viewer's port is probed this often (s); unreachable this long (s), the view stops.
WATCH_EVERY_S = 2.0
UNREACHABLE_STOP_S = 10.0
#: Pose frames per send_columns batch.
BATCH_FRAMES = 5
#: Port of a rerun URL without one (the viewer's default).
DEFAULT_PORT = 9876


def _address(url: str) -> tuple[str, int]:
    """(host, port) of a rerun gRPC URL such as ``rerun+http://127.0.0.1:9876/proxy``."""
    parts = urlsplit(url.replace('rerun+', '', 1))
    return parts.hostname or '127.0.0.1', parts.port or DEFAULT_PORT


def _reachable(address: tuple[str, int], timeout_s: float = 1.0) -> bool:
    try:
        with socket.create_connection(address, timeout=timeout_s):
            return True
    except OSError:
        return False


class _Watch(threading.Thread):
    """Probes the viewer's TCP port every WATCH_EVERY_S; ``last_ok`` (monotonic s)."""

    def __init__(self, address: tuple[str, int]):
        super().__init__(name='rerun-live-watch', daemon=True)
        self.address, self.last_ok = address, time.monotonic()
        self.stop = threading.Event()

    def run(self) -> None:
        while not self.stop.wait(WATCH_EVERY_S):
            if _reachable(self.address):
                self.last_ok = time.monotonic()


def _status(fields: dict) -> SimpleNamespace:
    """A DiagnosticStatus look-alike of :func:`~floating_bridge_twin.viz.live.status_fields`
    (what :meth:`Scene.handle` reads)."""
    return SimpleNamespace(level=int(fields['level']), name=fields['name'],
                           message=fields['message'],
                           values=[SimpleNamespace(key=k, value=v)
                                   for k, v in fields['values'].items()])


class RerunLive:
    """A live rerun stream of one bridge to the viewer at ``url``; ``sink``: another rerun
    sink instead (e.g. ``rr.FileSink(path)``, as the tests do)."""

    def __init__(self, model, url: str | None, *, name: str = 'twin', sink=None,
                 nodes=DEFAULT_NODES):
        self.model, self.url = model, url
        self._watch = None
        if sink is None:
            address = _address(url)
            if not _reachable(address):
                raise ConnectionError(f'no rerun viewer at {url} (start one: rerun, or '
                                      'floating-bridge-twin replay --spawn)')
            self._watch = _Watch(address)
            self._watch.start()
        self.rec = rr.RecordingStream(f'{APP_ID}_live', recording_id=uuid.uuid4())
        nodes = tuple(j for j in nodes if j <= model.pontoons)
        self.rec.set_sinks(sink if sink is not None else rr.GrpcSink(url),
                           default_blueprint=blueprint(nodes))
        self.rec.send_recording_name(f'{name} (live)')
        self.view_scene = Scene(self.rec, model, nodes, BATCH_FRAMES, ReplaySummary(path=None))
        self.frames = 0
        self._t0 = None

    def describe(self) -> str:
        return f'streaming to {self.url}' if self.url else 'streaming to a rerun sink'

    def _start(self, t_ns: int) -> None:
        if self._t0 is None:
            self._t0 = t_ns
            self.view_scene.start(t_ns)

    def _check(self) -> None:
        w = self._watch
        if w is not None and time.monotonic() - w.last_ok > UNREACHABLE_STOP_S:
            raise ConnectionError(f'the rerun viewer at {self.url} has been unreachable for '
                                  f'over {UNREACHABLE_STOP_S:g} s')

    def scene(self, frame, level) -> None:
        self._check()
        t = frame.t_ns
        self._start(t)
        s = self.view_scene
        h = 0.5 * frame.theta_rad
        quat = np.stack([np.zeros_like(h), np.sin(h), np.zeros_like(h), np.cos(h)], axis=1)
        first = s.n is None             # the scene's buffers exist after its first frame
        if not first:                   # buffered before the frame: sent with it
            s.displacements(t, frame.displacements_m)
        s.frame(t, frame.centroids_m, quat, frame.theta_rad)
        if first:
            s.displacements(t, frame.displacements_m)
        if math.isfinite(frame.vehicle_x_m):
            s.vehicle(t, frame.vehicle_x_m)
        s.at(t)
        s.hill(frame.accumulation_m, frame.accumulation_x_m, frame.accumulation_ahead_m, level)
        self.frames += 1
        if self.frames % BATCH_FRAMES == 0:
            s.flush()

    def warning(self, t_ns: int, fields: dict) -> None:
        self._start(t_ns)
        self.view_scene.handle('bridge/wave_warning', t_ns,
                               SimpleNamespace(status=[_status(fields)]))

    def health(self, t_ns: int, fields: dict) -> None:
        self._start(t_ns)
        self.view_scene.handle('diagnostics', t_ns, SimpleNamespace(status=[_status(fields)]))

    def close(self) -> None:
        """Send what is buffered (waiting at most ``CLOSE_TIMEOUT_S``) and disconnect; an
        unreachable viewer is not an error here (idempotent)."""
        if self._watch is not None:
            self._watch.stop.set()
        try:
            self.view_scene.flush()
            self.rec.flush(timeout_sec=CLOSE_TIMEOUT_S)
        except RuntimeError:            # the viewer never answered: nothing to deliver to
            pass
        finally:
            self.rec.disconnect()
