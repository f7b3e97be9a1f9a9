"""``floating-bridge-twin recover RECORDING.mcap [--out FIXED.mcap]``: salvage a recording.

Reads a twin recording that may have been cut short (SIGKILL, power loss, full disk)
with :func:`floating_bridge_twin.io.recover.recover`, which streams it up to its last
complete chunk, and prints a JSON summary: per-topic counts, first and last log time
(ns), whether the file was finished, why reading stopped, whether it was cut or damaged,
skipped chunks and the messages lost with them, topics and types (the fields of
:class:`~floating_bridge_twin.io.mcap_read.ReadStatus`).  With ``--out`` the recovered
data is written to a new, finished MCAP file that every reader (rosbags, mcap_ros2,
``ros2 bag``, Foxglove) opens.  A file that is not an MCAP recording at all, or an
existing ``--out`` (without ``--overwrite``), is a one-line error with exit status 2.
"""

from __future__ import annotations

import json
import sys

from floating_bridge_twin.cli.main import register

__all__ = ['summary_dict']


def summary_dict(s) -> dict:
    """The JSON-able form of a :class:`~floating_bridge_twin.io.recover.RecoverySummary`."""
    span = None
    if s.first_log_time_ns is not None and s.last_log_time_ns is not None:
        span = (s.last_log_time_ns - s.first_log_time_ns) * 1e-9
    return {
        'path': str(s.path),
        'complete': s.complete,
        'message_count': s.message_count,
        'counts': dict(sorted(s.counts.items())),
        'first_log_time_ns': s.first_log_time_ns,
        'last_log_time_ns': s.last_log_time_ns,
        'span_s': span,
        'stopped_because': s.error,
        'truncated': s.status.truncated,
        'damaged': s.status.damaged,
        'skipped_chunks': s.skipped_chunks,
        'lost_messages': s.status.lost_messages,
        'topics': dict(sorted(s.topics.items())),
        'metadata_records': sorted(s.metadata),
        'out': str(s.out_path) if s.out_path is not None else None,
    }


def _cmd_recover(args) -> int:
    from pathlib import Path

    from floating_bridge_twin.core.errors import InputError
    from floating_bridge_twin.io.recover import recover
    if args.out is not None and Path(args.out).exists() and not args.overwrite:
        # the library's refusal names its keyword (overwrite=True); here the flag
        raise InputError(f'--out {args.out!r} exists; add --overwrite to replace it')
    s = recover(args.recording, args.out, overwrite=args.overwrite)
    json.dump(summary_dict(s), sys.stdout, indent=2)
    sys.stdout.write('\n')
    return 0


def _add(sub) -> None:
    r = sub.add_parser(
        'recover', help='read a possibly truncated (SIGKILLed) recording up to its last '
                        'complete chunk; JSON summary; --out writes a finished copy')
    r.add_argument('recording', help='MCAP file written by the twin (record_path)')
    r.add_argument('--out', metavar='FIXED.mcap',
                   help='write the recovered messages to this new, finished MCAP file')
    r.add_argument('--overwrite', action='store_true', help='replace an existing --out file')
    r.set_defaults(func=_cmd_recover)


register(_add)
