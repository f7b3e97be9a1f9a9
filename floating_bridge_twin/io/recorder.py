"""MCAP recording of the twin's topics (ros2msg schemas, CDR payloads), without rclpy.

:class:`McapRecorder` writes files that ``ros2 bag``, Foxglove, rosbags and rerun
open: profile ``ros2``, one ``ros2msg`` schema per message type (texts from
:mod:`floating_bridge_twin.io.msgdefs`, the layout rosbag2 itself writes), channels
with message encoding ``cdr``.  It takes CDR bytes only, written as they are: what the
node has anyway (``rclpy.serialization.serialize_message`` or the numpy encoders of
:mod:`floating_bridge_twin.io.cdr`), so there is one encode path.

Crash safety: chunks are small (64 KiB uncompressed by default) and a chunk is
also closed every ``flush_interval_ns`` of log time or wall time (0.5 s by
default); the file object is flushed after every chunk, so a SIGKILL loses at
most the chunk in progress.  :func:`~floating_bridge_twin.io.recover.recover` reads
such a truncated file back and can rewrite it as a finished MCAP.

Failure policy: an ``OSError`` while writing (disk full, unwritable directory)
raises :class:`~floating_bridge_twin.core.errors.RecordingError` once and marks the
recorder ``failed``; later writes are no-ops returning ``False`` so the node
keeps running.  The file is cut back to the end of the last complete write, so it
holds only messages counted as written (less the chunk that was being written).
"""

from __future__ import annotations

import dataclasses
import io
import numbers
import os
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from mcap.writer import CompressionType
from mcap.writer import Writer as _McapWriter

from floating_bridge_twin.core.errors import ConfigError, InputError, RecordingError
from floating_bridge_twin.io.msgdefs import MSGDEFS, normalize_type

__all__ = ['DEFAULT_CHUNK_SIZE', 'DEFAULT_FLUSH_INTERVAL_NS', 'LIBRARY', 'CountingSink',
           'McapRecorder', 'close_quietly']

#: Uncompressed bytes after which a chunk is closed.
DEFAULT_CHUNK_SIZE = 64 * 1024
#: Log-time (and wall-time) interval after which a chunk is closed, ns.
DEFAULT_FLUSH_INTERVAL_NS = 500_000_000
#: Library string in the MCAP header.
LIBRARY = 'floating_bridge_twin (mcap-python)'

_UINT64_MAX = 2**64 - 1
_COMPRESSIONS = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                 'none': CompressionType.NONE, '': CompressionType.NONE}
# Per-message bytes of a Message record besides the payload (opcode, length, fixed fields).
_MESSAGE_OVERHEAD = 1 + 8 + 2 + 4 + 8 + 8
# ... plus its entry in the chunk's MessageIndex record (log time, offset).
_INDEX_OVERHEAD = 16
# Upper bounds used by the size estimate: Chunk + ChunkIndex records per chunk, and the
# fixed part of the summary (DataEnd, Statistics, SummaryOffsets, Footer, magic).
_CHUNK_OVERHEAD = 200
_SUMMARY_FIXED = 600


class CountingSink:
    """File wrapper handed to the mcap writer: counts bytes, so ``tell`` costs nothing."""

    def __init__(self, fileobj: io.BufferedWriter) -> None:
        self._f = fileobj
        self.bytes_written = 0

    def write(self, data: bytes) -> int:
        self._f.write(data)
        self.bytes_written += len(data)
        return len(data)

    def tell(self) -> int:
        return self.bytes_written

    def flush(self) -> None:
        self._f.flush()

    def close(self) -> None:
        self._f.close()


@dataclasses.dataclass
class _Topic:
    msg_type: str
    channel_metadata: dict[str, str]


