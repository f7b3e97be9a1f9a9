"""MCAP recording of the twin's topics (ros2msg schemas, CDR payloads), without rclpy.

:class:`McapRecorder` writes files that ``ros2 bag``, Foxglove, rosbags and rerun
open: profile ``ros2``, one ``ros2msg`` schema per message type (texts from
:mod:`floating_bridge_twin.io.msgdefs`, the layout rosbag2 itself writes), channels
with message encoding ``cdr``.  A message is either raw CDR ``bytes`` (for
example from ``rclpy.serialization.serialize_message``, written as they are) or
a dict / object that mcap_ros2's encoder accepts.

Crash safety: chunks are small (64 KiB uncompressed by default) and a chunk is
also closed every ``flush_interval_ns`` of log time or wall time (0.5 s by
default); the file object is flushed after every chunk, so a SIGKILL loses at
most the chunk in progress.  :func:`recover` reads such a truncated file back
and can rewrite it as a finished MCAP.

Failure policy: an ``OSError`` while writing (disk full, unwritable directory)
raises :class:`~floating_bridge_twin.core.errors.RecordingError` once and marks the
recorder ``failed``; later writes are no-ops returning ``False`` so the node
keeps running.  Reading problems raise :class:`~floating_bridge_twin.core.errors.BagError`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import numbers
import os
import threading
import time
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from struct import error as StructError
from typing import Any, NamedTuple

from mcap.exceptions import EndOfFile, McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType
from mcap.writer import Writer as _McapWriter
from mcap_ros2.decoder import DecoderFactory
from rosbags.interfaces import Nodetype
from rosbags.typesys import get_types_from_msg

try:  # mcap_ros2 exposes its dict -> CDR encoder only through this module
    from mcap_ros2._dynamic import serialize_dynamic as _serialize_dynamic
except ImportError as _err:  # pragma: no cover - depends on the installed version
    raise ImportError(
        'floating_bridge_twin.recording needs mcap_ros2._dynamic.serialize_dynamic '
        '(mcap-ros2-support 0.5/0.6)') from _err

from floating_bridge_twin.core.errors import BagError, ConfigError, InputError, RecordingError
from floating_bridge_twin.io.msgdefs import MSGDEFS, normalize_type

__all__ = [
    'BoundedStream',
    'DEFAULT_CHUNK_SIZE', 'DEFAULT_FLUSH_INTERVAL_NS', 'McapRecorder', 'RecordedMessage',
    'RecoverySummary', 'read_messages', 'read_metadata', 'recover',
]

#: Uncompressed bytes after which a chunk is closed.
DEFAULT_CHUNK_SIZE = 64 * 1024
#: Log-time (and wall-time) interval after which a chunk is closed, ns.
DEFAULT_FLUSH_INTERVAL_NS = 500_000_000
#: Library string in the MCAP header.
LIBRARY = 'floating_bridge_twin.recording (mcap-python)'

_MAGIC = b'\x89MCAP0\r\n'
_UINT64_MAX = 2**64 - 1
_COMPRESSIONS = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                 'none': CompressionType.NONE, '': CompressionType.NONE}
# Largest decompressed chunk accepted when reading (bounds memory on corrupt input).
_MAX_CHUNK_BYTES = 1 << 30
# Per-message bytes of a Message record besides the payload (opcode, length, fixed fields).
_MESSAGE_OVERHEAD = 1 + 8 + 2 + 4 + 8 + 8
# ... plus its entry in the chunk's MessageIndex record (log time, offset).
_INDEX_OVERHEAD = 16
# Upper bounds used by the size estimate: Chunk + ChunkIndex records per chunk, and the
# fixed part of the summary (DataEnd, Statistics, SummaryOffsets, Footer, magic).
_CHUNK_OVERHEAD = 200
_SUMMARY_FIXED = 600


# ============================================================================ writing
class _Sink:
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
    sink: _Sink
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
        self._encoders: dict[str, tuple[Any, Any]] = {}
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
                _close_quietly(current.sink)
                return
            try:
                current.writer.finish()
                current.sink.flush()
                current.sink.close()
            except OSError as err:
                _close_quietly(current.sink)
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

        :param message: raw CDR ``bytes`` / ``bytearray`` / ``memoryview`` written as-is,
            or a dict / object for mcap_ros2's encoder (numpy arrays: pass ``.tolist()``).
        :param log_time_ns: receive / record time, int ns (sim time under use_sim_time).
        :param publish_time_ns: int ns; defaults to ``log_time_ns``.
        :raises InputError: bad timestamp, unknown topic, undecodable payload.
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
        sink = _Sink(fileobj)
        self._paths.append(path)
        try:
            writer = _McapWriter(sink, chunk_size=self._chunk_size,
                                 compression=self._compression, enable_crcs=True)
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
            _close_quietly(sink)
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

    def _payload(self, topic: str, msg_type: str, message: Any) -> bytes:
        if isinstance(message, (bytes, bytearray, memoryview)):
            data = bytes(message)
            if not _is_cdr(data):
                raise InputError(
                    f'raw payload for topic {topic!r} ({msg_type}) does not start with a CDR '
                    f'encapsulation header: {data[:4]!r} ({len(data)} bytes)')
            return data
        codec = self._encoders.get(msg_type)
        if codec is None:
            codec = (_serialize_dynamic(msg_type, MSGDEFS[msg_type])[msg_type],
                     get_types_from_msg(MSGDEFS[msg_type], msg_type))
            self._encoders[msg_type] = codec
        encoder, types = codec
        message = _prepare(message, msg_type, types, topic)
        try:
            return encoder(message)
        except Exception as err:  # the encoder raises ValueError, TypeError, struct.error...
            raise InputError(
                f'message for topic {topic!r} cannot be encoded as {msg_type}: {err} '
                '(fields are read by name from a dict or attributes; arrays must be '
                'lists, e.g. numpy .tolist())') from err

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
            _close_quietly(old.sink)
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
            _close_quietly(current.sink)
        raise RecordingError(
            f'{self.failed}; recording stopped, later writes are ignored') from err


def _prepare(value: Any, typename: str, types: Mapping[str, Any], where: str) -> Any:
    """Check a dict message's field names; turn numpy / array sequences into lists.

    mcap_ros2's encoder silently encodes a misspelt or missing field as its default
    and refuses numpy arrays, so dicts are walked first.  Objects (attribute access)
    are passed through unchanged.
    """
    if not isinstance(value, Mapping):
        return value
    fields = types[typename][1]
    names = [name for name, _ in fields]
    unknown = [key for key in value if key not in names]
    if unknown:
        raise InputError(f'{where}: {typename} has no field(s) {unknown}; its fields are '
                         f'{names}')
    out = {}
    for name, (kind, spec) in fields:
        if name in value:
            out[name] = _prepare_field(value[name], kind, spec, types, f'{where}.{name}')
    return out


def _prepare_field(value: Any, kind: int, spec: Any, types: Mapping[str, Any],
                   where: str) -> Any:
    if kind == Nodetype.NAME:
        return _prepare(value, spec, types, where)
    if kind == Nodetype.BASE:
        return value
    (inner_kind, inner_spec), _ = spec            # ARRAY / SEQUENCE: ((kind, spec), size)
    if hasattr(value, 'tolist') and not isinstance(value, (list, tuple, bytes, bytearray)):
        value = value.tolist()                     # numpy.ndarray, array.array
    if inner_kind == Nodetype.NAME and isinstance(value, (list, tuple)):
        return [_prepare(item, inner_spec, types, f'{where}[{i}]')
                for i, item in enumerate(value)]
    if isinstance(value, tuple):
        value = list(value)
    return value


def _close_quietly(sink: _Sink) -> None:
    try:
        sink.close()
    except OSError:
        pass


# ============================================================================ reading
class RecordedMessage(NamedTuple):
    """One decoded message: ``(topic, log_time_ns, message)``."""

    topic: str
    log_time_ns: int
    message: Any


@dataclasses.dataclass
class RecoverySummary:
    """What :func:`recover` found in a (possibly truncated) MCAP file."""

    path: Path
    counts: dict[str, int]                 #: recovered messages per topic
    message_count: int
    first_log_time_ns: int | None
    last_log_time_ns: int | None            #: largest log time recovered
    complete: bool                          #: the footer was reached (file was finished)
    error: str | None                       #: why reading stopped early, if it did
    skipped_chunks: int                     #: chunks dropped for a CRC / decompression error
    topics: dict[str, str]                  #: topic -> message type
    metadata: dict[str, dict[str, str]]
    out_path: Path | None = None            #: the rewritten, finished file, if requested


class BoundedStream:
    """Reader that never reads (or allocates) beyond the file's end and signals
    truncation as mcap's EndOfFile; shared by the recording and vehicle-bag readers."""

    def __init__(self, fileobj: io.BufferedReader, size: int) -> None:
        self._f = fileobj
        self._left = size

    def read(self, n: int = -1) -> bytes:
        if n is None or n < 0:
            n = self._left
        if n > self._left:
            raise EndOfFile()
        data = self._f.read(n)
        self._left -= len(data)
        if len(data) < n:
            raise EndOfFile()
        return data


