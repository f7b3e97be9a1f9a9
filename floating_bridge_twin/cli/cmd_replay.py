"""Sub-commands ``replay`` (a twin recording into rerun) and ``plot`` (PNG figures).

    floating-bridge-twin replay RECORDING.mcap [--rrd FILE] [--spawn] [--connect URL]
        [--start S] [--end S] [--nodes 3,6] [--progress auto|on|off]
    floating-bridge-twin plot RECORDING.mcap|HISTORY.csv [...] --out DIR [--nodes 3,6]
        [--config SCENARIO.yaml]

Also the executables ``replay`` and ``plot`` of the ROS package (``ros2 run
floating_bridge_twin replay ...``): :func:`replay_main`, :func:`plot_main`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import floating_bridge_twin.cli.main as cli
from floating_bridge_twin.core.errors import InputError

__all__ = ['replay_main', 'plot_main']

#: ``--progress auto`` shows the bar on a terminal for files larger than this (bytes).
PROGRESS_AUTO_BYTES = 5_000_000


def _nodes(text: str) -> tuple[int, ...]:
    try:
        nodes = tuple(int(v) for v in text.split(',') if v.strip())
    except ValueError as err:
        raise argparse.ArgumentTypeError(
            f'--nodes must be comma-separated node indices such as 3,6, got {text!r}') from err
    if not nodes or min(nodes) < 0:
        raise argparse.ArgumentTypeError(f'--nodes must list node indices >= 0, got {text!r}')
    return nodes


def _cmd_replay(args) -> int:
    from floating_bridge_twin.viz.replay import replay
    path = Path(args.recording)
    if args.progress == 'auto':
        try:
            big = path.stat().st_size > PROGRESS_AUTO_BYTES
        except OSError:
            big = False
        progress = big and sys.stderr.isatty()
    else:
        progress = args.progress == 'on'
    if args.rrd is None and not args.spawn and args.connect is None:
        raise InputError('replay: give --rrd FILE, --spawn or --connect URL '
                         '(where the rerun data should go)')
    s = replay(path, rrd=args.rrd, spawn=args.spawn, connect=args.connect, nodes=args.nodes,
               start_s=args.start, end_s=args.end, progress=progress, config=args.config)
    where = ', '.join(w for w in (f'saved to {args.rrd}' if args.rrd else '',
                                  'viewer spawned' if args.spawn else '',
                                  f'sent to {args.connect}' if args.connect else '') if w)
    print(f'replay: {s.describe()}; {where}')
    if s.error is not None:
        print(f'replay: warning: the file is damaged, replayed what could be read: {s.error}',
              file=sys.stderr)
        return 1
    if not s.complete:
        print('replay: warning: the recording was not finished (writer killed?); '
              'replayed up to its last complete chunk', file=sys.stderr)
    return 0


def _cmd_plot(args) -> int:
    from floating_bridge_twin.viz.plots import plot_files
    problems = []

    def warn(text):
        problems.append(text)
        print(f'plot: warning: {text}', file=sys.stderr)
    written = plot_files(args.inputs, args.out, nodes=args.nodes, config=args.config,
                         dpi=args.dpi, warn=warn)
    for p in written:
        print(p)
    # as replay: a cut tail is a warning (0), plotted past damage is a partial result (1)
    return 1 if any('is corrupt' in t for t in problems) else 0


def _add(sub) -> None:
    r = sub.add_parser('replay', help='replay a twin recording (MCAP) into rerun',
                       description='Log a twin recording to rerun on its own time line: '
                                   '3-D bridge, time series, warnings; default blueprint.')
    r.add_argument('recording', help='MCAP file recorded by the twin (record_path), or a '
                                     '`simulate --csv` history')
    r.add_argument('--rrd', help='save to this .rrd file (headless; open with `rerun FILE`)')
    r.add_argument('--spawn', action='store_true', help='start a rerun viewer and stream to it')
    r.add_argument('--connect', metavar='URL',
                   help='stream to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy')
    r.add_argument('--start', type=float, metavar='S',
                   help='replay from this time, s since the first message')
    r.add_argument('--end', type=float, metavar='S',
                   help='replay up to this time, s since the first message')
    r.add_argument('--nodes', type=_nodes, default=(3, 6), metavar='J,K',
                   help='node displacement series shown by default (default 3,6)')
    r.add_argument('--config', help='scenario YAML of a CSV history (default: the bundled '
                                    'reference_50t.yaml); recordings carry their model')
    r.add_argument('--progress', choices=['auto', 'on', 'off'], default='auto',
                   help='progress bar on stderr (auto: on a terminal for files > 5 MB)')
    r.set_defaults(func=_cmd_replay)
    p = sub.add_parser('plot', help='PNG figures of recordings or simulate CSV histories',
                       description='Displacement history of a node against time and x/L, '
                                   'several inputs on one plot, deck profile snapshot.')
    p.add_argument('inputs', nargs='+', help='twin recordings (.mcap) or simulate --csv files')
    p.add_argument('--out', required=True, help='output directory for the PNG files')
    p.add_argument('--nodes', type=_nodes, default=(3, 6), metavar='J,K',
                   help='nodes of the history plots (default 3,6)')
    p.add_argument('--config', help='scenario YAML giving the bridge of CSV inputs '
                                    '(default: the bundled reference_50t.yaml)')
    p.add_argument('--dpi', type=int, default=150, help='resolution (default 150)')
    p.set_defaults(func=_cmd_plot)


cli.register(_add)


def _run(name: str, argv: list[str] | None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    return cli.main([name] + _drop_ros_args(argv))


def _drop_ros_args(argv: list[str]) -> list[str]:
    """Remove ``--ros-args ... [--]`` blocks (``ros2 run`` may pass them), without rclpy."""
    out, inside = [], False
    for a in argv:
        if a == '--ros-args':
            inside = True
        elif inside and a == '--':
            inside = False
        elif not inside:
            out.append(a)
    return out


def replay_main(argv: list[str] | None = None) -> int:
    """Console script ``replay`` (same options as ``floating-bridge-twin replay``)."""
    return _run('replay', argv)


def plot_main(argv: list[str] | None = None) -> int:
    """Console script ``plot`` (same options as ``floating-bridge-twin plot``)."""
    return _run('plot', argv)


if __name__ == '__main__':  # pragma: no cover
    sys.exit(replay_main())
