"""What a replay reports: the summary of what it logged, and a one-line progress bar."""

from __future__ import annotations

import sys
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
    """The replay's progress bar (tqdm) on a text stream: replayed s of recording time out
    of ``total_s`` (None: unknown, a counter), with the messages read; redrawn at most 4
    times a second; closed by the ``final`` update."""

    def __init__(self, total_s: float | None, stream=None) -> None:
        from tqdm import tqdm
        self._bar = tqdm(total=total_s if total_s and total_s > 0 else None,
                         file=stream or sys.stderr, desc='replay', unit='s',
                         mininterval=0.25, dynamic_ncols=True,
                         bar_format='{desc} {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} s '
                                    '[{elapsed}<{remaining}]{postfix}'
                         if total_s and total_s > 0 else
                         '{desc} {n:.1f} s [{elapsed}]{postfix}')

    def update(self, t_s: float, messages: int, final: bool = False) -> None:
        """Replayed up to ``t_s`` (s of recording time), ``messages`` read so far."""
        b = self._bar
        b.set_postfix_str(f'{messages} messages', refresh=False)
        if t_s > b.n:
            b.update(t_s - b.n)
        if final:
            b.close()