def _open_mcap(path: Any) -> tuple[Path, io.BufferedReader, int]:
    try:
        p = Path(path)
    except TypeError as err:
        raise BagError(f'bag path must be a str or path, got {path!r}') from err
    if not p.exists():
        raise BagError(f'MCAP file {str(p)!r} does not exist')
    if p.is_dir():
        raise BagError(f'{str(p)!r} is a directory, not an MCAP file')
    try:
        fileobj = open(p, 'rb')  # noqa: SIM115
        size = os.fstat(fileobj.fileno()).st_size
        head = fileobj.read(8)
    except OSError as err:
        raise BagError(f'cannot read MCAP file {str(p)!r}: {err}') from err
    if size == 0:
        fileobj.close()
        raise BagError(f'MCAP file {str(p)!r} is empty')
    if head != _MAGIC:
        fileobj.close()
        what = 'truncated inside the magic bytes' if _MAGIC.startswith(head) else (
            'not an MCAP file (bad magic bytes)')
        raise BagError(f'{str(p)!r} is {what}: starts with {head!r}')
    fileobj.seek(0)
    return p, fileobj, size


class _Decoders:
    """Caches mcap_ros2 decoders per channel; turns schema problems into BagError."""

    def __init__(self, path: Path) -> None:
        self._path = path
        self._factory = DecoderFactory()
        self._by_channel: dict[int, Any] = {}

    def decode(self, schema: Schema | None, channel: Channel, message: Message) -> Any:
        decoder = self._by_channel.get(channel.id)
        if decoder is None:
            if schema is None:
                raise BagError(f'{str(self._path)!r}: topic {channel.topic!r} has no schema; '
                               'cannot decode it')
            try:
                # The vendored rosidl parser also prints its complaints to stderr; the
                # BagError below says it in one line.
                with contextlib.redirect_stderr(io.StringIO()):
                    decoder = self._factory.decoder_for(channel.message_encoding, schema)
            except Exception as err:  # vendored rosidl parser raises several types
                raise BagError(
                    f'{str(self._path)!r}: schema {schema.name!r} of topic {channel.topic!r} '
                    f'could not be parsed as ros2msg: {err}') from err
            if decoder is None:
                raise BagError(
                    f'{str(self._path)!r}: topic {channel.topic!r} uses message encoding '
                    f'{channel.message_encoding!r} with schema {schema.name!r} encoded '
                    f'{schema.encoding!r}; only cdr + ros2msg can be decoded')
            self._by_channel[channel.id] = decoder
        try:
            return decoder(message.data)
        except Exception as err:
            raise BagError(
                f'{str(self._path)!r}: message on {channel.topic!r} at log time '
                f'{message.log_time} ns does not decode as {schema.name if schema else "?"}: '
                f'{err}') from err


