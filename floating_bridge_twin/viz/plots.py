"""PNG figures of crossings, like the source's: node histories and deck profiles.

Inputs are twin recordings (MCAP: ``bridge/node_displacements`` and
``vehicle/position``, the model from the recording's metadata) or ``simulate --csv``
histories (``t, vehicle_x, node_0..node_N``; the bridge from a scenario YAML).
:func:`plot_files` writes, for every input and every node j asked for:

- ``<stem>_node<j>_time.png``: displacement of node j (m) against time (s), with the
  instant the vehicle reaches the node and the accumulation (the largest uplift
  before it) marked;
- ``<stem>_node<j>_xL.png``: the same against the dimensionless vehicle position
  x_v / L_bridge;
- ``<stem>_deck_profile.png``: the deck (node displacements along the bridge) at the
  instant of the largest uplift ahead of the vehicle, the hill and the vehicle marked;

and, with several inputs, ``speeds_node<j>.png``: every input against x_v / L_bridge
on one plot, labelled by its speed.  Every figure is ``FIGSIZE_IN`` inches at ``dpi``.
"""

from __future__ import annotations

import csv
import logging
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from floating_bridge_twin.core.errors import BagError, InputError

__all__ = ['FIGSIZE_IN', 'History', 'LOOKAHEAD_M', 'deck_snapshot_index', 'load_history',
           'plot_files', 'speed_estimate']

#: Figure size (width, height) in inches; pixels = FIGSIZE_IN * dpi.
FIGSIZE_IN = (8.0, 4.5)
#: Window ahead of the vehicle searched for the hill (m), as the twin's default lookahead.
LOOKAHEAD_M = 30.0


@dataclass(frozen=True)
class History:
    """One crossing: t (K,) s, vehicle_x (K,) m along the deck (NaN: unknown), disp (K, N+1)
    m node displacements (up positive); the bridge's pontoon length and count; ``problem``:
    what is wrong with the file it came from ('' = nothing), read up to that point, and
    whether that is ``damaged`` data (a corrupt chunk, bit flips) rather than a cut tail."""

    name: str
    t: np.ndarray
    vehicle_x: np.ndarray
    disp: np.ndarray
    pontoon_length: float
    pontoons: int
    footprint: float = 0.0
    mass_kg: float | None = None
    problem: str = ''
    damaged: bool = False

    @property
    def bridge_length(self) -> float:
        return self.pontoon_length * self.pontoons

    @property
    def node_x(self) -> np.ndarray:
        return np.arange(self.pontoons + 1) * self.pontoon_length


def _default_model(config):
    from floating_bridge_twin.core.config import config_dir
    from floating_bridge_twin.core.model import BridgeModel
    return BridgeModel.from_yaml(config if config is not None
                                 else config_dir() / 'reference_50t.yaml')


def _load_csv(p: Path, config) -> History:
    try:
        with p.open(newline='') as f:
            header = next(csv.reader(f))
        data = np.loadtxt(p, delimiter=',', skiprows=1, ndmin=2)
    except (OSError, StopIteration, ValueError) as err:
        raise InputError(f'{str(p)!r}: not a readable simulate CSV history: {err}') from err
    nodes = [h for h in header[2:]]
    if header[:2] != ['t', 'vehicle_x'] or not nodes or any(
            h != f'node_{j}' for j, h in enumerate(nodes)):
        raise InputError(f'{str(p)!r}: expected the columns t, vehicle_x, node_0..node_N '
                         f'of `simulate --csv`, got {header[:4]}...')
    if data.shape[0] < 2 or data.shape[1] != len(header):
        raise InputError(f'{str(p)!r}: {data.shape[0]} rows of {data.shape[1]} columns; need '
                         f'at least 2 rows of {len(header)}')
    model = _default_model(config)
    if model.pontoons != len(nodes) - 1:
        raise InputError(f'{str(p)!r} has {len(nodes)} nodes but the bridge of '
                         f'{config or "reference_50t.yaml"} has {model.pontoons} pontoons '
                         f'({model.pontoons + 1} nodes); pass --config')
    return History(p.stem, data[:, 0], data[:, 1], data[:, 2:], model.pontoon_length,
                   model.pontoons, model.vehicle_footprint)


