"""The rerun live view of a running twin: the replay's scene, streamed to a viewer as it happens.

:class:`RerunLive` opens a :class:`rerun.RecordingStream` (never the global one) to a
viewer URL (the node's ``rerun_connect``, e.g. ``rerun+http://127.0.0.1:9876/proxy``,
the address of ``rerun`` or of ``floating-bridge-twin replay --spawn``'s viewer) with the
replay's blueprint, and feeds the replay's :class:`~floating_bridge_twin.viz.scene.Scene`
(same entities, colours and time lines ``time`` / ``t``) from the live frames: pontoon
boxes and hinges, node displacements, the vehicle, the warning (series, text log, the
hill arrow) and node health. Frames are sent at the markers rate, one batch each.
"""

from __future__ import annotations

import math
import uuid
from types import SimpleNamespace

import numpy as np
import rerun as rr

from floating_bridge_twin.viz.replay import APP_ID
from floating_bridge_twin.viz.scene import DEFAULT_NODES, Scene, blueprint
from floating_bridge_twin.viz.summary import ReplaySummary

__all__ = ['RerunLive', 'CLOSE_TIMEOUT_S']

#: Longest wait (s) for the viewer to take the last data when the view closes.
CLOSE_TIMEOUT_S = 2.0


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
        self.rec = rr.RecordingStream(f'{APP_ID}_live', recording_id=uuid.uuid4())
        nodes = tuple(j for j in nodes if j <= model.pontoons)
        self.rec.set_sinks(sink if sink is not None else rr.GrpcSink(url),
                           default_blueprint=blueprint(nodes))
        self.rec.send_recording_name(f'{name} (live)')
        self.view_scene = Scene(self.rec, model, nodes, 1, ReplaySummary(path=None))
        self.frames = 0
        self._t0 = None

    def describe(self) -> str:
        return f'streaming to {self.url}' if self.url else 'streaming to a rerun sink'

    def _start(self, t_ns: int) -> None:
        if self._t0 is None:
            self._t0 = t_ns
            self.view_scene.start(t_ns)

    def scene(self, frame, level) -> None:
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
        if self.frames % 10 == 0:
            s.flush()

    def warning(self, t_ns: int, fields: dict) -> None:
        self._start(t_ns)
        self.view_scene.handle('bridge/wave_warning', t_ns, SimpleNamespace(status=[_status(fields)]))

    def health(self, t_ns: int, fields: dict) -> None:
        self._start(t_ns)
        self.view_scene.handle('diagnostics', t_ns, SimpleNamespace(status=[_status(fields)]))

    def close(self) -> None:
        """Send what is buffered (waiting at most ``CLOSE_TIMEOUT_S``) and disconnect; an
        unreachable viewer is not an error here (idempotent)."""
        try:
            self.view_scene.flush()
            self.rec.flush(timeout_sec=CLOSE_TIMEOUT_S)
        except RuntimeError:            # the viewer never answered: nothing to deliver to
            pass
        finally:
            self.rec.disconnect()