def _scan(path: Path, fileobj: io.BufferedReader, size: int, state: dict[str, Any],
          chunks: bool = True) -> Iterator[tuple[Schema | None, Channel, Message]]:
    """Stream records, tolerating a truncated tail; fill ``state`` as it goes.

    ``state`` gets: complete, error, skipped_chunks, metadata (list), schemas, channels.
    With ``chunks=False`` chunk contents are not decompressed (metadata-only scan).
    """
    stream = BoundedStream(fileobj, size)
    # No record_size_limit: BoundedStream refuses any read past the end of the file, so a
    # record longer than what is left reads as truncation and memory stays bounded.
    reader = StreamReader(stream, skip_magic=False, emit_chunks=True, validate_crcs=False,
                          record_size_limit=None)
    schemas: dict[int, Schema] = state.setdefault('schemas', {})
    channels: dict[int, Channel] = state.setdefault('channels', {})
    state.setdefault('metadata', [])
    state.update(complete=False, error=None, corrupt=False, skipped_chunks=0)
    records = reader.records
    first = True
    while True:
        try:
            record = next(records)
        except StopIteration:
            return
        except EndOfFile:
            state['error'] = ('file ends without a footer (not finished, e.g. SIGKILLed)'
                              if stream._left == 0 else
                              f'file ends inside a record at byte {size - stream._left} '
                              '(truncated, e.g. by SIGKILL)')
            if first:
                raise BagError(f'{str(path)!r} is truncated before its MCAP header') from None
            return
        except (McapError, ValueError, StructError, UnicodeDecodeError, OverflowError,
                MemoryError) as err:
            if first:
                raise BagError(f'{str(path)!r} is not a readable MCAP file: {err}') from err
            state['error'] = f'unreadable data after byte {size - stream._left}: {err}'
            state['corrupt'] = True
            return
        if first:
            first = False
            if not isinstance(record, Header):
                raise BagError(f'{str(path)!r} does not start with an MCAP header record')
        inner: Iterable[Any]
        if isinstance(record, Chunk):
            if not chunks:
                continue
            if record.uncompressed_size > _MAX_CHUNK_BYTES:
                state['skipped_chunks'] += 1
                state['error'] = (f'chunk claims {record.uncompressed_size} uncompressed '
                                  'bytes; skipped')
                continue
            try:
                inner = breakup_chunk(record, validate_crc=True)
            except Exception as err:   # CRC mismatch, zstd / lz4 error, inner framing error
                state['skipped_chunks'] += 1
                state['error'] = f'corrupt chunk skipped: {err}'
                continue
        else:
            inner = (record,)
        for item in inner:
            if isinstance(item, Schema):
                schemas[item.id] = item
            elif isinstance(item, Channel):
                channels[item.id] = item
            elif isinstance(item, Metadata):
                state['metadata'].append(item)
            elif isinstance(item, Footer):
                state['complete'] = True
            elif isinstance(item, Message):
                channel = channels.get(item.channel_id)
                if channel is None:
                    if state['skipped_chunks']:
                        state['lost'] = state.get('lost', 0) + 1
                        continue
                    raise BagError(f'{str(path)!r}: message refers to unknown channel '
                                   f'{item.channel_id} (no Channel record before it)')
                schema = schemas.get(channel.schema_id) if channel.schema_id else None
                if channel.schema_id and schema is None:
                    raise BagError(f'{str(path)!r}: topic {channel.topic!r} refers to unknown '
                                   f'schema {channel.schema_id}')
                yield schema, channel, item



