"""One child process serving requests over a pipe: the plumbing the node's workers share.

:class:`ChildWorker` starts ``target(conn, *args)`` with ``spawn`` (never ``fork``: the
parent runs middleware threads), keeps one request in flight (``busy``, counts and the
``time.monotonic`` of the last request), returns its reply without blocking
(:meth:`poll`) and closes idempotently: it sends ``None``, closes the pipe, waits
``CLOSE_TIMEOUT_S`` and terminates a child that is still there (also on exit of a
``with`` block). A child whose pipe closes exits, so a parent that dies (even by SIGKILL)
leaves no worker behind. The speed advice (:mod:`advice_worker`) and the sensor
assimilation (:mod:`assimilation_worker`) are its subclasses; what they send and how a
request starts is theirs. No rclpy here.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import time

__all__ = ['ChildWorker', 'CLOSE_TIMEOUT_S']

#: seconds :meth:`ChildWorker.close` waits for the child before terminating it
CLOSE_TIMEOUT_S = 2.0


class ChildWorker:
    """A child process ``name`` running ``target(conn, *args)``; ``label`` names it in the
    error replies (``'<label> gone (EOFError)'``)."""

    label = 'child worker'

    def __init__(self, target, args: tuple, name: str):
        ctx = mp.get_context('spawn')
        self._conn, child = ctx.Pipe(duplex=True)
        self._proc = ctx.Process(target=target, args=(child, *args), name=name, daemon=True)
        self._proc.start()
        child.close()
        self.busy = False
        self.submitted = self.finished = 0
        self.submitted_at_s = -math.inf        # time.monotonic of the last request
        self._closed = False

    @property
    def alive(self) -> bool:
        return not self._closed and self._proc.is_alive()

    def _sent(self) -> None:
        """Book a request just sent: one in flight."""
        self.busy = True
        self.submitted += 1
        self.submitted_at_s = time.monotonic()

    def _receive(self, timeout_s: float):
        """The next reply (the pipe has data); None if it was not one (a subclass's hook)."""
        return self._conn.recv()

    def poll(self, timeout_s: float = 0.0):
        """The reply to the request in flight if it has come (else None); a gone child
        gives ``('error', '<label> gone (...)')``."""
        if not self.busy or self._closed:
            return None
        try:
            if not self._conn.poll(timeout_s):
                return None
            out = self._receive(timeout_s)
            if out is None:
                return None
        except (EOFError, OSError) as err:
            self.busy = False
            return ('error', f'{self.label} gone ({type(err).__name__})')
        self.busy = False
        self.finished += 1
        return out

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self._conn.send(None)
        except (EOFError, OSError, BrokenPipeError):
            pass
        self._conn.close()
        self._proc.join(CLOSE_TIMEOUT_S)
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(CLOSE_TIMEOUT_S)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()
