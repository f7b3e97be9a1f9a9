"""The twin's log with rate limits: a message kind at most once, or at most every few seconds.

The twin reports through a plain ``log(level, text)`` callable (the node passes its rclpy
logger; default: Python logging); :class:`LimitedLog` adds the limits in front of it, so
a flood of bad inputs or a failing disk gives a few lines, not one per message.
"""

from __future__ import annotations

import logging
import time
from typing import Callable

__all__ = ['LimitedLog', 'python_log']


def python_log(level: str, text: str) -> None:
    """``log`` through Python logging (level 'info', 'warning' or 'error')."""
    getattr(logging.getLogger('floating_bridge_twin.twin'), level)(text)


class LimitedLog:
    """``log(level, text, key=None, every_s=0.0, once=False)``: messages of one ``key`` go
    out at most once (``once``) or at most every ``every_s`` seconds of ``clock``
    (monotonic s); without a key every message goes out."""

    def __init__(self, log: Callable[[str, str], None] = python_log,
                 clock: Callable[[], float] = time.monotonic):
        self._log, self._clock = log, clock
        self._last: dict = {}           # key -> time (s) of its last message

    def __call__(self, level: str, text: str, *, key: str | None = None,
                 every_s: float = 0.0, once: bool = False) -> bool:
        """Log ``text`` unless its key's limit holds it back; True if it went out."""
        if key is not None:
            now = self._clock()
            last = self._last.get(key)
            if last is not None and (once or now - last < every_s):
                return False
            self._last[key] = now
        self._log(level, text)
        return True