def _paths_of(path: Any) -> list[Any]:
    if isinstance(path, (list, tuple)):
        if not path:
            raise BagError('no MCAP paths given')
        return list(path)
    return [path]


def read_messages(path: str | os.PathLike[str] | list | tuple,
                  topics: Iterable[str] | str | None = None, *,
                  allow_truncated: bool = True) -> Iterator[RecordedMessage]:
    """Yield ``(topic, log_time_ns, decoded_message)`` from one MCAP file or a list of them.

    A finished file is read through its summary (messages in log-time order).  A file
    without a valid summary (SIGKILLed recorder) is streamed in file order up to the last
    complete chunk, unless ``allow_truncated`` is False (then BagError).  Decoded messages
    are mcap_ros2 objects (attribute access: ``msg.data``, ``msg.poses[0].position.x``).
    """
    wanted = None if topics is None else ({topics} if isinstance(topics, str) else set(topics))
    for one in _paths_of(path):
        yield from _read_one(one, wanted, allow_truncated)


def _read_one(path: Any, wanted: set[str] | None, allow_truncated: bool
              ) -> Iterator[RecordedMessage]:
    p, fileobj, size = _open_mcap(path)
    with fileobj:
        decoders = _Decoders(p)
        summary = None
        if size >= 8 + 9 + 20 + 8:
            try:
                fileobj.seek(size - 8)
                tail = fileobj.read(8)
                fileobj.seek(0)
                if tail == _MAGIC:
                    reader = make_reader(fileobj, validate_crcs=True)
                    summary = reader.get_summary()
            except Exception:
                summary = None
        if summary is not None and summary.chunk_indexes:
            try:
                for schema, channel, message in reader.iter_messages(
                        topics=None if wanted is None else sorted(wanted),
                        log_time_order=True):
                    yield RecordedMessage(channel.topic, message.log_time,
                                          decoders.decode(schema, channel, message))
            except BagError:
                raise
            except Exception as err:
                raise BagError(f'{str(p)!r}: corrupt MCAP data: {err}') from err
            return
        fileobj.seek(0)
        state: dict[str, Any] = {}
        for schema, channel, message in _scan(p, fileobj, size, state):
            if wanted is None or channel.topic in wanted:
                yield RecordedMessage(channel.topic, message.log_time,
                                      decoders.decode(schema, channel, message))
        if state['corrupt'] or state['skipped_chunks']:
            raise BagError(f'{str(p)!r} is corrupt ({state["error"]}; '
                           f'{state["skipped_chunks"]} chunk(s) skipped); use recover() to '
                           'salvage the readable part')
        if not state['complete'] and not allow_truncated:
            raise BagError(f'{str(p)!r} is not a finished MCAP file '
                           f'({state["error"] or "no footer"}); use recover() to read it')


