"""Offline replay of a twin recording (MCAP) into rerun, on the recording's own time line.

:func:`replay` reads a recording written by the ``twin`` node (see
:mod:`floating_bridge_twin.io.mcap_read`) message by message and logs it to a
:class:`rerun.RecordingStream` (never the global one):

``bridge/pontoons``
    one box per pontoon per ``bridge/pontoon_poses`` frame: centre = the recorded
    centroid moved to the hull-box centre (``R(theta) (0, 0, D/2 - centroid_height)``,
    zero for the default model), rotation = the recorded quaternion; sizes static.
``bridge/hinges``
    the N-1 hinge points per frame; a hinge at its stop (``|theta_k - theta_k-1|``
    within ``STOP_TOLERANCE_RAD`` of the hinge play) is red and larger.
``bridge/water``, ``bridge/vehicle``, ``bridge/hill``
    the still-water surface z = 0 (static); the vehicle as a box on the deck at each
    ``vehicle/position`` (height and tilt from the latest poses); an arrow pointing
    at the accumulation hill (``accumulation_x_m`` of ``bridge/wave_warning``, when
    ``accumulation_m >= HILL_MIN_M``), labelled with its height, coloured by the
    warning level.
``timeseries/...``
    node displacements (m, one entity, one series per node; the ``nodes`` chosen are
    visible, the others one click away in the legend), vehicle speed (m/s), position
    (m), mass (t), accumulation height (m), deck grade (%), hinges at stops, warning
    level (0 OK, 1 WARN, 2 ERROR) and advised speed (m/s).
``log/warnings``, ``log/health``
    a text line at every change of the wave-warning level and of the health status.

Two time lines: ``time`` (the MCAP log time, an absolute timestamp) and ``t``
(seconds since the first message with a non-zero log time).  Dense data are sent
with ``send_columns`` in batches of ``batch_frames`` frames, so memory stays
bounded whatever the file's length.  Reading problems are
:class:`~floating_bridge_twin.core.errors.BagError`; a truncated file (killed writer)
replays up to its last complete chunk, a corrupt one up to the damage (the
summary says so).

No rclpy import: decoding is mcap_ros2's (through ``recording.read_messages``). The
scene is built by :mod:`floating_bridge_twin.viz.scene` (geometry in
:mod:`~floating_bridge_twin.viz.geometry`); a ``simulate --csv`` history goes through
:mod:`~floating_bridge_twin.viz.csv_replay`.
"""

from __future__ import annotations

import ast
import math
import os
import uuid
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import rerun as rr

from floating_bridge_twin.core.errors import BagError, BridgeTwinError, InputError
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.io.mcap_read import read_messages, read_metadata
from floating_bridge_twin.viz.csv_replay import is_csv, replay_csv
from floating_bridge_twin.viz.scene import DEFAULT_NODES, MARKERS_TOPIC, Scene, blueprint
from floating_bridge_twin.viz.summary import Progress, ReplaySummary

__all__ = ['APP_ID', 'model_from_metadata', 'replay', 'replay_to_stream']

APP_ID = 'floating_bridge_twin'


def _literal(text: str) -> Any:
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def model_from_metadata(meta: dict[str, dict[str, str]]) -> BridgeModel | None:
    """The BridgeModel stored by the twin (the ``floating_bridge_twin.model`` metadata record,
    keys ``section.key``), or None when the recording has none."""
    rec = meta.get('floating_bridge_twin.model')
    if not rec:
        return None
    nested: dict[str, dict[str, Any]] = {}
    for key, value in rec.items():
        section, _, name = key.partition('.')
        nested.setdefault(section, {})[name] = _literal(value)
    try:
        return BridgeModel.from_dict(nested, source='recording metadata floating_bridge_twin.model')
    except (BridgeTwinError, TypeError, ValueError) as err:
        raise BagError(f'the model stored in the recording is invalid: {err}') from err