def _load_mcap(p: Path, config) -> History:
    from floating_bridge_twin.io.mcap_read import read_messages, read_metadata
    from floating_bridge_twin.viz.replay import model_from_metadata
    model = model_from_metadata(read_metadata(p)) or _default_model(config)
    t_d, d, t_x, x = [], [], [], []
    problem, damaged = '', False
    try:
        for topic, t_ns, msg in read_messages(p, allow_truncated=False):
            if t_ns == 0:
                continue
            if topic.endswith('bridge/node_displacements'):
                t_d.append(t_ns)
                d.append(np.asarray(msg.data, dtype=float))
            elif topic.endswith('vehicle/position'):
                t_x.append(t_ns)
                x.append(float(msg.point.x))
    except BagError as err:
        if not t_d:
            raise
        # plotted up to the damage or the cut: say so (the caller reports it)
        damaged = 'is corrupt' in str(err)
        problem = (f'{err}; plotted the {len(t_d)} readable node displacement messages'
                   if damaged else f'{str(p)!r} is truncated (not a finished MCAP: a killed '
                   f'recorder?); plotted up to its last complete chunk ({len(t_d)} node '
                   'displacement messages)')
    if len(t_d) < 2:
        raise BagError(f'{str(p)!r} has {len(t_d)} bridge/node_displacements messages; '
                       'need at least 2 to plot (a twin recording?)')
    n1 = {a.size for a in d}
    if n1 != {model.pontoons + 1}:
        raise BagError(f'{str(p)!r}: node displacement sizes {sorted(n1)} do not match the '
                       f'model ({model.pontoons + 1} nodes)')
    td = np.asarray(t_d, dtype=np.int64)
    order = np.argsort(td, kind='stable')
    td, disp = td[order], np.asarray(d)[order]
    t0 = td[0]
    t = (td - t0) * 1e-9
    if x:
        tx = (np.asarray(t_x, dtype=np.int64) - t0) * 1e-9
        o = np.argsort(tx, kind='stable')
        tx, xv = tx[o], np.asarray(x)[o]
        vx = np.interp(t, tx, xv, left=np.nan, right=np.nan)
    else:
        vx = np.full(t.shape, np.nan)
    return History(p.stem, t, vx, disp, model.pontoon_length, model.pontoons,
                   model.vehicle_footprint, problem=problem, damaged=damaged)


