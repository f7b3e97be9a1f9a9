"""The twin's health as plain data: a :class:`Status` (level, message, key/values).

The node publishes it on ``diagnostics`` (1 Hz); the keys carry their units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from floating_bridge_twin.analysis.detector import ERROR, OK, WARN
from floating_bridge_twin.io.contract import TOPIC_MASS, VEHICLE_INPUTS

__all__ = ['Status', 'node_health', 'NUMERICAL_ERROR_HOLD_S', 'REJECTION_HOLD_S']

#: How long (s of clock time) node health stays ERROR after a numerical error, and WARN
#: after a rejected input.
NUMERICAL_ERROR_HOLD_S = 5.0
REJECTION_HOLD_S = 5.0


@dataclass
class Status:
    """A diagnostic status as plain data: level (OK 0, WARN 1, ERROR 2, STALE 3), name
    (the task, e.g. ``node health``: the node publishes it as ``<node name>: <task>``,
    the diagnostic_updater convention), message and (key, value) strings (units in the
    keys)."""

    name: str
    level: int
    message: str
    values: list = field(default_factory=list)


def node_health(tw, now_ns: int) -> Status:
    """Health of the twin ``tw`` at clock time ``now_ns`` (ns): counters, input ages,
    rejections, numerical errors, advice and recording state; WARN on stale or rejected
    inputs or a stopped advice process, ERROR after a numerical error or a failed
    recording (for NUMERICAL_ERROR_HOLD_S / REJECTION_HOLD_S after it); with pontoon
    sensors, the sensor fusion's values and level (runtime/sensor_fusion.py)."""
    stale, kv = [], []
    for t in VEHICLE_INPUTS:
        last = tw.last_input_ns[t]
        age = math.nan if last is None else (now_ns - last) * 1e-9
        kv.append((f'{t}_age_s', f'{age:.3f}'))
        kv.append((f'{t}_rejected', str(tw.rejected[t])))
        if t != TOPIC_MASS and (last is None or age > tw.p['stale_after_s']):
            stale.append(t)
    s, st = tw.stats, tw.state
    pct = s.percentiles_us()
    kv += [('step_time_us', f'{s.mean_step_us:.1f}'),
           ('tick_time_max_us', f'{s.tick_us_max:.1f}'),
           ('tick_time_p50_us', f'{pct[50]:.1f}'), ('tick_time_p99_us', f'{pct[99]:.1f}'),
           ('ticks', str(tw.ticks)), ('overruns', str(s.overruns)),
           ('dropped_steps', str(tw.dropped_steps)), ('late_ticks', str(s.late_ticks)),
           ('lag_ms', f'{s.lag_ms:.3f}'), ('max_lag_ms', f'{s.max_lag_ms:.3f}'),
           ('steps', str(st.steps)), ('sim_time_s', f'{st.t:.3f}'),
           ('dropped_s', f'{tw.dropped_steps * tw.model.dt:.3f}'),
           ('numerical_errors', str(tw.numerical_errors)),
           ('clock_jumps_back', str(tw.clock_jumps_back)), ('resets', str(tw.resets))]
    for (topic, reason), n in sorted(tw.guard.counts.items()):
        kv.append((f'{topic}_rejected_{reason}', str(n)))
    rej = tw.guard.last
    if rej is not None:
        kv.append(('last_rejection', f'{rej.topic}: {rej.reason}: {rej.detail}'))
    if tw.last_numerical is not None:
        kv.append(('last_numerical_error', tw.last_numerical[1]))
    rec = tw.recording
    kv += rec.health_values()
    aw = tw.advisor.worker
    kv.append(('advice_process', 'off' if aw is None else 'running' if aw.alive
               else 'stopped'))
    kv.append(('advice_completed', str(tw.advisor.completed)))
    kv.append(('advice_errors', str(tw.advisor.errors)))
    if tw.advisor.last_error:
        kv.append(('last_advice_error', tw.advisor.last_error))
    rec_failed = rec.failed
    if rec.recorder is not None or rec.error:
        kv.append(('recording_failed', str(rec_failed or '')))
    level, msgs = OK, []
    if stale:
        level = WARN
        msgs.append('stale input: ' + ', '.join(stale))
    if rej is not None and 0 <= (now_ns - rej.t_ns) * 1e-9 <= REJECTION_HOLD_S:
        level = max(level, WARN)
        msgs.append(f'rejected {rej.topic} ({rej.reason}): {rej.detail}')
    if tw.clock_jumps_back:
        msgs.append(f'clock jumped back {tw.clock_jumps_back} times (twin restarted)')
    if s.overruns:
        msgs.append(f'{s.overruns} overruns')
    if aw is not None and not aw.alive:
        level = max(level, WARN)
        msgs.append('advice process stopped: no new speed advice')
    if tw.last_numerical is not None and \
            0 <= (now_ns - tw.last_numerical[0]) * 1e-9 <= NUMERICAL_ERROR_HOLD_S:
        level = ERROR
        msgs.append(f'numerical error ({tw.last_numerical[1]}); restarted')
    if rec_failed:
        level = ERROR
        msgs.append(f'recording failed: {rec_failed}; twin keeps running unrecorded')
    fusion = getattr(tw, 'fusion', None)
    if fusion is not None:          # pontoon sensors: NIS, excluded sensors, lag, refusals
        f_level, f_msgs, f_kv = fusion.health(now_ns)
        level = max(level, f_level)
        msgs += f_msgs
        kv += f_kv
    return Status('node health', level, '; '.join(msgs) or 'running', kv)
