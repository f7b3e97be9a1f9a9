"""Recovery of a possibly truncated (SIGKILLed) or damaged MCAP recording.

:func:`recover` reads a file through the one reading path
(:class:`~floating_bridge_twin.io.mcap_read.McapScan`), decodes every readable message
(so schemas are checked), reports what it found, and can rewrite it as a finished file.
Unlike the readers that hand data on, it does not raise for skipped chunks or a cut
tail: salvaging them is its purpose, and :class:`RecoverySummary` says what was lost.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

from mcap.records import Channel, Message, Metadata, Schema
from mcap.writer import Writer as _McapWriter

from floating_bridge_twin.core.errors import RecordingError
from floating_bridge_twin.io.mcap_read import Decoders, McapScan, ReadStatus
from floating_bridge_twin.io.recorder import (DEFAULT_CHUNK_SIZE, LIBRARY, CountingSink,
                                              close_quietly)

__all__ = ['RecoverySummary', 'recover']


@dataclasses.dataclass
class RecoverySummary:
    """What :func:`recover` found in a (possibly truncated) MCAP file."""

    path: Path
    counts: dict[str, int]                 #: recovered messages per topic
    message_count: int
    first_log_time_ns: int | None
    last_log_time_ns: int | None            #: largest log time recovered
    topics: dict[str, str]                  #: topic -> message type
    metadata: dict[str, dict[str, str]]
    status: ReadStatus                      #: what the scan found (truncation, damage)
    out_path: Path | None = None            #: the rewritten, finished file, if requested

    @property
    def complete(self) -> bool:
        """The footer was reached (the file was finished)."""
        return self.status.complete

    @property
    def error(self) -> str | None:
        """Why reading stopped early or what was skipped, if anything."""
        return self.status.diagnostic

    @property
    def skipped_chunks(self) -> int:
        """Chunks dropped for a CRC / decompression / size error."""
        return self.status.corrupt_chunks


def recover(path: str | os.PathLike[str], out_path: str | os.PathLike[str] | None = None,
            *, overwrite: bool = False) -> RecoverySummary:
    """Read a possibly truncated (SIGKILLed) MCAP file and report what it holds.

    Every message up to the last complete chunk is decoded (so schemas are checked);
    corrupt chunks are skipped and counted.  With ``out_path``, the recovered schemas,
    channels, metadata and messages (payloads copied unchanged) are written to a new,
    finished MCAP file.

    :raises BagError: missing, empty, non-MCAP or header-truncated file, undecodable
        schema or message.
    :raises RecordingError: ``out_path`` exists (without overwrite) or cannot be written.
    """
    counts: dict[str, int] = {}
    first = last = None
    out = None
    with McapScan(path) as scan:
        decoders = Decoders(scan.path)
        try:
            if out_path is not None:
                out = _RecoveryWriter(Path(out_path), overwrite, scan.path)
            for schema, channel, message in scan.messages():
                decoders.decode(schema, channel, message)
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
                first = message.log_time if first is None else min(first, message.log_time)
                last = message.log_time if last is None else max(last, message.log_time)
                if out is not None:
                    out.add(schema, channel, message)
            if out is not None:
                out.finish(scan.metadata)
        finally:
            if out is not None:
                out.abort()
    return RecoverySummary(
        path=scan.path, counts=counts, message_count=sum(counts.values()),
        first_log_time_ns=first, last_log_time_ns=last, topics=scan.topics,
        metadata=scan.metadata_dict, status=scan.status,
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
        self._sink = CountingSink(self._f)
        self._writer = _McapWriter(self._sink, chunk_size=DEFAULT_CHUNK_SIZE * 16,
                                   enable_crcs=True, enable_data_crcs=True)
        self._schemas: dict[int, int] = {}      # source schema id -> output schema id
        self._channels: dict[int, int] = {}     # source channel id -> output channel id
        self._done = False
        try:
            self._writer.start(profile='ros2', library=LIBRARY)
        except OSError as err:
            self.abort()
            raise RecordingError(f'recover(): cannot write {str(self.path)!r}: {err}') from err

    def add(self, schema: Schema | None, channel: Channel, message: Message) -> None:
        try:
            if channel.id not in self._channels:
                schema_id = 0
                if schema is not None:
                    if schema.id not in self._schemas:
                        self._schemas[schema.id] = self._writer.register_schema(
                            schema.name, schema.encoding, schema.data)
                    schema_id = self._schemas[schema.id]
                self._channels[channel.id] = self._writer.register_channel(
                    channel.topic, channel.message_encoding, schema_id, dict(channel.metadata))
            self._writer.add_message(self._channels[channel.id], message.log_time,
                                     message.data, message.publish_time, message.sequence)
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
            close_quietly(self._sink)
            self._done = True
            try:
                self.path.unlink()
            except OSError:
                pass