@dataclasses.dataclass
class _OpenFile:
    path: Path
    sink: CountingSink
    writer: _McapWriter
    channel_ids: dict[str, int]
    schema_ids: dict[str, int] = dataclasses.field(default_factory=dict)
    messages: int = 0
    first_log_ns: int | None = None     # smallest log time in the file (ns)
    last_log_ns: int | None = None      # largest log time in the file (ns)
    pending_bytes: int = 0          # uncompressed bytes in the chunk in progress
    summary_bytes: int = _SUMMARY_FIXED   # estimate of what finish() will add
    last_flush_log_ns: int | None = None
    last_flush_wall: float = 0.0
    bytes_at_last_write: int = 0


def _check_time(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise InputError(
            f'{name} must be an int number of nanoseconds, got {value!r} '
            f'({type(value).__name__})')
    value = int(value)
    if not 0 <= value <= _UINT64_MAX:
        raise InputError(f'{name} must be in [0, 2**64) ns, got {value} ns')
    return value


def _check_positive_int(name: str, value: Any, unit: str) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value <= 0:
        raise ConfigError(f'{name} must be a positive int ({unit}) or None, got {value!r}')
    return int(value)


def _check_metadata(name: Any, data: Any) -> dict[str, str]:
    if not isinstance(name, str) or not name:
        raise InputError(f'metadata name must be a non-empty str, got {name!r}')
    if not isinstance(data, Mapping):
        raise InputError(f'metadata {name!r} must be a mapping of str to str, got '
                         f'{type(data).__name__}')
    out: dict[str, str] = {}
    for key, value in data.items():
        if not isinstance(key, str) or not isinstance(value, str):
            raise InputError(
                f'metadata {name!r}: key {key!r} -> {value!r} is not str -> str '
                '(convert numbers with str() or json.dumps())')
        out[key] = value
    return out


def _is_cdr(data: bytes) -> bool:
    # Encapsulation header: 0x00, kind (0 CDR_BE, 1 CDR_LE, 2/3 PL_CDR, 6..11 XCDR2), 2 options.
    return len(data) >= 4 and data[0] == 0 and data[1] <= 0x0B


class McapRecorder:
    """Writes ROS 2 topics to MCAP, with small chunks, rotation and a no-crash failure mode.

    :param path: file to write (``.mcap``); parent directories are created.
    :param overwrite: replace an existing file; otherwise an existing file is an error.
    :param chunk_size: uncompressed bytes after which a chunk is written (default 64 KiB).
    :param metadata: ``{name: {key: value}}`` MCAP metadata records written at the start
        of every file (see :meth:`add_metadata`).
    :param root_dir: if given, ``path`` (relative paths are taken relative to it) must
        resolve inside this directory; ``..`` and symlinks out of it are refused.
    :param max_bytes: rotate to ``<stem>_001.mcap``, ``_002`` ... before a file would
        exceed this many bytes (a conservative estimate that includes indexes and the
        summary; with compression files end up smaller; a single message larger than the
        limit still gets a file of its own).
    :param max_duration_ns: rotate when a file's log-time span would reach this length.
    :param flush_interval_ns: close the chunk in progress when this much log time or
        wall time has passed since the last one (bounds SIGKILL loss; None: size only).
    :param compression: ``'zstd'`` (default), ``'lz4'`` or ``'none'``, per chunk.

    Use as a context manager or call :meth:`open` then :meth:`close`::

        with McapRecorder('out/run.mcap', metadata={'params': {'rate': '100.0'}}) as rec:
            rec.register('poses', 'geometry_msgs/msg/PoseArray')
            rec.write('poses', serialize_message(msg), log_time_ns=clock_ns)
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        overwrite: bool = False,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        metadata: Mapping[str, Mapping[str, str]] | None = None,
        root_dir: str | os.PathLike[str] | None = None,
        max_bytes: int | None = None,
        max_duration_ns: int | None = None,
        flush_interval_ns: int | None = DEFAULT_FLUSH_INTERVAL_NS,
        compression: str = 'zstd',
    ) -> None:
        self._chunk_size = _check_positive_int('chunk_size', chunk_size, 'bytes')
        if self._chunk_size is None:
            raise ConfigError('chunk_size must be a positive int (bytes), got None')
        self._max_bytes = _check_positive_int('max_bytes', max_bytes, 'bytes')
        self._max_duration_ns = _check_positive_int('max_duration_ns', max_duration_ns, 'ns')
        self._flush_interval_ns = _check_positive_int('flush_interval_ns', flush_interval_ns,
                                                      'ns')
        if compression not in _COMPRESSIONS:
            raise ConfigError(f"compression must be 'zstd', 'lz4' or 'none', got {compression!r}")
        self._compression = _COMPRESSIONS[compression]
        self._overwrite = bool(overwrite)
        self._path = self._resolve_path(path, root_dir)
        if self._path.is_dir():
            raise RecordingError(f'recording path {str(self._path)!r} is a directory')
        if self._path.exists() and not self._overwrite:
            raise RecordingError(
                f'recording file {str(self._path)!r} already exists; '
                'pass overwrite=True to replace it')
        self._metadata: list[tuple[str, dict[str, str]]] = []
        if metadata is not None and not isinstance(metadata, Mapping):
            raise InputError('metadata must be a mapping {name: {key: value}}, got '
                             f'{type(metadata).__name__}')
        for name, data in (metadata or {}).items():
            self._metadata.append((name, _check_metadata(name, data)))
        self._topics: dict[str, _Topic] = {}
        self._counts: dict[str, int] = {}
        self._paths: list[Path] = []
        self._file: _OpenFile | None = None
        self._opened = False
        self._closed = False
        self._lock = threading.RLock()
        #: None while healthy; after a write error, the reason (str).
        self.failed: str | None = None

    # ------------------------------------------------------------------ properties
    @property
    def path(self) -> Path:
        """The first (not rotated) file path, absolute."""
        return self._path

    @property
    def paths(self) -> list[Path]:
        """Every file opened so far, in order (rotations included)."""
        return list(self._paths)

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic, over all files."""
        with self._lock:
            return dict(self._counts)

    @property
    def message_count(self) -> int:
        """Messages written in total, over all files."""
        with self._lock:
            return sum(self._counts.values())

    @property
    def is_open(self) -> bool:
        return self._file is not None

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def topics(self) -> dict[str, str]:
        """Registered topic -> message type."""
        return {t: r.msg_type for t, r in self._topics.items()}

    # ------------------------------------------------------------------ lifecycle
    def open(self) -> McapRecorder:
        """Create the file and write header, metadata, schemas and channels. Idempotent.

        Raises RecordingError (and marks the recorder failed) if the file cannot be created.
        """
        with self._lock:
            if self._closed:
                raise RecordingError(f'recorder for {str(self._path)!r} is closed; '
                                     'create a new McapRecorder')
            if self._opened:
                return self
            self._opened = True
            try:
                self._file = self._open_file(self._path)
            except RecordingError as err:
                self.failed = str(err)
                raise
            return self

    def finish(self) -> None:
        """Write the summary and footer and close the file. Idempotent; safe after failure."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            current, self._file = self._file, None
            if current is None:
                return
            if self.failed is not None:
                close_quietly(current.sink)
                return
            try:
                current.writer.finish()
                current.sink.flush()
                current.sink.close()
            except OSError as err:
                close_quietly(current.sink)
                self.failed = f'finishing {str(current.path)!r} failed: {err}'
                raise RecordingError(self.failed) from err

    close = finish

    def __enter__(self) -> McapRecorder:
        return self.open()

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        self.finish()

    def __repr__(self) -> str:
        state = 'failed' if self.failed else 'closed' if self._closed else (
            'open' if self._file else 'new')
        return f'McapRecorder({str(self._path)!r}, {state}, {self.message_count} messages)'

    # ------------------------------------------------------------------ registration
    def register(self, topic: str, msg_type: str, *,
                 channel_metadata: Mapping[str, str] | None = None) -> None:
        """Declare ``topic`` with a bundled message type such as ``'std_msgs/msg/Float64'``.

        May be called before or after :meth:`open`.  Registering a topic again with the
        same type is a no-op; with another type it is an InputError.
        """
        if not isinstance(topic, str) or not topic:
            raise InputError(f'topic must be a non-empty str, got {topic!r}')
        try:
            full = normalize_type(msg_type)
        except ValueError as err:
            raise InputError(f'topic {topic!r}: {err}') from err
        if full not in MSGDEFS:
            raise InputError(
                f'topic {topic!r}: no bundled definition for message type {msg_type!r}; '
                f'known: {", ".join(sorted(MSGDEFS))}')
        meta = _check_metadata(f'channel metadata of {topic}', channel_metadata or {})
        with self._lock:
            known = self._topics.get(topic)
            if known is not None:
                if known.msg_type != full:
                    raise InputError(f'topic {topic!r} is already registered as '
                                     f'{known.msg_type}, not {full}')
                return
            self._topics[topic] = _Topic(full, meta)
            self._counts.setdefault(topic, 0)
            if self._file is not None and self.failed is None:
                try:
                    self._register_in(self._file, topic)
                except OSError as err:
                    self._fail(f'registering {topic!r} in {str(self._file.path)!r}', err)

    def add_metadata(self, name: str, data: Mapping[str, str]) -> bool:
        """Add an MCAP metadata record (repeated in every rotated file).

        Returns False (and writes nothing) when the recorder has failed.
        """
        record = _check_metadata(name, data)
        with self._lock:
            self._metadata.append((name, record))
            if self.failed is not None:
                return False
            if self._file is None:
                if self._closed:
                    raise RecordingError(f'recorder for {str(self._path)!r} is closed')
                return True                      # written when the file is opened
            try:
                self._file.writer.add_metadata(name, record)
                self._file.summary_bytes += 9 + 20 + len(name)
                self._file.sink.flush()
            except OSError as err:
                self._fail(f'writing metadata {name!r} to {str(self._file.path)!r}', err)
            return True

    # ------------------------------------------------------------------ writing
    def write(self, topic: str, message: Any, log_time_ns: int,
              publish_time_ns: int | None = None, *, sequence: int = 0) -> bool:
        """Write one message; return True when written, False when the recorder has failed.

        :param message: CDR ``bytes`` / ``bytearray`` / ``memoryview``, written as they are.
        :param log_time_ns: receive / record time, int ns (sim time under use_sim_time).
        :param publish_time_ns: int ns; defaults to ``log_time_ns``.
        :raises InputError: bad timestamp, unknown topic, a payload that is not CDR bytes.
        :raises RecordingError: on the write that hits an OSError (then failed is set),
            or when the recorder was never opened / is closed.
        """
        log_time = _check_time('log_time_ns', log_time_ns)
        publish_time = log_time if publish_time_ns is None else _check_time(
            'publish_time_ns', publish_time_ns)
        if isinstance(sequence, bool) or not isinstance(sequence, numbers.Integral) or not (
                0 <= sequence < 2**32):
            raise InputError(f'sequence must be an int in [0, 2**32), got {sequence!r}')
        with self._lock:
            if self.failed is not None:
                return False
            if self._file is None:
                state = 'closed' if self._closed else 'not open; call open() first'
                raise RecordingError(f'recorder for {str(self._path)!r} is {state}')
            reg = self._topics.get(topic)
            if reg is None:
                raise InputError(f'topic {topic!r} is not registered; call '
                                 'register(topic, msg_type) first')
            data = self._payload(topic, reg.msg_type, message)
            try:
                if self._should_rotate(log_time, len(data)):
                    self._rotate()
                self._add(self._file, topic, data, log_time, publish_time, int(sequence))
            except OSError as err:          # includes RecordingError from a rotation
                where = self._file.path if self._file is not None else self._paths[-1]
                self._fail(f'writing {topic!r} to {str(where)!r}', err)
            self._counts[topic] += 1
            return True

    def flush(self) -> None:
        """Close the chunk in progress and flush it to the operating system."""
        with self._lock:
            if self._file is None or self.failed is not None:
                return
            try:
                self._flush_chunk(self._file, None)
            except OSError as err:
                self._fail(f'flushing {str(self._file.path)!r}', err)

    # ------------------------------------------------------------------ internals
    @staticmethod
    def _resolve_path(path: Any, root_dir: Any) -> Path:
        try:
            raw = Path(path).expanduser()
        except TypeError as err:
            raise RecordingError(f'recording path must be a str or path, got {path!r}') from err
        if str(path) == '':
            raise RecordingError('recording path is empty')
        if root_dir is None:
            return raw.resolve()
        root = Path(root_dir).expanduser().resolve()
        target = (raw if raw.is_absolute() else root / raw).resolve()
        if target == root or not target.is_relative_to(root):
            raise RecordingError(
                f'recording path {str(path)!r} resolves to {str(target)!r}, which is outside '
                f'root_dir {str(root)!r}')
        return target

    def _rotated_path(self, index: int) -> Path:
        suffix = self._path.suffix or '.mcap'
        return self._path.with_name(f'{self._path.stem}_{index:03d}{suffix}')

    def _open_file(self, path: Path) -> _OpenFile:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise RecordingError(
                f'cannot create directory {str(path.parent)!r} for recording: {err}') from err
        try:
            fileobj = open(path, 'wb' if self._overwrite else 'xb')  # noqa: SIM115
        except FileExistsError as err:
            raise RecordingError(f'recording file {str(path)!r} already exists; '
                                 'pass overwrite=True to replace it') from err
        except OSError as err:
            raise RecordingError(f'cannot create recording file {str(path)!r}: {err}') from err
        sink = CountingSink(fileobj)
        self._paths.append(path)
        try:
            writer = _McapWriter(sink, chunk_size=self._chunk_size,
                                 compression=self._compression, enable_crcs=True,
                                 enable_data_crcs=True)    # readers check both (mcap_read)
            writer.start(profile='ros2', library=LIBRARY)
            opened = _OpenFile(path, sink, writer, {}, last_flush_wall=time.monotonic())
            for name, record in self._metadata:
                writer.add_metadata(name, record)
                opened.summary_bytes += 9 + 20 + len(name)     # MetadataIndex
            for topic in self._topics:
                self._register_in(opened, topic)
            sink.flush()
            opened.bytes_at_last_write = sink.bytes_written
        except OSError as err:
            close_quietly(sink)
            raise RecordingError(f'cannot write recording file {str(path)!r}: {err}') from err
        return opened

    def _register_in(self, opened: _OpenFile, topic: str) -> None:
        reg = self._topics[topic]
        schema_id = opened.schema_ids.get(reg.msg_type)
        if schema_id is None:
            text = MSGDEFS[reg.msg_type].encode('utf-8')
            schema_id = opened.writer.register_schema(reg.msg_type, 'ros2msg', text)
            opened.schema_ids[reg.msg_type] = schema_id
            size = 9 + 2 + 12 + len(reg.msg_type) + len('ros2msg') + len(text)
            opened.pending_bytes += size        # in the next chunk ...
            opened.summary_bytes += size        # ... and repeated in the summary
        opened.channel_ids[topic] = opened.writer.register_channel(
            topic, 'cdr', schema_id, dict(reg.channel_metadata))
        size = 9 + 4 + 12 + len(topic) + 3 + sum(
            8 + len(k) + len(v) for k, v in reg.channel_metadata.items())
        opened.pending_bytes += size
        opened.summary_bytes += size + 16       # + its count in the Statistics record

    @staticmethod
    def _payload(topic: str, msg_type: str, message: Any) -> bytes:
        if not isinstance(message, (bytes, bytearray, memoryview)):
            raise InputError(
                f'message for topic {topic!r} ({msg_type}) must be CDR bytes '
                '(rclpy.serialization.serialize_message or floating_bridge_twin.io.cdr), '
                f'got {type(message).__name__}')
        data = bytes(message)
        if not _is_cdr(data):
            raise InputError(
                f'raw payload for topic {topic!r} ({msg_type}) does not start with a CDR '
                f'encapsulation header: {data[:4]!r} ({len(data)} bytes)')
        return data

    def _should_rotate(self, log_time: int, size: int) -> bool:
        current = self._file
        if current is None or current.messages == 0:
            return False
        if self._max_duration_ns is not None and current.first_log_ns is not None:
            # The span of log times, not the distance from the first message: a message
            # may be older than the first one (inputs logged at their receive time).
            span = max(log_time, current.last_log_ns) - min(log_time, current.first_log_ns)
            if span >= self._max_duration_ns:
                return True
        if self._max_bytes is not None:
            estimate = (current.sink.bytes_written + current.pending_bytes
                        + current.summary_bytes + size + _MESSAGE_OVERHEAD + _INDEX_OVERHEAD
                        + _CHUNK_OVERHEAD)
            if estimate > self._max_bytes:
                return True
        return False

    def _rotate(self) -> None:
        old = self._file
        assert old is not None
        try:
            old.writer.finish()
            old.sink.flush()
            old.sink.close()
        except OSError:
            close_quietly(old.sink)
            raise
        finally:
            self._file = None
        # RecordingError is an OSError: write() turns it into the failed state.
        self._file = self._open_file(self._rotated_path(len(self._paths)))

    def _add(self, opened: _OpenFile, topic: str, data: bytes, log_time: int,
             publish_time: int, sequence: int) -> None:
        opened.writer.add_message(channel_id=opened.channel_ids[topic], log_time=log_time,
                                  data=data, publish_time=publish_time, sequence=sequence)
        opened.messages += 1
        if opened.first_log_ns is None or log_time < opened.first_log_ns:
            opened.first_log_ns = log_time
        if opened.last_log_ns is None or log_time > opened.last_log_ns:
            opened.last_log_ns = log_time
        if opened.last_flush_log_ns is None:
            opened.last_flush_log_ns = log_time
        if opened.sink.bytes_written != opened.bytes_at_last_write:
            # The writer closed a chunk (size limit): push it to the OS now.
            opened.sink.flush()
            opened.pending_bytes = 0
            opened.summary_bytes += _CHUNK_OVERHEAD
            opened.bytes_at_last_write = opened.sink.bytes_written
            opened.last_flush_log_ns = log_time
            opened.last_flush_wall = time.monotonic()
            return
        opened.pending_bytes += len(data) + _MESSAGE_OVERHEAD + _INDEX_OVERHEAD
        interval = self._flush_interval_ns
        if interval is not None and (
                log_time - opened.last_flush_log_ns >= interval
                or (time.monotonic() - opened.last_flush_wall) * 1e9 >= interval):
            self._flush_chunk(opened, log_time)

    @staticmethod
    def _flush_chunk(opened: _OpenFile, log_time: int | None) -> None:
        opened.writer.flush()           # closes the chunk in progress, flushes the stream
        if opened.pending_bytes:
            opened.summary_bytes += _CHUNK_OVERHEAD
        opened.pending_bytes = 0
        opened.bytes_at_last_write = opened.sink.bytes_written
        if log_time is not None:
            opened.last_flush_log_ns = log_time
        opened.last_flush_wall = time.monotonic()

    def _fail(self, what: str, err: OSError) -> None:
        self.failed = f'{what} failed: {err}'
        current, self._file = self._file, None
        if current is not None:
            close_quietly(current.sink)
            # Cut the file back to the end of the last write that fully succeeded: a write
            # that failed part-way may still have put a whole chunk (with the message whose
            # write raised) on disk, and the file must hold only messages counted as
            # written.  Shrinking a file works on a full disk and past a size limit.
            try:
                if current.path.stat().st_size > current.bytes_at_last_write:
                    os.truncate(current.path, current.bytes_at_last_write)
            except OSError:
                pass
        raise RecordingError(
            f'{self.failed}; recording stopped, later writes are ignored') from err


def close_quietly(sink: CountingSink) -> None:
    """Close after a write error: a second error while closing adds nothing."""
    try:
        sink.close()
    except OSError:
        pass

