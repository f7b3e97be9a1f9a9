"""Where the twin's recorded messages go: the MCAP recorder, its writer thread, one batch per tick.

:class:`RecordingSink` opens the :class:`~floating_bridge_twin.io.recorder.McapRecorder`
under ``record_dir`` and hands serialised messages (bytes) to the
:class:`~floating_bridge_twin.io.record_writer.RecordWriter` thread: inside a tick they are
collected and handed over in one batch at the tick's end, so the writer's Python work
(GIL) runs in the idle rest of the period. A recording that fails stops; the twin goes
on unrecorded and reports it (:meth:`RecordingSink.health_values`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from floating_bridge_twin.core.errors import BridgeTwinError, RecordingError
from floating_bridge_twin.io.record_writer import RecordWriter

__all__ = ['RecordingSink']


class RecordingSink:
    """The twin's recording (or none). ``log(level, text, **limits)`` (a
    :class:`~floating_bridge_twin.runtime.log.LimitedLog`) reports;
    ``on_error(err)`` is also called when the writer thread fails."""

    def __init__(self, log: Callable[..., None], on_error: Callable[[Exception], None]):
        self.recorder = None
        #: Why recording is off although record_path is set (refused path, open failed).
        self.error: str | None = None
        self._writer = None
        self._batch: list | None = None
        self._log = log
        self._on_error_cb = on_error

    def open(self, record_path: str, *, record_dir: str, overwrite: bool, max_bytes: int,
             max_duration_s: float, metadata: dict, topics: dict) -> None:
        """Open the recorder for ``topics`` (name -> message type). An existing file
        (without ``overwrite``) stops the start (RecordingError); a path outside
        ``record_dir`` or a file that cannot be created leaves the twin running
        unrecorded, with :attr:`error` (or the recorder's ``failed``) reported."""
        from floating_bridge_twin.io.recorder import McapRecorder
        raw = Path(record_path).expanduser()
        if record_dir:
            root = Path(record_dir).expanduser().resolve()
            p = (raw if raw.is_absolute() else root / raw).resolve()
        else:
            p = raw.resolve()
            root = p.parent
        if root != p and p.is_relative_to(root) and p.exists() and not overwrite:
            raise RecordingError(f'record_path {str(p)!r} already exists; choose a new name '
                                 'or set record_overwrite:=true to replace it')
        try:
            recorder = McapRecorder(
                raw if record_dir else p, root_dir=root, overwrite=bool(overwrite),
                max_bytes=max_bytes or None,
                max_duration_ns=int(round(max_duration_s * 1e9)) or None, metadata=metadata)
        except RecordingError as err:       # outside record_dir, a directory ...
            self.error = f'record_path refused: {err}'
            self._log('error', f'{self.error}; the twin runs unrecorded')
            return
        self.recorder = recorder
        for t, typ in topics.items():
            recorder.register(t, typ)
        try:
            recorder.open()
        except RecordingError as err:       # unwritable directory, disk full
            self._log('error', f'recording failed: {err}; the twin runs unrecorded')
            return
        self._writer = RecordWriter(recorder, on_error=self._on_error)

    @property
    def active(self) -> bool:
        """True while messages are recorded (a recorder that has not failed or closed)."""
        rec = self.recorder
        return rec is not None and rec.failed is None and not rec.closed

    def record(self, topic: str, raw: bytes, t_ns: int) -> None:
        """Record one serialised message at log time ``t_ns`` (ns, clamped at 0)."""
        if not self.active:
            return
        t = max(int(t_ns), 0)
        if self._writer is not None:    # written by the recorder thread (record_writer.py)
            if self._batch is not None:     # inside a tick: handed over at its end
                self._batch.append((topic, raw, t))
            else:
                self._writer.put(topic, raw, t)
            return
        try:
            self.recorder.write(topic, raw, log_time_ns=t)
        except BridgeTwinError as err:
            self._on_error(err)

    def begin_tick(self) -> None:
        self._batch = []

    def end_tick(self) -> None:
        batch, self._batch = self._batch, None
        if batch and self._writer is not None:
            self._writer.put_batch(batch)

    def _on_error(self, err) -> None:
        self._log('error', f'recording failed: {err}; the twin keeps running unrecorded',
                  key='recording failed', once=True)
        self._on_error_cb(err)

    def finish(self) -> None:
        """Drain the writer and finish the file (idempotent)."""
        if self._writer is not None and not self._writer.close():
            self._log('error', 'recording: the writer thread did not drain in time')
        rec = self.recorder
        if rec is not None and not rec.closed:
            try:
                rec.finish()
                self._log('info', f'recording finished: {rec.path} '
                                  f'({rec.message_count} messages)')
            except BridgeTwinError as err:
                self._log('error', f'finishing the recording failed: {err}')

    @property
    def failed(self) -> str | None:
        """Why recording stopped or never started (None: fine, or no recording asked)."""
        return self.error or (self.recorder.failed if self.recorder is not None else None)

    def health_values(self) -> list:
        """(key, value) pairs for node health."""
        kv = []
        rec = self.recorder
        if rec is not None:
            kv.append(('recording', str(rec.path)))
            kv.append(('recording_files', str(len(rec.paths))))
            if self._writer is not None:
                kv.append(('recording_queue', str(self._writer.pending)))
                kv.append(('recording_dropped', str(self._writer.dropped)))
        return kv
