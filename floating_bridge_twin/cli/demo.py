"""``make demo``: the twin node run on a bundled vehicle bag, with an MCAP recording and a summary.

    python -m floating_bridge_twin.cli.demo [--out out/demo] [--bag BAG.mcap] [--duration S]
    python -m floating_bridge_twin.cli.demo --reference [--out out/demo/reference]

Default: a real :class:`~floating_bridge_twin.ros.node.TwinNode` (in this process, a private
rclpy context on a random ``ROS_DOMAIN_ID``, localhost discovery) with
``use_sim_time``, ``input_bag`` = the bag (default ``bags/realistic_crossing_50t.mcap``)
and ``record_path`` = ``OUT/twin.mcap`` (replaced on purpose: ``record_overwrite``), run by
:func:`floating_bridge_twin.ros.lockstep.run_lockstep`.
A driver node publishes ``/clock`` one timer period (1 / ``rate_hz``) at a time and
waits for the twin's tick, so the run goes as fast as the core allows, never drops
a step, and is the same run a live twin would make at real time. Afterwards the
recording is read back with rosbags (an independent reader) and ``OUT/summary.md``
and ``OUT/summary.json`` give the warning levels seen, the largest accumulation
(when, where, how far ahead of the vehicle), per-topic counts and the node's health
(overruns, dropped steps, step time, real-time factor).

``--reference``: the source's reference cases simulated offline (50 t at 3, 6, 9, 10,
15 m/s at node 6; 135 t at 1.87 m/s at node 3) on the machine's cores, writing
``summary.json``, ``summary.md`` and ``node_histories.png``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from floating_bridge_twin.core.config import config_dir
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.analysis.simulate import simulate
from floating_bridge_twin.io.contract import (TOPIC_ADVISED, TOPIC_DISP, TOPIC_POSES,
                                              TOPIC_WARNING)

__all__ = ['main', 'summarize_recording']

LEVELS = ('OK', 'WARN', 'ERROR', 'STALE')


def _default_bag() -> Path:
    """``bags/realistic_crossing_50t.mcap`` beside ``msg_config`` (source tree or share/)."""
    return config_dir().parent / 'bags' / 'realistic_crossing_50t.mcap'


def _level(status) -> int:
    lv = status.level
    return lv[0] if isinstance(lv, (bytes, bytearray)) else int(lv)


def _float(kv: dict, key: str) -> float:
    try:
        return float(kv[key])
    except (KeyError, ValueError):
        return math.nan


def summarize_recording(path: Path, t0_ns: int) -> dict:
    """Read a twin recording with rosbags: per-topic counts, warning levels, largest
    accumulation (m) with its time (s after ``t0_ns``), place and vehicle position,
    advised speed range, and whether every displacement was finite."""
    from rosbags.highlevel import AnyReader
    counts: dict[str, int] = {}
    levels = {name: 0 for name in LEVELS}
    first_level_s: dict[str, float] = {}
    best = {'accumulation_m': -math.inf}
    advised = []
    disp_max = -math.inf
    disp_min = math.inf
    finite = True
    with AnyReader([Path(path)]) as reader:
        for conn in reader.connections:
            counts.setdefault(conn.topic, 0)
        for conn, t, raw in reader.messages():
            counts[conn.topic] += 1
            if conn.topic.endswith(TOPIC_WARNING):
                st = reader.deserialize(raw, conn.msgtype).status[0]
                name = LEVELS[_level(st)] if _level(st) < len(LEVELS) else str(_level(st))
                levels[name] = levels.get(name, 0) + 1
                first_level_s.setdefault(name, (t - t0_ns) * 1e-9)
                kv = {v.key: v.value for v in st.values}
                acc = _float(kv, 'accumulation_m')
                if acc > best['accumulation_m']:
                    best = {'accumulation_m': acc, 't_s': (t - t0_ns) * 1e-9,
                            'x_m': _float(kv, 'accumulation_x_m'),
                            'vehicle_x_m': _float(kv, 'vehicle_x_m'),
                            'level': name, 'message': st.message}
            elif conn.topic.endswith(TOPIC_ADVISED):
                advised.append(float(reader.deserialize(raw, conn.msgtype).data))
            elif conn.topic.endswith(TOPIC_DISP):
                d = np.asarray(reader.deserialize(raw, conn.msgtype).data, dtype=float)
                finite = finite and bool(np.all(np.isfinite(d)))
                disp_max = max(disp_max, float(np.max(d)))
                disp_min = min(disp_min, float(np.min(d)))
    return {'counts': counts, 'warning_levels': levels, 'first_time_at_level_s': first_level_s,
            'max_accumulation': best,
            'advised_speed_m_s': {'min': min(advised), 'max': max(advised)} if advised else {},
            'displacement_range_m': [disp_min, disp_max], 'displacements_finite': finite}


def _summary_md(health: dict, rec: dict) -> str:
    b = rec['max_accumulation']
    ahead = b.get('x_m', math.nan) - b.get('vehicle_x_m', math.nan)
    lines = [
        '# Twin demo', '',
        f"Bag `{health['bag']}`, twin of {health['pontoons']} pontoons "
        f"({health.get('hydro_model', '?')} water), dt "
        f"{health['dt_s'] * 1e3:g} ms, {health['rate_hz']:g} Hz, under use_sim_time with "
        f"/clock driven one tick at a time. Recording: `{health['recording']}` "
        '(replaced on purpose each run).', '',
        '## Wave warning', '',
        f"Thresholds: WARN at {health['warn_accumulation_m']:g} m, ERROR at "
        f"{health['error_accumulation_m']:g} m of accumulation ahead of the vehicle.", '',
        '| level | messages | first at (s) |', '|---|---|---|']
    for name, n in rec['warning_levels'].items():
        first = rec['first_time_at_level_s'].get(name)
        lines.append(f"| {name} | {n} | {'-' if first is None else f'{first:.2f}'} |")
    lines += ['',
              f"Largest accumulation ahead of the vehicle: **{b['accumulation_m']:.4f} m** "
              f"at t = {b.get('t_s', math.nan):.2f} s, node x = {b.get('x_m', math.nan):.1f} m, "
              f"{ahead:.1f} m ahead of the vehicle (at x = {b.get('vehicle_x_m', math.nan):.1f} m)"
              f", level {b.get('level', '?')}.", '']
    if rec['advised_speed_m_s']:
        a = rec['advised_speed_m_s']
        lines.append(f"Advised speed: {a['min']:.2f} .. {a['max']:.2f} m/s.")
    lo, hi = rec['displacement_range_m']
    lines += [f"Node displacements: {lo:.4f} .. {hi:.4f} m "
              f"({'all finite' if rec['displacements_finite'] else 'NON-FINITE VALUES'}).", '',
              '## Recording (read back with rosbags)', '', '| topic | messages |', '|---|---|']
    lines += [f'| `{t}` | {n} |' for t, n in sorted(rec['counts'].items())]
    lines += ['', '## Node health', '',
              f"- sim time {health['sim_time_s']:.2f} s in {health['steps']} steps, "
              f"{health['ticks']} ticks",
              f"- wall time {health['wall_s']:.1f} s: real-time factor "
              f"{health['real_time_factor']:.2f}, mean core step {health['mean_step_us']:.0f} us",
              f"- overruns {health['overruns']}, dropped steps {health['dropped_steps']}, "
              f"numerical errors {health['numerical_errors']}, clock stalls "
              f"{health['clock_stalls']}",
              f"- inputs received {health['received_inputs']}, rejected "
              f"{health['rejected_inputs']} (by reason: "
              f"{health['rejected_by_reason'] or 'none'}), clock jumps back "
              f"{health['clock_jumps_back']}"]
    if rec['warning_levels'].get('STALE'):
        lines.append('- STALE warnings are expected before the bag\'s first position fix '
                     '(the vehicle\'s state is unknown) and at the end: the bag is over and '
                     'no input has come for longer than stale_after_s.')
    lines.append('')
    return '\n'.join(lines)


def _twin_main(args) -> int:
    from floating_bridge_twin.ros.lockstep import run_lockstep   # rclpy only for this job
    bag = Path(args.bag) if args.bag else _default_bag()
    out = Path(args.out or 'out/demo')
    print(f'twin demo: {bag} -> {out / "twin.mcap"}', flush=True)
    health = run_lockstep(bag, out, duration_s=args.duration, domain_id=args.domain_id,
                          config=args.config)
    rec = summarize_recording(out / 'twin.mcap', health['bag_start_ns'])
    (out / 'summary.json').write_text(json.dumps({'node': health, 'recording': rec}, indent=2))
    text = _summary_md(health, rec)
    (out / 'summary.md').write_text(text)
    print(text)
    print(f'wrote {out / "twin.mcap"}, {out / "summary.md"}, {out / "summary.json"}')
    ok = (rec['displacements_finite'] and rec['counts'].get('/' + TOPIC_POSES, 0) > 0
          and health['numerical_errors'] == 0)
    return 0 if ok else 1


# ============================================================================ reference cases
CASES = [('reference_50t.yaml', s, 6) for s in (3.0, 6.0, 9.0, 10.0, 15.0)] + [
    ('reference_135t.yaml', 1.87, 3)]


def _run(case):
    name, speed, node = case
    model = BridgeModel.from_yaml(config_dir() / name)
    res = simulate(model, speed_m_s=speed)
    step = max(1, int(round(0.01 / model.dt)))
    return {'config': name, 'speed_m_s': speed, 'node': node,
            'mass_kg': model.vehicle_mass, 'bridge_length_m': model.bridge_length,
            't': res.t[::step].tolist(), 'x': res.vehicle_x[::step].tolist(),
            'disp': res.disp[::step, node].tolist(), 'summary': res.summary}


def _reference_main(args) -> int:
    out = Path(args.out or 'out/demo/reference')
    out.mkdir(parents=True, exist_ok=True)
    workers = max(1, min(len(CASES), os.cpu_count() or 1))
    with ProcessPoolExecutor(workers) as pool:
        runs = list(pool.map(_run, CASES))
    rows = []
    for r in runs:
        s = r['summary']
        rows.append({'case': f"{r['mass_kg'] / 1000:g} t at {r['speed_m_s']:g} m/s",
                     'node': r['node'],
                     'accumulation_m': s['nodes'][r['node']]['accumulation_m'],
                     'min_m': s['nodes'][r['node']]['min_m'],
                     'bridge_max_accumulation_m': s['max_accumulation_m'],
                     'real_time_factor': s['run']['real_time_factor']})
    (out / 'summary.json').write_text(
        json.dumps({'cases': rows, 'runs': [r['summary'] for r in runs]}, indent=2))
    lines = ['| case | node | accumulation (m) | min (m) | bridge max accumulation (m) | '
             'real-time factor |', '|---|---|---|---|---|---|']
    lines += [f"| {r['case']} | {r['node']} | {r['accumulation_m']:.3f} | {r['min_m']:.3f} | "
              f"{r['bridge_max_accumulation_m']:.3f} | {r['real_time_factor']:.2f} |"
              for r in rows]
    (out / 'summary.md').write_text('\n'.join(lines) + '\n')

    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    for r in runs:
        xl = np.array(r['x']) / r['bridge_length_m']
        ax = axes[0] if r['mass_kg'] < 100000 else axes[1]
        ax.plot(xl, r['disp'], label=f"{r['speed_m_s']:g} m/s")
    for ax, node, title in ((axes[0], 6, '50 t load, node 6'), (axes[1], 3, '135 t load, node 3')):
        ax.axvline(node * 6.7 / 100.5, color='k', lw=0.6, ls=':')
        ax.set_xlabel('vehicle position x / L_bridge (1)')
        ax.set_ylabel(f'node {node} displacement (m)')
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(out / 'node_histories.png', dpi=110)
    print('\n'.join(lines))
    print(f'wrote {out / "summary.json"}, {out / "summary.md"}, {out / "node_histories.png"}')
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='python -m floating_bridge_twin.cli.demo',
                                 description=__doc__.split('\n')[0])
    ap.add_argument('--out', help='output folder (default out/demo; with --reference '
                                  'out/demo/reference)')
    ap.add_argument('--reference', action='store_true',
                    help='simulate the reference cases offline instead of running the twin')
    ap.add_argument('--bag', help='vehicle bag (default bags/realistic_crossing_50t.mcap)')
    ap.add_argument('--duration', type=float,
                    help='sim time to run, s (default: the bag plus 3 s)')
    ap.add_argument('--domain-id', type=int, help='ROS_DOMAIN_ID to use (default random 1..101)')
    ap.add_argument('--config', help='scenario YAML of the twin (default: the node\'s, the bundled '
                                     'reference_50t.yaml, bem water; msg_config/'
                                     'reference_50t_coefficients.yaml is the coefficient model)')
    args = ap.parse_args(argv)
    if args.reference:
        return _reference_main(args)
    from floating_bridge_twin.core.errors import BridgeTwinError
    try:
        return _twin_main(args)
    except BridgeTwinError as err:
        print(f'demo: error: {err}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