def load_history(path: str | os.PathLike[str], config=None) -> History:
    """A :class:`History` from a twin recording (``.mcap``) or a simulate CSV (``.csv``)."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f'plot input {str(p)!r} does not exist or is not a file')
    with p.open('rb') as f:
        head = f.read(8)
    if head == b'\x89MCAP0\r\n':
        return _load_mcap(p, config)
    return _load_csv(p, config)


def speed_estimate(h: History) -> float:
    """Median vehicle speed (m/s) while it is on the bridge (NaN if never seen there)."""
    on = np.isfinite(h.vehicle_x) & (h.vehicle_x >= 0) & (h.vehicle_x <= h.bridge_length)
    idx = np.nonzero(on)[0]
    if idx.size < 2:
        return math.nan
    v = np.diff(h.vehicle_x[idx]) / np.diff(h.t[idx])
    v = v[np.isfinite(v)]
    return float(np.median(v)) if v.size else math.nan


def _arrival_index(h: History, j: int) -> int | None:
    """First sample at which the vehicle has reached node j (None: never)."""
    hit = np.nonzero(np.isfinite(h.vehicle_x) & (h.vehicle_x >= h.node_x[j]))[0]
    return int(hit[0]) if hit.size else None


def deck_snapshot_index(h: History, lookahead_m: float = LOOKAHEAD_M) -> tuple[int, int, float]:
    """(sample k, node j, uplift m): the largest node uplift within ``lookahead_m`` ahead of
    the vehicle (nodes with ``x_v + footprint/2 < x_j <= x_v + lookahead``) while the vehicle
    is on the bridge; the last sample with the vehicle on the bridge if there is none."""
    x = h.vehicle_x[:, None]
    nx = h.node_x[None, :]
    on = np.isfinite(h.vehicle_x) & (h.vehicle_x >= 0) & (h.vehicle_x <= h.bridge_length)
    ahead = (nx > x + 0.5 * h.footprint) & (nx <= x + lookahead_m) & on[:, None]
    up = np.where(ahead, h.disp, -np.inf)
    flat = int(np.argmax(up))
    k, j = divmod(flat, up.shape[1])
    if not np.isfinite(up[k, j]) or up[k, j] <= 0:
        ks = np.nonzero(on)[0]
        k = int(ks[len(ks) // 2]) if ks.size else 0
        return k, -1, 0.0
    return k, j, float(up[k, j])


#: Speeds of a crossing within this much (m/s) of each other are labelled as one speed.
SPEED_LABEL_SPREAD_M_S = 0.5


def speed_range(h: History, window_s: float = 1.0) -> tuple[float, float]:
    """(lowest, highest) vehicle speed (m/s) on the bridge, each the mean over ``window_s``
    (s) of the position (so 0.05 m GNSS noise is 0.07 m/s, not 0.7 m/s over one 0.1 s fix
    interval), within each stretch of samples with the vehicle on the bridge; (nan, nan)
    if it is not on the bridge for a whole window."""
    on = np.isfinite(h.vehicle_x) & (h.vehicle_x >= 0) & (h.vehicle_x <= h.bridge_length)
    idx = np.nonzero(on)[0]
    speeds = []
    for run in np.split(idx, np.nonzero(np.diff(idx) > 1)[0] + 1):
        if run.size < 2 or h.t[run[-1]] - h.t[run[0]] < window_s:
            continue
        t, xv = h.t[run], h.vehicle_x[run]
        grid = np.arange(t[0], t[-1] - window_s + 1e-9, 0.5 * window_s)
        speeds.append((np.interp(grid + window_s, t, xv) - np.interp(grid, t, xv)) / window_s)
    v = np.concatenate(speeds) if speeds else np.zeros(0)
    v = v[np.isfinite(v)]
    return (float(v.min()), float(v.max())) if v.size else (math.nan, math.nan)


def _label(h: History) -> str:
    """The crossing's name and speed: one value (the median) if it crossed at one speed,
    else the range ('2.0-8.0 m/s'), so a varying crossing is not labelled by its median."""
    v = speed_estimate(h)
    if not math.isfinite(v):
        return h.name
    lo, hi = speed_range(h)
    if math.isfinite(lo) and hi - lo > SPEED_LABEL_SPREAD_M_S:
        return f'{h.name} ({max(lo, 0.0):.1f}-{hi:.1f} m/s)'
    return f'{h.name} ({v:.1f} m/s)'


def _figure():
    import matplotlib
    matplotlib.use('Agg', force=False)
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=FIGSIZE_IN, layout='constrained')
    ax.grid(True, alpha=0.3)
    return fig, ax


def _save(fig, path: Path, dpi: int) -> Path:
    import matplotlib.pyplot as plt
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def _node_time(h: History, j: int, path: Path, dpi: int) -> Path:
    fig, ax = _figure()
    ax.plot(h.t, h.disp[:, j], color='tab:blue', lw=1.2, label=f'node {j}')
    k = _arrival_index(h, j)
    if k is not None:
        ax.axvline(h.t[k], color='0.4', ls='--', lw=1, label=f'vehicle at node {j}')
        if k > 0:
            i = int(np.argmax(h.disp[:k, j]))
            acc = max(float(h.disp[i, j]), 0.0)
            ax.plot([h.t[i]], [h.disp[i, j]], 'v', color='tab:red',
                    label=f'accumulation {100 * acc:.1f} cm')
    ax.axhline(0.0, color='k', lw=0.6)
    ax.set_xlabel('time t (s)')
    ax.set_ylabel(f'displacement of node {j} (m, up +)')
    ax.set_title(f'{_label(h)}: node {j} (x = {h.node_x[j]:.1f} m)')
    ax.legend(loc='lower left')
    return _save(fig, path, dpi)


def _node_xl(histories: Sequence[History], j: int, path: Path, dpi: int, title: str) -> Path:
    fig, ax = _figure()
    L = histories[0].bridge_length
    for h in histories:
        on = np.isfinite(h.vehicle_x)
        ax.plot(h.vehicle_x[on] / h.bridge_length, h.disp[on, j], lw=1.2, label=_label(h))
    ax.axvline(histories[0].node_x[j] / L, color='0.4', ls='--', lw=1,
               label=f'node {j} (x/L = {histories[0].node_x[j] / L:.2f})')
    ax.axhline(0.0, color='k', lw=0.6)
    ax.set_xlim(-0.1, 1.1)
    ax.set_xlabel(r'vehicle position $x_v / L_{bridge}$ (-)')
    ax.set_ylabel(f'displacement of node {j} (m, up +)')
    ax.set_title(title)
    ax.legend(loc='lower left', fontsize='small')
    return _save(fig, path, dpi)


def _deck_profile(h: History, path: Path, dpi: int) -> Path:
    k, j, up = deck_snapshot_index(h)
    fig, ax = _figure()
    nx = h.node_x
    for dk, alpha in ((-60, 0.25), (-30, 0.45)):
        kk = k + dk * max(1, int(round(0.01 / max(np.median(np.diff(h.t)), 1e-6))))
        if 0 <= kk < len(h.t):
            ax.plot(nx, h.disp[kk], color='tab:blue', alpha=alpha, lw=1,
                    label=f't = {h.t[kk]:.2f} s')
    ax.plot(nx, h.disp[k], 'o-', color='tab:blue', lw=1.8, ms=3, label=f't = {h.t[k]:.2f} s')
    xv = h.vehicle_x[k]
    if math.isfinite(xv):
        zv = float(np.interp(xv, nx, h.disp[k]))
        ax.plot([xv], [zv], 's', color='tab:green', ms=10, label=f'vehicle x = {xv:.1f} m')
        ax.axvspan(xv, min(xv + LOOKAHEAD_M, nx[-1]), color='tab:orange', alpha=0.08,
                   label=f'{LOOKAHEAD_M:.0f} m ahead')
    if j >= 0:
        ax.annotate(f'hill {100 * up:.1f} cm\n{nx[j] - xv:.1f} m ahead',
                    xy=(nx[j], h.disp[k, j]), xytext=(0, 28), textcoords='offset points',
                    ha='center', color='tab:red',
                    arrowprops=dict(arrowstyle='->', color='tab:red'))
    ax.axhline(0.0, color='k', lw=0.6)
    ax.set_xlabel('x along the bridge (m)')
    ax.set_ylabel('deck displacement (m, up +)')
    top = ax.secondary_xaxis('top', functions=(lambda x: x / h.bridge_length,
                                               lambda s: s * h.bridge_length))
    top.set_xlabel(r'$x / L_{bridge}$ (-)')
    ax.set_title(f'{_label(h)}: deck at the largest uplift ahead of the vehicle')
    ax.legend(loc='lower right', fontsize='small')
    lo, hi = float(np.min(h.disp[k])), float(np.max(h.disp[k]))
    pad = 0.25 * max(hi - lo, 0.01)
    ax.set_ylim(lo - pad, hi + 2.0 * pad)
    return _save(fig, path, dpi)


def plot_files(inputs: Sequence[str | os.PathLike[str]], out_dir: str | os.PathLike[str], *,
               nodes: Sequence[int] | None = None, node: int | None = None, config=None,
               dpi: int = 150, warn=None) -> list[Path]:
    """Write the figures of the module docstring for ``inputs`` into ``out_dir``.

    :param nodes: nodes of the history plots (default ``(node,)`` or the source's 3 and 6).
    :param warn: ``warn(text)`` is told what is wrong with an input that was plotted only
        in part (truncated or corrupt recording; default: Python logging's warning).
    :returns: the PNG paths written.
    :raises InputError / BagError: unreadable input, bad node, incompatible bridges.
    """
    if not inputs:
        raise InputError('plot: give at least one input (.mcap or .csv)')
    if isinstance(dpi, bool) or not isinstance(dpi, int) or not 20 <= dpi <= 600:
        raise InputError(f'--dpi must be an int in [20, 600], got {dpi!r}')
    nodes = tuple(nodes) if nodes is not None else ((node,) if node is not None else (3, 6))
    histories = [load_history(p, config) for p in inputs]
    for h in histories:
        if h.problem:
            (warn or logging.getLogger(__name__).warning)(h.problem)
    n = histories[0].pontoons
    for j in nodes:
        if not isinstance(j, (int, np.integer)) or not 0 <= j <= n:
            raise InputError(f'node {j!r} does not exist: the bridge has nodes 0..{n}')
    if len({(h.pontoons, h.pontoon_length) for h in histories}) > 1:
        raise InputError('plot: the inputs are of different bridges; plot them separately')
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InputError(f'--out {str(out)!r}: cannot create the directory: {err}') from err
    written = []
    stems: dict[str, int] = {}
    for h in histories:
        stem = h.name if h.name not in stems else f'{h.name}_{stems[h.name]}'
        stems[h.name] = stems.get(h.name, 0) + 1
        for j in nodes:
            written.append(_node_time(h, j, out / f'{stem}_node{j}_time.png', dpi))
            written.append(_node_xl([h], j, out / f'{stem}_node{j}_xL.png', dpi,
                                    f'{_label(h)}: node {j} against the vehicle position'))
        written.append(_deck_profile(h, out / f'{stem}_deck_profile.png', dpi))
    if len(histories) > 1:
        order = sorted(histories, key=lambda h: (math.isnan(speed_estimate(h)),
                                                 speed_estimate(h)))
        for j in nodes:
            written.append(_node_xl(order, j, out / f'speeds_node{j}.png', dpi,
                                    f'Node {j} for several crossings'))
    return written
