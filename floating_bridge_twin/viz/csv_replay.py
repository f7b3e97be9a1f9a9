"""Replay of a ``simulate --csv`` history (``t, vehicle_x, node_0..node_N``) into rerun:
the same scene as a twin recording, with the poses rebuilt from the node heights."""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import rerun as rr

from floating_bridge_twin.core.config import config_dir
from floating_bridge_twin.core.errors import BagError, InputError
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.core.state import equilibrium_node_height
from floating_bridge_twin.viz.geometry import poses_from_node_heights
from floating_bridge_twin.viz.scene import Scene
from floating_bridge_twin.viz.summary import Progress, ReplaySummary

__all__ = ['CSV_FRAME_HZ', 'is_csv', 'replay_csv']


#: Frame rate of a CSV history in the replay (simulate writes every 1 ms step), Hz.
CSV_FRAME_HZ = 100.0


def is_csv(p: Path) -> bool:
    """True when the file at p starts with the ``simulate --csv`` header."""
    try:
        with p.open('rb') as f:
            head = f.read(12)
    except OSError:
        return False                 # read_metadata gives the clear error
    return head.startswith(b't,vehicle_x')


def replay_csv(p: Path, rec: rr.RecordingStream, nodes: Sequence[int],
               start_s: float | None, end_s: float | None, batch_frames: int, config,
               progress: bool, progress_stream) -> ReplaySummary:
    """A ``simulate --csv`` history (t s, vehicle_x m, node_0..node_N m), streamed row by
    row and thinned to ``CSV_FRAME_HZ``: pontoon poses rebuilt from the node heights
    (:func:`poses_from_node_heights`, nodes at the unloaded equilibrium height plus their
    displacement), the vehicle, node series, and the largest uplift within 30 m ahead of
    the vehicle as the hill and accumulation series (no warning level: the CSV has none).
    The ``time`` time line counts from 0 (the CSV has no absolute time)."""
    model = BridgeModel.from_yaml(config if config is not None
                                  else config_dir() / 'reference_50t.yaml')
    summary = ReplaySummary(path=p, model_from_recording=False, t0_ns=0,
                            geometry=f'bridge of {config or "reference_50t.yaml"}')
    state = Scene(rec, model, nodes, batch_frames, summary)
    state.start(0)
    z_eq = equilibrium_node_height(model)
    nx = np.arange(model.pontoons + 1) * model.pontoon_length
    period = 1.0 / CSV_FRAME_HZ
    next_t = -math.inf
    bar = Progress(None, progress_stream) if progress else None
    try:
        with p.open(newline='') as f:
            reader = csv.reader(f)
            header = next(reader)
            if len(header) != model.pontoons + 3:
                raise InputError(f'{str(p)!r} has {len(header) - 2} nodes but the bridge of '
                                 f'{config or "reference_50t.yaml"} has {model.pontoons + 1}; '
                                 'pass the scenario of the run (--config)')
            for line, row in enumerate(reader, start=2):
                try:
                    t_s = float(row[0]) if row else math.nan
                    if t_s < next_t - 1e-9 or (start_s is not None and t_s < start_s):
                        continue                                  # thinned out
                    vals = np.array(row, dtype=float)
                except (ValueError, IndexError) as err:
                    raise InputError(f'{str(p)!r} line {line}: not numbers: {err}') from err
                if vals.shape != (len(header),):
                    raise InputError(f'{str(p)!r} line {line}: {vals.size} values, expected '
                                     f'{len(header)}')
                x_v, disp = vals[1], vals[2:]
                if end_s is not None and t_s > end_s:
                    break
                next_t = t_s + period
                t_ns = int(round(t_s * 1e9))
                pos, quat, th = poses_from_node_heights(model, z_eq + disp)
                state.frame(t_ns, pos[0], quat[0], th[0])
                state.displacements(t_ns, disp)
                state.vehicle(t_ns, float(x_v))
                ahead = (nx > x_v + 0.5 * model.vehicle_footprint) & (nx <= x_v + 30.0)
                state.at(t_ns)
                if 0.0 <= x_v <= model.bridge_length and ahead.any():
                    j = int(np.argmax(np.where(ahead, disp, -np.inf)))
                    acc = max(float(disp[j]), 0.0)
                    state.series('timeseries/accumulation/height', t_ns, acc)
                    state.hill(acc, float(nx[j]), float(nx[j] - x_v), None)
                else:
                    state.hill(math.nan, math.nan, math.nan, None)
                summary.messages += 1
                summary.first_s = t_s if summary.first_s is None else summary.first_s
                summary.last_s = t_s
                if bar is not None:
                    bar.update(t_s, summary.messages)
    except StopIteration as err:
        raise InputError(f'{str(p)!r} is empty') from err
    except OSError as err:
        raise BagError(f'cannot read {str(p)!r}: {err}') from err
    finally:
        state.flush()
        if bar is not None:
            bar.update(summary.last_s or 0.0, summary.messages, final=True)
    if summary.frames == 0:
        raise InputError(f'{str(p)!r} holds no row' + ('' if start_s is None and end_s is None
                                                        else ' in the window --start/--end'))
    return summary
