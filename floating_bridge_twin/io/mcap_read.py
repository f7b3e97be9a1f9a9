"""The one MCAP reading path: a bounded linear scan, its status, and the shared decoder.

Bag input (:mod:`floating_bridge_twin.io.bag_input`), recovery
(:mod:`floating_bridge_twin.io.recover`) and replay / plots (:func:`read_messages`,
:func:`read_metadata`) all read files through :class:`McapScan`: one pass from the
start of the file, never reading or allocating past its end, so a file cut short by a
crash gives back everything up to its last complete chunk.

Damage policy (the same for every caller; what was found is in :class:`ReadStatus`):

- A chunk that fails its CRC, does not decompress, has unreadable inner records, or
  claims more than :data:`MAX_CHUNK_BYTES` uncompressed bytes is skipped and counted
  (``corrupt_chunks``); the scan goes on with the next record.  Messages whose channel
  was defined only in a skipped chunk take it from the summary of a finished file; in a
  truncated one they are counted in ``lost_messages``.
- Data that does not parse as MCAP records outside a chunk ends the scan
  (``unreadable``); so does a data-section CRC mismatch that no skipped chunk explains
  (damage outside the chunks, which their own CRCs do not cover).
- A file that ends inside a record or without a footer (SIGKILLed writer) ends the scan
  there (``truncated``); what came before is kept.
- Callers that hand data on (:func:`read_messages`, ``read_vehicle_bag``) call
  :meth:`ReadStatus.raise_if_damaged`: a skipped chunk or unreadable data is a
  :class:`~floating_bridge_twin.core.errors.BagError` naming the file, what was wrong and
  where, pointing to ``recover`` (read_messages raises after yielding what it read,
  read_vehicle_bag before returning anything).  A cut tail is not an error for them
  (``allow_truncated``; ``VehicleInputs.truncated``).
  :func:`~floating_bridge_twin.io.recover.recover` salvages what is readable and
  reports the same status.
- Problems before the first record (missing, empty, not MCAP, cut inside the header) are
  always a BagError.

Decoding: one decoder for every reader, mcap_ros2's ``DecoderFactory`` (public API),
built from the ``ros2msg`` schema text.  It decodes any self-describing ROS 2 MCAP
without a type store, and its objects are what replay and plots consume (bag input
gives it the bundled definitions of the contract types instead of the file's text);
rosbags stays a test-side, independent reader.
"""

from __future__ import annotations

import contextlib
import dataclasses
import heapq
import io
import os
import struct
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, NamedTuple

from mcap.exceptions import EndOfFile, McapError
from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, Message,
                          Metadata, Schema)
from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk
from mcap_ros2.decoder import DecoderFactory

from floating_bridge_twin.core.errors import BagError

__all__ = [
    'MAX_CHUNK_BYTES', 'BoundedStream', 'Decoders', 'McapScan', 'ReadStatus',
    'RecordedMessage', 'open_mcap', 'read_messages', 'read_metadata',
]

MAGIC = b'\x89MCAP0\r\n'
#: Largest uncompressed chunk accepted (bytes); bounds memory on a corrupt or hostile
#: file.  The recorder writes 64 KiB chunks, recover 1 MiB, rosbag2 under 1 MiB.
MAX_CHUNK_BYTES = 256 * 1024 * 1024
# Footer record (opcode, length, summary_start, summary_offset_start, crc) + magic, bytes.
_FOOTER_BYTES = 1 + 8 + 8 + 8 + 4
# Errors a parser meets in damaged bytes (lengths, strings, compression, framing).
_PARSE_ERRORS = (McapError, ValueError, struct.error, UnicodeDecodeError, OverflowError,
                 MemoryError, IndexError, KeyError, EOFError, RuntimeError)
_MAX_PROBLEMS = 10


class RecordedMessage(NamedTuple):
    """One decoded message: ``(topic, log_time_ns, message)``."""

    topic: str
    log_time_ns: int
    message: Any


