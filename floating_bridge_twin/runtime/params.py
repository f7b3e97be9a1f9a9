"""The twin's parameters: name, default, unit, allowed range, and the one rule that checks them.

Plain data (no rclpy): the node declares its ROS parameters from :data:`PARAMS` (with
the ranges in their descriptors, so ROS tools show them) and checks every start value
and every change with :func:`validate`.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from floating_bridge_twin.io.contract import FRAME_ID, INPUT_DEPTH
from floating_bridge_twin.runtime.input_guard import MAX_MASS_KG

__all__ = ['Param', 'PARAMS', 'MUTABLE', 'NUMERIC', 'CHECKED_TEXT', 'validate']

INT64_MAX = 2**63 - 1


@dataclass(frozen=True)
class Param:
    """One parameter. ``default`` None: set at start (the bundled scenario, the model's
    vehicle mass). ``lo`` / ``hi``: the allowed range (None: not a number), open at an
    end when ``lo_open`` / ``hi_open``. ``read_only``: fixed after start."""

    name: str
    default: object
    unit: str
    text: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    read_only: bool = False

    @property
    def interval(self) -> str:
        hi = 'inf' if self.hi == math.inf else f'{self.hi:g}'
        return (f"{'(' if self.lo_open else '['}{self.lo:g}, {hi}"
                f"{')' if self.hi_open or self.hi == math.inf else ']'}")

    @property
    def description(self) -> str:
        """One line for the parameter descriptor: meaning, range and unit."""
        rng = f'; in {self.interval}' if self.lo is not None else ''
        ro = '; read-only after start' if self.read_only else ''
        return f'{self.text}{rng}{ro}' + (f' [{self.unit}]' if self.unit else '')


PARAMS = (
    Param('config', None, 'path', 'scenario YAML (bridge model)', read_only=True),
    Param('rate_hz', 100.0, 'Hz', 'timer rate of the twin (poses, displacements)',
          0.0, 1000.0, lo_open=True),
    Param('markers_hz', 10.0, 'Hz', 'rate of bridge/markers and of the periodic wave warning',
          0.0, 100.0, lo_open=True),
    Param('record_path', '', 'path', "MCAP file to record every topic to ('' = none)",
          read_only=True),
    Param('record_overwrite', False, '', 'replace an existing record_path file',
          read_only=True),
    Param('record_dir', '', 'path',
          "directory the node may write recordings under ('' = the directory of "
          'record_path); a record_path resolving outside it (.., absolute, symlink) is '
          'refused with an ERROR diagnostic', read_only=True),
    Param('record_max_bytes', 0, 'bytes', 'rotate the recording to <stem>_001.mcap ... '
          'before a file exceeds this size (0 = no limit)', 0, INT64_MAX, read_only=True),
    Param('record_max_duration_s', 0.0, 's', 'rotate the recording when a file spans this '
          'much log time (0 = no limit)', 0.0, math.inf, read_only=True),
    Param('input_depth', INPUT_DEPTH, 'messages', 'queue depth (keep-last, reliable) of the '
          'vehicle input subscriptions: at R Hz a stall longer than depth/R s drops the '
          'oldest inputs', 1, 100_000, read_only=True),
    Param('advice_process', True, '', 'compute the speed advice in a child process (the '
          'other core) instead of a time slice of each tick, on the wall clock and under '
          'use_sim_time; false: time-sliced, under use_sim_time a fixed number of steps '
          'per tick (reproducible; the lock-step replay runs so)',
          read_only=True),
    Param('input_bag', '', 'path', "'' = vehicle inputs from topics; a path = read them "
          'from this MCAP bag and feed them by node-clock time', read_only=True),
    Param('ensemble_members', 32, 'members', 'ensemble Kalman filter members assimilating '
          'the pontoon sensors (only with a sensors section)', 2, 1024, read_only=True),
    Param('sensor_catch_up', True, '', 'when the ensemble falls behind its data (a request '
          'with more than 0.4 s of backlog), analyse 2, 4 ... times fewer readings (at '
          'most 0.2 s apart; GNSS rows always) until it is back under 0.1 s '
          '(runtime/assimilation.py CatchUp); false: always analysis_every', read_only=True),
    Param('vehicle_mass', None, 'kg', 'vehicle mass until a vehicle/mass message arrives',
          0.0, MAX_MASS_KG, lo_open=True),
    Param('warn_accumulation_m', 0.05, 'm', 'accumulation ahead of the vehicle that raises '
          'WARN (< error_accumulation_m)', 0.0, math.inf),
    Param('error_accumulation_m', 0.15, 'm', 'accumulation ahead of the vehicle that raises '
          'ERROR (> warn_accumulation_m)', 0.0, math.inf),
    Param('lookahead_m', 30.0, 'm', 'window ahead of the vehicle searched for accumulation',
          0.0, math.inf, lo_open=True),
    Param('stale_after_s', 2.0, 's', 'an input older than this is reported stale on '
          'diagnostics', 0.0, math.inf, lo_open=True),
    Param('frame_id', FRAME_ID, '', 'frame of every stamped message and marker the twin '
          'publishes, the hardware_id of its diagnostics, and the frame vehicle/position must '
          'be in (or empty): give each of several bridges its own', read_only=True),
    Param('foxglove_port', 0, 'TCP port', 'serve the Foxglove live view (WebSocket) on this '
          'port of foxglove_host (0 = off)', 0, 65535, read_only=True),
    Param('foxglove_host', '127.0.0.1', 'address', 'address the Foxglove server listens on '
          '(127.0.0.1: this machine only; 0.0.0.0: every interface)', read_only=True),
    Param('rerun_connect', '', 'URL', 'stream a live rerun view to the viewer at this URL, '
          "e.g. rerun+http://127.0.0.1:9876/proxy ('' = off)", read_only=True),
)
BY_NAME = {p.name: p for p in PARAMS}
#: Parameters that may change while the twin runs.
MUTABLE = tuple(p.name for p in PARAMS if not p.read_only)
#: Parameters with a numeric range.
NUMERIC = tuple(p.name for p in PARAMS if p.lo is not None)
#: Text parameters whose form validate() checks.
CHECKED_TEXT = ('frame_id', 'foxglove_host', 'rerun_connect')


def _check(p: Param, v) -> str:
    integer = isinstance(p.default, int) and not isinstance(p.default, bool)
    if isinstance(v, bool) or not isinstance(v, int if integer else (int, float)) or (
            not integer and not math.isfinite(v)):
        kind = 'an int' if integer else 'a finite number'
        return f'{p.name} must be {kind} in {p.interval} {p.unit}, got {v!r}'
    lo_ok = v > p.lo if p.lo_open else v >= p.lo
    hi_ok = v < p.hi if p.hi_open else v <= p.hi
    if not (lo_ok and hi_ok):
        return f'{p.name} must be in {p.interval} {p.unit}, got {v!r} {p.unit}'
    return ''


#: A frame name as tf2 takes it: segments of letters, digits and _ joined by /, no
#: leading / (tf2 strips it and warns), at most 256 characters.
FRAME_RE = re.compile(r'[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*')
#: The schemes rerun's gRPC sink accepts.
RERUN_SCHEMES = ('rerun+http://', 'rerun+https://', 'rerun://')


def _check_text(name: str, v) -> str:
    if name == 'frame_id':
        if not isinstance(v, str) or len(v) > 256 or not FRAME_RE.fullmatch(v):
            return (f'frame_id must be a frame name (letters, digits and _ in segments '
                    f"joined by /, no leading /, e.g. 'bridge1'), got {v!r}")
    elif name == 'rerun_connect':
        if not isinstance(v, str) or (v and not v.startswith(RERUN_SCHEMES)):
            return (f"rerun_connect must be '' or a rerun viewer URL such as "
                    f'rerun+http://127.0.0.1:9876/proxy, got {v!r}')
    elif name == 'foxglove_host':
        if not isinstance(v, str) or not v or any(c.isspace() for c in v):
            return f"foxglove_host must be an address such as '127.0.0.1', got {v!r}"
    return ''


def validate(values: dict) -> str:
    """'' if ``values`` (name -> value; the numeric parameters and the text ones with a
    form among them are checked) are valid together, else the reason, naming the
    parameter, its range and unit."""
    for name, v in values.items():
        p = BY_NAME.get(name)
        if p is not None and p.lo is not None:
            reason = _check(p, v)
            if reason:
                return reason
        reason = _check_text(name, v)
        if reason:
            return reason
    w, e = values.get('warn_accumulation_m'), values.get('error_accumulation_m')
    if w is not None and e is not None and not w < e:
        return f'warn_accumulation_m ({w:g} m) must be < error_accumulation_m ({e:g} m)'
    return ''