def _summary_info(path: Path) -> tuple[list[str] | None, int | None, bool]:
    """(topics, last log time ns, finished) from the MCAP summary, if readable."""
    from mcap.reader import make_reader
    try:
        with open(path, 'rb') as f:
            f.seek(-8, os.SEEK_END)
            if f.read(8) != b'\x89MCAP0\r\n':
                return None, None, False
            f.seek(0)
            summary = make_reader(f).get_summary()
    except Exception:       # noqa: BLE001 - any unreadable summary: stream instead
        return None, None, False
    if summary is None:
        return None, None, False
    topics = sorted({c.topic for c in summary.channels.values()})
    end = summary.statistics.message_end_time if summary.statistics else None
    return topics, end, True


def _check_window(start_s: float | None, end_s: float | None) -> None:
    for name, v in (('start', start_s), ('end', end_s)):
        if v is not None and not math.isfinite(v):
            raise InputError(f'--{name} must be a finite number of seconds, got {v!r}')
    if start_s is not None and end_s is not None and not end_s > start_s:
        raise InputError(f'--end ({end_s:g} s) must be after --start ({start_s:g} s)')


def replay_to_stream(path: str | os.PathLike[str], rec: rr.RecordingStream, *,
                     nodes: Sequence[int] = DEFAULT_NODES, start_s: float | None = None,
                     end_s: float | None = None, batch_frames: int = 500,
                     progress: bool = False, progress_stream=None,
                     config: str | os.PathLike[str] | None = None) -> ReplaySummary:
    """Log the recording at ``path`` into ``rec`` (already connected to its sink).

    ``path`` is a twin recording (MCAP) or a ``simulate --csv`` history (see
    :func:`~floating_bridge_twin.viz.csv_replay.replay_csv`; its bridge comes from ``config``, default the bundled
    ``reference_50t.yaml``).

    :param nodes: node indices (0..N) whose displacement series are visible by default.
    :param start_s, end_s: time window, s on the ``t`` time line (since the first message).
    :param batch_frames: pose frames per ``send_columns`` batch (bounds memory).
    :raises BagError: missing / non-MCAP / unreadable file, or nothing readable at all.
    :raises InputError: bad window or node indices.
    """
    _check_window(start_s, end_s)
    if isinstance(batch_frames, bool) or not isinstance(batch_frames, int) or batch_frames < 1:
        raise InputError(f'batch_frames must be a positive int, got {batch_frames!r}')
    p = Path(path)
    if is_csv(p):
        return replay_csv(p, rec, nodes, start_s, end_s, batch_frames, config,
                          progress, progress_stream)
    meta = read_metadata(p)                  # BagError for a missing / non-MCAP file
    model = model_from_metadata(meta)
    summary = ReplaySummary(path=p, model_from_recording=model is not None)
    topics, end_ns, finished = _summary_info(p)
    summary.complete = finished
    wanted = None if topics is None else [t for t in topics if not t.endswith(MARKERS_TOPIC)]
    state = Scene(rec, model, nodes, batch_frames, summary)
    bar = None
    t0 = None
    try:
        for topic, log_ns, msg in read_messages(p, topics=wanted):
            if log_ns == 0:
                summary.skipped_before_clock += 1
                continue
            if t0 is None:
                t0 = log_ns
                summary.t0_ns = t0
                state.start(t0)
                if progress:
                    total = None if end_ns is None else (end_ns - t0) * 1e-9
                    if end_s is not None:
                        total = end_s if total is None else min(total, end_s)
                    bar = Progress(total, progress_stream)
            t_s = (log_ns - t0) * 1e-9
            if start_s is not None and t_s < start_s:
                continue
            if end_s is not None and t_s > end_s:
                if finished:
                    break               # log-time order: nothing later is wanted
                continue
            state.handle(topic, log_ns, msg)
            summary.messages += 1
            summary.counts[topic] = summary.counts.get(topic, 0) + 1
            summary.first_s = t_s if summary.first_s is None else min(summary.first_s, t_s)
            summary.last_s = t_s if summary.last_s is None else max(summary.last_s, t_s)
            if bar is not None:
                bar.update(t_s, summary.messages)
    except BagError as err:
        if summary.messages == 0:
            raise
        summary.error = str(err)
    finally:
        state.flush()
        if bar is not None:
            bar.update(summary.last_s or 0.0, summary.messages, final=True)
    if summary.messages == 0 and summary.error is None:
        raise BagError(f'{str(p)!r} holds no replayable message'
                       + ('' if start_s is None and end_s is None else
                          ' in the window --start/--end'))
    return summary