@dataclasses.dataclass
class ReadStatus:
    """What one scan of an MCAP file found (see the module docstring for the policy)."""

    path: Path
    size_bytes: int                 #: file size, bytes
    bytes_read: int = 0             #: bytes consumed by the scan
    messages: int = 0               #: readable messages found (before any topic filter)
    complete: bool = False          #: the footer was reached (the file was finished)
    truncated: bool = False         #: the file ends inside a record or without a footer
    unreadable: bool = False        #: the scan stopped at data that is not MCAP records
    corrupt_chunks: int = 0         #: chunks skipped (CRC, decompression, framing, size)
    lost_messages: int = 0          #: messages dropped: their channel was in a skipped chunk
    problems: list[str] = dataclasses.field(default_factory=list)  #: first few, in order

    @property
    def damaged(self) -> bool:
        """True when data was skipped or the scan stopped at unreadable data."""
        return bool(self.corrupt_chunks or self.unreadable)

    @property
    def diagnostic(self) -> str | None:
        """What was wrong, in one line (None for a finished, intact file)."""
        return '; '.join(self.problems) if self.problems else None

    def note(self, problem: str) -> None:
        if len(self.problems) < _MAX_PROBLEMS:
            self.problems.append(problem)
        elif len(self.problems) == _MAX_PROBLEMS:
            self.problems.append('more problems not listed')

    def raise_if_damaged(self, *, allow_truncated: bool = True) -> None:
        """BagError if chunks were skipped or data was unreadable (or, with
        ``allow_truncated=False``, if the file is not finished)."""
        if self.damaged:
            raise BagError(
                f'{str(self.path)!r} is corrupt ({self.diagnostic}; {self.corrupt_chunks} '
                f'chunk(s) skipped, {self.messages} messages readable); use recover() or '
                '`floating-bridge-twin recover` to salvage the readable part')
        if not self.complete and not allow_truncated:
            raise BagError(f'{str(self.path)!r} is not a finished MCAP file '
                           f'({self.diagnostic or "no footer"}); use recover() to read it')


class BoundedStream:
    """Reader that never reads (or allocates) beyond the file's end and signals
    truncation as mcap's EndOfFile."""

    def __init__(self, fileobj: io.BufferedReader, size: int) -> None:
        self._f = fileobj
        self.left = size

    def read(self, n: int = -1) -> bytes:
        if n is None or n < 0:
            n = self.left
        if n > self.left:
            raise EndOfFile()
        data = self._f.read(n)
        self.left -= len(data)
        if len(data) < n:
            raise EndOfFile()
        return data


def open_mcap(path: Any) -> tuple[Path, io.BufferedReader, int]:
    """Open ``path`` for reading after checking it is an MCAP file: (path, file, size).

    :raises BagError: missing, a directory, unreadable, empty, bad magic bytes.
    """
    try:
        p = Path(path)
    except TypeError as err:
        raise BagError(f'bag path must be a str or path, got {path!r}') from err
    if not p.exists():
        raise BagError(f'MCAP file {str(p)!r} does not exist')
    if p.is_dir():
        raise BagError(f'{str(p)!r} is a directory, not an MCAP file')
    try:
        fileobj = open(p, 'rb')  # noqa: SIM115 - returned to the caller
        size = os.fstat(fileobj.fileno()).st_size
        head = fileobj.read(8)
    except OSError as err:
        raise BagError(f'cannot read MCAP file {str(p)!r}: {err}') from err
    if size == 0:
        fileobj.close()
        raise BagError(f'MCAP file {str(p)!r} is empty: not an MCAP file')
    if head != MAGIC:
        fileobj.close()
        what = 'truncated inside the magic bytes' if MAGIC.startswith(head) else (
            'not an MCAP file (bad magic bytes)')
        raise BagError(f'{str(p)!r} is {what}: starts with {head!r}')
    fileobj.seek(0)
    return p, fileobj, size