def read_metadata(path: str | os.PathLike[str]) -> dict[str, dict[str, str]]:
    """MCAP metadata records of a file (finished or truncated): ``{name: {key: value}}``.

    A name that occurs more than once keeps its last record.
    """
    p, fileobj, size = _open_mcap(path)
    with fileobj:
        state: dict[str, Any] = {}
        for _ in _scan(p, fileobj, size, state, chunks=False):
            pass
    return {m.name: dict(m.metadata) for m in state['metadata']}


def recover(path: str | os.PathLike[str], out_path: str | os.PathLike[str] | None = None,
            *, overwrite: bool = False) -> RecoverySummary:
    """Read a possibly truncated (SIGKILLed) MCAP file and report what it holds.

    Every message up to the last complete chunk is decoded (so schemas are checked).
    With ``out_path``, the recovered schemas, channels, metadata and messages (payloads
    copied unchanged) are written to a new, finished MCAP file.

    :raises BagError: missing, empty, non-MCAP or header-truncated file, undecodable
        schema or message.
    :raises RecordingError: ``out_path`` exists (without overwrite) or cannot be written.
    """
    p, fileobj, size = _open_mcap(path)
    counts: dict[str, int] = {}
    first = last = None
    out = None
    out_ids: dict[int, int] = {}          # source channel id -> output channel id
    out_schemas: dict[int, int] = {}
    state: dict[str, Any] = {}
    decoders = _Decoders(p)
    try:
        if out_path is not None:
            out = _RecoveryWriter(Path(out_path), overwrite, p)
        with fileobj:
            for schema, channel, message in _scan(p, fileobj, size, state):
                decoders.decode(schema, channel, message)
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
                first = message.log_time if first is None else min(first, message.log_time)
                last = message.log_time if last is None else max(last, message.log_time)
                if out is not None:
                    out.add(schema, channel, message, out_schemas, out_ids)
        if out is not None:
            out.finish(state['metadata'])
    finally:
        if out is not None:
            out.abort()
    topics = {}
    for ch in state.get('channels', {}).values():
        schema = state['schemas'].get(ch.schema_id)
        topics[ch.topic] = schema.name if schema else ''
    return RecoverySummary(
        path=p, counts=counts, message_count=sum(counts.values()), first_log_time_ns=first,
        last_log_time_ns=last, complete=state['complete'], error=state['error'],
        skipped_chunks=state['skipped_chunks'], topics=topics,
        metadata={m.name: dict(m.metadata) for m in state['metadata']},
        out_path=out.path if out is not None else None)