def viewer_executable() -> str | None:
    """The rerun viewer installed beside this Python (the rerun-sdk wheel puts ``rerun`` in
    the environment's scripts directory): ``bin/`` of ``sys.executable`` (not resolved:
    a venv's python is a link), then ``sysconfig``'s scripts path, then ``PATH``; None if
    none is found (rerun then searches ``PATH`` itself and says it is missing)."""
    import shutil
    import sys
    import sysconfig
    name = 'rerun.exe' if os.name == 'nt' else 'rerun'
    for d in (Path(sys.executable).parent, sysconfig.get_path('scripts')):
        if d:
            cand = Path(d) / name
            if cand.is_file() and os.access(cand, os.X_OK):
                return str(cand)
    return shutil.which('rerun')


def replay(path: str | os.PathLike[str], *, rrd: str | os.PathLike[str] | None = None,
           spawn: bool = False, connect: str | None = None,
           nodes: Sequence[int] = DEFAULT_NODES, start_s: float | None = None,
           end_s: float | None = None, batch_frames: int = 500, progress: bool = False,
           progress_stream=None, config: str | os.PathLike[str] | None = None
           ) -> ReplaySummary:
    """Replay a recording to a ``.rrd`` file, a spawned viewer and/or a running viewer.

    With none of ``rrd``, ``spawn``, ``connect`` the data go to the default viewer address
    (``rerun+http://127.0.0.1:9876/proxy``).  The blueprint of :func:`blueprint` is sent as
    the default.  See :func:`replay_to_stream` for the other arguments and errors.
    """
    _check_window(start_s, end_s)
    p = Path(path)
    if not p.exists():
        raise BagError(f'recording {str(p)!r} does not exist')
    bp = blueprint(nodes)
    rec = rr.RecordingStream(APP_ID, recording_id=uuid.uuid4())
    try:
        sinks = []
        if rrd is not None:
            out = Path(rrd)
            try:
                out.parent.mkdir(parents=True, exist_ok=True)
            except OSError as err:
                raise InputError(f'--rrd {str(out)!r}: cannot create its directory: {err}') \
                    from err
            sinks.append(rr.FileSink(str(out)))
        try:
            if spawn:
                rr.spawn(connect=False, executable_path=viewer_executable(), recording=rec)
            if connect is not None or spawn or rrd is None:
                sinks.append(rr.GrpcSink(connect) if connect else rr.GrpcSink())
            if len(sinks) == 1 and rrd is not None:
                rec.save(str(rrd), default_blueprint=bp)
            else:
                rec.set_sinks(*sinks, default_blueprint=bp)
        except (RuntimeError, ValueError, OSError) as err:
            what = (f'--connect {connect!r}' if connect else '--spawn' if spawn
                    else f'--rrd {str(rrd)!r}')
            raise InputError(f'{what}: {err}') from err
        summary = replay_to_stream(p, rec, nodes=nodes, start_s=start_s, end_s=end_s,
                                   batch_frames=batch_frames, progress=progress,
                                   progress_stream=progress_stream, config=config)
    except BaseException:
        _close(rec)
        raise
    err = _close(rec)
    if err is not None:
        where = connect or ('the spawned viewer' if spawn else str(rrd))
        raise InputError(f'could not deliver the replay to {where}: {err}') from err
    return summary


def _close(rec: rr.RecordingStream) -> Exception | None:
    """Flush and disconnect; return the sink's error (viewer unreachable) instead of raising."""
    err = None
    try:
        rec.flush()
    except RuntimeError as e:       # gRPC sink that never connected
        err = e
    try:
        rec.disconnect()
    except RuntimeError as e:
        err = err or e
    return err