class McapScan:
    """One linear pass over an MCAP file: schemas, channels, metadata, messages, status.

    Use as a context manager; :meth:`messages` (file order) or :meth:`ordered_messages`
    (log-time order for finished files) may be iterated once.
    """

    def __init__(self, path: Any) -> None:
        self.path, self._f, size = open_mcap(path)
        self.status = ReadStatus(self.path, size)
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.metadata: list[Metadata] = []
        self._summary_cache: tuple[list, dict, dict] | None = None

    def __enter__(self) -> McapScan:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        self._f.close()

    @property
    def metadata_dict(self) -> dict[str, dict[str, str]]:
        """``{name: {key: value}}``; a name that occurs twice keeps its last record."""
        return {m.name: dict(m.metadata) for m in self.metadata}

    @property
    def topics(self) -> dict[str, str]:
        """Topic -> schema name of every channel seen ('' without a schema)."""
        out = {}
        for ch in self.channels.values():
            schema = self.schemas.get(ch.schema_id)
            out[ch.topic] = schema.name if schema else ''
        return out

    # ------------------------------------------------------------------ records
    def _records(self, chunks: bool) -> Iterator[tuple[int, Any]]:
        """(chunk number or -1, record) with chunks opened in place; damage per policy."""
        st = self.status
        self._f.seek(0)
        stream = BoundedStream(self._f, st.size_bytes)
        # No record_size_limit: BoundedStream refuses any read past the end of the file,
        # so a record longer than what is left reads as truncation, never an allocation.
        reader = StreamReader(stream, skip_magic=False, emit_chunks=True, validate_crcs=True,
                              record_size_limit=None)
        records = reader.records
        first = True
        n_chunk = 0
        while True:
            try:
                record = next(records)
            except StopIteration:
                break
            except EndOfFile:
                if first:
                    raise BagError(f'{str(self.path)!r} is truncated before its MCAP '
                                   'header') from None
                st.truncated = True
                st.note('file ends without a footer (not finished, e.g. SIGKILLed)'
                        if stream.left == 0 else
                        f'file ends inside a record at byte {st.size_bytes - stream.left} '
                        '(truncated, e.g. by SIGKILL)')
                break
            except CRCValidationError as err:
                if not isinstance(err.record, DataEnd):     # not raised with emit_chunks
                    st.unreadable = True
                    st.note(f'CRC mismatch: {err}')
                    break
                # Every data record was read (the writer finished the file); only the
                # summary, an index, is left unread.  A skipped chunk explains the
                # mismatch; otherwise bytes outside the chunks were damaged.
                st.complete = True
                if not st.corrupt_chunks:
                    st.unreadable = True
                    st.note(f'data section CRC mismatch ({err}): bytes outside the chunks '
                            'are damaged')
                break
            except _PARSE_ERRORS as err:
                if first:
                    raise BagError(
                        f'{str(self.path)!r} is not a readable MCAP file: {err}') from err
                if st.complete:             # after the footer: the data is all read
                    st.note(f'unreadable bytes after the footer: {err}')
                    break
                st.unreadable = True
                st.note(f'unreadable data after byte {st.size_bytes - stream.left}: '
                        f'{type(err).__name__}: {err}')
                break
            finally:
                st.bytes_read = st.size_bytes - stream.left
            if first:
                first = False
                if not isinstance(record, Header):
                    raise BagError(
                        f'{str(self.path)!r} does not start with an MCAP header record')
            if isinstance(record, Chunk):
                number, n_chunk = n_chunk, n_chunk + 1
                if not chunks:
                    continue
                inner = self._open_chunk(record, st.size_bytes - stream.left)
                for item in inner:
                    yield number, item
                continue
            if isinstance(record, Footer):
                st.complete = True
            yield -1, record

    def _open_chunk(self, chunk: Chunk, end: int) -> list[Any]:
        st = self.status
        where = f'chunk ending at byte {end}'
        if chunk.uncompressed_size > MAX_CHUNK_BYTES:
            st.corrupt_chunks += 1
            st.note(f'{where} claims {chunk.uncompressed_size} uncompressed bytes, over '
                    f'the {MAX_CHUNK_BYTES}-byte limit; skipped')
            return []
        try:
            return breakup_chunk(chunk, validate_crc=True)
        except Exception as err:  # noqa: BLE001 - CRC, zstd / lz4 and framing errors
            st.corrupt_chunks += 1
            st.note(f'{where} is corrupt ({type(err).__name__}: {err}); skipped')
            return []

    def _items(self, chunks: bool = True
               ) -> Iterator[tuple[int, Schema | None, Channel, Message]]:
        st = self.status
        for number, item in self._records(chunks):
            if isinstance(item, Message):
                channel = self.channels.get(item.channel_id)
                if channel is None and st.corrupt_chunks:   # defined in a skipped chunk:
                    channel = self._from_summary(item.channel_id)  # the summary repeats it
                schema = None
                if channel is not None and channel.schema_id:
                    schema = self.schemas.get(channel.schema_id)
                if channel is None or (channel.schema_id and schema is None):
                    if st.corrupt_chunks:
                        st.lost_messages += 1
                        continue
                    if channel is None:
                        raise BagError(
                            f'{str(self.path)!r}: message refers to unknown channel '
                            f'{item.channel_id} (no Channel record before it)')
                    raise BagError(f'{str(self.path)!r}: topic {channel.topic!r} refers to '
                                   f'unknown schema {channel.schema_id}')
                st.messages += 1
                yield number, schema, channel, item
            elif isinstance(item, Schema):
                self.schemas[item.id] = item
            elif isinstance(item, Channel):
                self.channels[item.id] = item
            elif isinstance(item, Metadata):
                self.metadata.append(item)

    def messages(self) -> Iterator[tuple[Schema | None, Channel, Message]]:
        """Messages in file order."""
        for _, schema, channel, message in self._items():
            yield schema, channel, message

    def scan_metadata(self) -> None:
        """Read schemas, channels and metadata without opening chunks."""
        for _ in self._items(chunks=False):
            pass

    def ordered_messages(self) -> Iterator[tuple[Schema | None, Channel, Message]]:
        """Messages in log-time order (ties: file order) when the file has a chunk index;
        otherwise (truncated file, no index) in file order.

        Still one pass: the chunk index gives, for each chunk, the earliest log time of it
        and every later chunk, so a message is yielded as soon as nothing still to be read
        can come before it; memory holds only chunks whose log times overlap.
        """
        later_min = self._chunk_start_minima()
        if later_min is None:
            yield from self.messages()
            return
        heap: list[tuple[int, int, Any]] = []
        seq = 0
        current = -1
        for number, schema, channel, message in self._items():
            if number != current and number >= 0:
                current = number
                bound = later_min[number] if number < len(later_min) else -1
                while heap and heap[0][0] < bound:
                    yield heapq.heappop(heap)[2]
            heapq.heappush(heap, (message.log_time, seq, (schema, channel, message)))
            seq += 1
        while heap:
            yield heapq.heappop(heap)[2]

    def _from_summary(self, channel_id: int) -> Channel | None:
        """The channel (and its schema) from the summary section of a finished file, for
        messages whose Channel record was in a skipped chunk."""
        _, schemas, channels = self._summary()
        channel = channels.get(channel_id)
        if channel is not None:
            self.channels[channel.id] = channel
            if channel.schema_id in schemas:
                self.schemas.setdefault(channel.schema_id, schemas[channel.schema_id])
        return channel

    def _summary(self) -> tuple[list[ChunkIndex], dict[int, Schema], dict[int, Channel]]:
        """Chunk indexes, schemas and channels of the summary section (read once; empty
        when the file has no readable footer and summary, e.g. truncated)."""
        if self._summary_cache is not None:
            return self._summary_cache
        indexes: list[ChunkIndex] = []
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        self._summary_cache = (indexes, schemas, channels)
        size = self.status.size_bytes
        if size < 8 + _FOOTER_BYTES + 8:
            return self._summary_cache
        position = self._f.tell()
        try:
            self._f.seek(size - 8 - _FOOTER_BYTES)
            tail = self._f.read(_FOOTER_BYTES + 8)
            summary_start = struct.unpack_from('<Q', tail, 9)[0]
            if tail[-8:] == MAGIC and tail[0] == 0x02 and (
                    8 < summary_start < size - 8 - _FOOTER_BYTES):
                self._f.seek(summary_start)
                stream = BoundedStream(self._f, size - 8 - _FOOTER_BYTES - summary_start)
                reader = StreamReader(stream, skip_magic=True, record_size_limit=None)
                with contextlib.suppress(EndOfFile):
                    for record in reader.records:
                        if isinstance(record, ChunkIndex):
                            indexes.append(record)
                        elif isinstance(record, Schema):
                            schemas[record.id] = record
                        elif isinstance(record, Channel):
                            channels[record.id] = record
        except (OSError, *_PARSE_ERRORS):
            pass                        # a damaged summary is only a missing index
        finally:
            self._f.seek(position)
        return self._summary_cache

    def _chunk_start_minima(self) -> list[int] | None:
        """For chunk k (file order), the least message_start_time of chunks k, k+1, ...;
        None when the file has no readable chunk index."""
        indexes = sorted(self._summary()[0], key=lambda c: c.chunk_start_offset)
        if not indexes:
            return None
        minima = [0] * len(indexes)
        low = None
        for k in range(len(indexes) - 1, -1, -1):
            start = indexes[k].message_start_time
            low = start if low is None else min(low, start)
            minima[k] = low
        return minima