class _RecoveryWriter:
    """Writes recovered records to a fresh MCAP file (payloads copied as they are)."""

    def __init__(self, path: Path, overwrite: bool, source: Path) -> None:
        self.path = path.expanduser().resolve()
        if self.path == source.resolve():
            raise RecordingError(f'recover(): out_path {str(path)!r} is the input file')
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._f = open(self.path, 'wb' if overwrite else 'xb')  # noqa: SIM115
        except FileExistsError as err:
            raise RecordingError(f'recover(): out_path {str(self.path)!r} already exists; '
                                 'pass overwrite=True to replace it') from err
        except OSError as err:
            raise RecordingError(f'recover(): cannot create {str(self.path)!r}: {err}') from err
        self._sink = _Sink(self._f)
        self._writer = _McapWriter(self._sink, chunk_size=DEFAULT_CHUNK_SIZE * 16)
        self._done = False
        try:
            self._writer.start(profile='ros2', library=LIBRARY)
        except OSError as err:
            self.abort()
            raise RecordingError(f'recover(): cannot write {str(self.path)!r}: {err}') from err

    def add(self, schema: Schema | None, channel: Channel, message: Message,
            schemas: dict[int, int], channels: dict[int, int]) -> None:
        try:
            if channel.id not in channels:
                schema_id = 0
                if schema is not None:
                    if schema.id not in schemas:
                        schemas[schema.id] = self._writer.register_schema(
                            schema.name, schema.encoding, schema.data)
                    schema_id = schemas[schema.id]
                channels[channel.id] = self._writer.register_channel(
                    channel.topic, channel.message_encoding, schema_id, dict(channel.metadata))
            self._writer.add_message(channels[channel.id], message.log_time, message.data,
                                     message.publish_time, message.sequence)
        except OSError as err:
            raise RecordingError(f'recover(): writing {str(self.path)!r} failed: {err}') from err

    def finish(self, metadata: list[Metadata]) -> None:
        try:
            for record in metadata:
                self._writer.add_metadata(record.name, dict(record.metadata))
            self._writer.finish()
            self._sink.flush()
            self._sink.close()
            self._done = True
        except OSError as err:
            raise RecordingError(f'recover(): finishing {str(self.path)!r} failed: {err}') from err

    def abort(self) -> None:
        """Close and delete a half-written output (after an error)."""
        if not self._done:
            _close_quietly(self._sink)
            self._done = True
            try:
                self.path.unlink()
            except OSError:
                pass

