"""Recording off the node's timer thread: a bounded queue drained by one writer thread.

Closing, compressing and flushing an MCAP chunk takes up to tens of milliseconds;
done inside a 10 ms tick it costs overruns. The node hands each serialised message
to :class:`RecordWriter` (microseconds) and a daemon thread writes it to the
:class:`~floating_bridge_twin.io.recorder.McapRecorder`. The queue is bounded
(``max_items``): if the disk stalls that long, new messages are dropped and
counted (``dropped``) rather than growing memory or blocking the twin. ``close``
drains what is queued, so a clean stop loses nothing; a SIGKILL loses at most
what was queued (milliseconds) on top of the recorder's unfinished chunk.

:meth:`RecordWriter.put_batch` queues several messages as one item (one queue slot,
one wake-up of the writer thread): the node hands over a tick's messages when the tick
is done, so the writer's Python work (which holds the GIL) runs in the idle part of
the period instead of interleaving with the tick.
"""

from __future__ import annotations

import queue
import threading
from typing import Callable

from floating_bridge_twin.core.errors import BridgeTwinError

__all__ = ['RecordWriter']

_STOP = object()


class RecordWriter:
    """Write ``(topic, cdr_bytes, log_time_ns)`` items to a recorder on a background thread.

    on_error(err) is called once, from the writer thread, when the recorder fails
    (disk full, unwritable); later items are discarded and counted in ``dropped``.
    """

    def __init__(self, recorder, *, max_items: int = 100_000,
                 on_error: Callable[[BaseException], None] | None = None):
        if max_items < 1:
            raise ValueError(f'max_items must be >= 1, got {max_items}')
        self.recorder = recorder
        self.on_error = on_error
        self.dropped = 0
        self.written = 0
        self.error: BaseException | None = None
        self._q: queue.Queue = queue.Queue(maxsize=max_items)
        self._closed = False
        self._thread = threading.Thread(target=self._run, name='twin-recorder', daemon=True)
        self._thread.start()

    @property
    def pending(self) -> int:
        """Items queued and not yet written."""
        return self._q.qsize()

    def put(self, topic: str, raw: bytes, log_time_ns: int) -> bool:
        """Queue one message; False (and counted in ``dropped``) if closed, failed or full."""
        if self._closed or self.error is not None:
            self.dropped += 1
            return False
        try:
            self._q.put_nowait((topic, raw, int(log_time_ns)))
            return True
        except queue.Full:
            self.dropped += 1
            return False

    def put_batch(self, items: list) -> bool:
        """Queue a list of ``(topic, cdr_bytes, log_time_ns)`` as one item (one slot of
        ``max_items``), written in order; False (all counted in ``dropped``) if closed,
        failed or full."""
        if not items:
            return True
        if self._closed or self.error is not None:
            self.dropped += len(items)
            return False
        try:
            self._q.put_nowait(items)
            return True
        except queue.Full:
            self.dropped += len(items)
            return False

    def _run(self):
        while True:
            item = self._q.get()
            if item is _STOP:
                return
            for one in (item if isinstance(item, list) else (item,)):
                self._write(*one)

    def _write(self, topic: str, raw: bytes, t_ns: int):
        if self.error is not None:
            self.dropped += 1
            return
        try:
            if self.recorder.write(topic, raw, log_time_ns=int(t_ns)):
                self.written += 1
            else:
                self.dropped += 1
        except BridgeTwinError as err:
            self.error = err
            self.dropped += 1
            if self.on_error is not None:
                try:
                    self.on_error(err)
                except Exception:  # noqa: BLE001 - a logging failure must not kill us
                    pass

    def close(self, timeout_s: float = 30.0) -> bool:
        """Drain the queue and stop the thread (idempotent); True if it stopped in time."""
        if not self._closed:
            self._closed = True
            self._q.put(_STOP)
        self._thread.join(timeout_s)
        return not self._thread.is_alive()
