"""The plot of a speed x mass sweep (:func:`floating_bridge_twin.analysis.sweep.sweep`): the
accumulation at the sweep's node and bridge-wide against vehicle speed, one line per mass."""

from __future__ import annotations

from pathlib import Path

__all__ = ['write_plot']


def write_plot(rows: list[dict], path: str | Path) -> Path:
    """PNG: accumulation at the node (left) and bridge-wide (right) vs speed, per mass."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    node = rows[0]['node'] if rows else 0
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for mass in sorted({r['mass_kg'] for r in rows}):
        sel = sorted((r for r in rows if r['mass_kg'] == mass), key=lambda r: r['speed_m_s'])
        v = [r['speed_m_s'] for r in sel]
        axes[0].plot(v, [r['node_accumulation_m'] for r in sel], 'o-', label=f'{mass / 1000:g} t')
        axes[1].plot(v, [r['max_accumulation_m'] for r in sel], 'o-', label=f'{mass / 1000:g} t')
    axes[0].set_title(f'accumulation at node {node}')
    axes[1].set_title('bridge-wide accumulation (largest over nodes)')
    for ax in axes:
        ax.set_xlabel('vehicle speed (m/s)')
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel('accumulation (m)')
    axes[1].legend(title='vehicle mass')
    fig.tight_layout()
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p