class Decoders:
    """mcap_ros2 decoders cached per channel; schema and payload problems are BagError."""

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
            except Exception as err:  # noqa: BLE001 - the parser raises several types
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
        except Exception as err:  # noqa: BLE001 - the decoder raises several types
            raise BagError(
                f'{str(self._path)!r}: message on {channel.topic!r} at log time '
                f'{message.log_time} ns does not decode as {schema.name if schema else "?"}: '
                f'{type(err).__name__}: {err}') from err


# ============================================================================ readers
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

    A finished file gives its messages in log-time order; a file without a valid summary
    (SIGKILLed recorder) gives them in file order up to the last complete chunk, unless
    ``allow_truncated`` is False (then BagError).  A corrupt chunk or unreadable data is a
    BagError after the readable messages (see the module docstring).  Decoded messages are
    mcap_ros2 objects (attribute access: ``msg.data``, ``msg.poses[0].position.x``).
    """
    wanted = None if topics is None else ({topics} if isinstance(topics, str) else set(topics))
    for one in _paths_of(path):
        yield from _read_one(one, wanted, allow_truncated)


def _read_one(path: Any, wanted: set[str] | None, allow_truncated: bool
              ) -> Iterator[RecordedMessage]:
    with McapScan(path) as scan:
        decoders = Decoders(scan.path)
        for schema, channel, message in scan.ordered_messages():
            if wanted is None or channel.topic in wanted:
                yield RecordedMessage(channel.topic, message.log_time,
                                      decoders.decode(schema, channel, message))
        scan.status.raise_if_damaged(allow_truncated=allow_truncated)


def read_metadata(path: str | os.PathLike[str]) -> dict[str, dict[str, str]]:
    """MCAP metadata records of a file (finished or truncated): ``{name: {key: value}}``.

    A name that occurs more than once keeps its last record.
    """
    with McapScan(path) as scan:
        scan.scan_metadata()
        return scan.metadata_dict
