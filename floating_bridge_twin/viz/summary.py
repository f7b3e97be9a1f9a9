"""What a replay reports: the summary of what it logged, and a one-line progress bar."""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ['Progress', 'ReplaySummary']


@dataclass
class ReplaySummary:
    """What :func:`floating_bridge_twin.viz.replay.replay_to_stream` logged."""

    path: Path
    messages: int = 0                       #: messages read (after the time window)
    frames: int = 0                         #: pontoon-pose frames logged
    counts: dict[str, int] = field(default_factory=dict)   #: messages logged per topic
    t0_ns: int | None = None                #: log time of t = 0 on the ``t`` time line
    first_s: float | None = None            #: first / last logged time, s on ``t``
    last_s: float | None = None
    complete: bool = True                   #: the file was a finished MCAP
    error: str | None = None                #: why reading stopped early (corrupt data)
    skipped_before_clock: int = 0           #: messages with log time 0 (before /clock)
    warnings: int = 0                       #: warning-level changes logged
    model_from_recording: bool = True       #: False: model defaults (no metadata)
    geometry: str | None = None             #: where the bridge came from, if not the file

    def describe(self) -> str:
        span = ('' if self.first_s is None else
                f', t = {self.first_s:.2f} .. {self.last_s:.2f} s')
        state = '' if self.complete else ' (truncated file: replayed up to its last chunk)'
        if self.frames == 0:
            note = ('; no bridge/pontoon_poses (a vehicle bag?): only the vehicle series; run '
                    'it through the twin (input_bag, record_path) to see the bridge')
        elif self.geometry:
            note = f'; {self.geometry}'
        elif not self.model_from_recording:
            note = '; no model in the recording: default geometry'
        else:
            note = ''
        return f'{self.messages} messages, {self.frames} pose frames{span}{state}{note}'


class Progress:
    """A one-line progress bar on a text stream (updates at most 4 times a second)."""

    def __init__(self, total_s: float | None, stream=None) -> None:
        self.total_s, self.stream = total_s, stream or sys.stderr
        self._last = 0.0
        self._t0 = time.perf_counter()

    def update(self, t_s: float, messages: int, final: bool = False) -> None:
        now = time.perf_counter()
        if not final and now - self._last < 0.25:
            return
        self._last = now
        rate = messages / max(now - self._t0, 1e-9)
        if self.total_s and self.total_s > 0:
            f = min(max(t_s / self.total_s, 0.0), 1.0)
            bar = '#' * int(30 * f) + '-' * (30 - int(30 * f))
            text = f'replay [{bar}] {100 * f:5.1f} % t = {t_s:8.1f} s'
        else:
            text = f'replay t = {t_s:8.1f} s'
        self.stream.write(f'\r{text}, {messages} messages, {rate:,.0f} msg/s')
        if final:
            self.stream.write('\n')
        self.stream.flush()
