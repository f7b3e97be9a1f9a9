"""Entry points of the ``twin`` and ``play`` executables: usage, and a clean stop at any moment.

Nothing here imports rclpy at module level: ``twin --help`` / ``play --help`` print their
usage without loading ROS, and the SIGINT / SIGTERM handlers are installed before the
heavy imports (rclpy, numpy, numba: a second or more at start-up), so a signal at any
moment of start-up (imports, ``rclpy.init``, the model, the engine's warm-up, the
publishers) stops the program with exit status 0 and no traceback. ``rclpy.init``
installs its own handlers afterwards (they shut the context down) and chains to these,
so the stop is the same once the node spins (the recording is finished by the node).

What cannot be covered: a signal in the first ~20 ms, while the Python interpreter
itself starts, before any line of the program runs (the default action applies).
"""

from __future__ import annotations

import signal
import sys

__all__ = ['twin_main', 'play_main', 'TWIN_USAGE', 'install_stop_handlers', 'stop_signal']

TWIN_USAGE = """\
usage: twin [-h] [--managed] [--ros-args [-p NAME:=VALUE ...] [--params-file FILE] [-r __ns:=/NS] ...]

The floating-bridge digital twin as a ROS 2 node (name 'twin'). It subscribes to
vehicle/speed, vehicle/position and vehicle/mass (or reads -p input_bag:=BAG), steps the
bridge on the node clock and publishes bridge/pontoon_poses, bridge/node_displacements,
bridge/markers, bridge/wave_warning, bridge/advised_speed and diagnostics.

  -h, --help     show this message and exit (ROS is not started)
  --managed      run as a ROS 2 managed (lifecycle) node: it starts unconfigured; drive it
                 with `floating-bridge-twin lifecycle set configure|activate|...`
  --ros-args     ROS 2 arguments, e.g.
                   --params-file msg_config/twin_params.yaml
                   -p use_sim_time:=true -p record_path:=out/run.mcap

Parameters (names, defaults, units, ranges): msg_config/twin_params.yaml and the README
("Parameters"). SIGINT or SIGTERM stops the node with exit status 0 and finishes the
recording.
"""

_STOP = {'signum': None}


def stop_signal() -> int | None:
    """The signal that asked the program to stop (None: none yet)."""
    return _STOP['signum']


def _on_signal(signum, _frame):
    # the first SIGINT / SIGTERM raises KeyboardInterrupt where the main thread is; later
    # ones only note themselves (the stop is under way: no second exception in clean-up)
    if _STOP['signum'] is None:
        _STOP['signum'] = signum
        raise KeyboardInterrupt(signal.Signals(signum).name)


def install_stop_handlers() -> None:
    """SIGINT and SIGTERM raise KeyboardInterrupt once (main thread only)."""
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, _on_signal)


def _wants_help(args: list[str]) -> bool:
    """-h / --help among the program's own arguments (those before --ros-args)."""
    own = args[:args.index('--ros-args')] if '--ros-args' in args else args
    return any(a in ('-h', '--help') for a in own)


def _guarded(run, argv: list[str]) -> int:
    """Run ``run(argv)``; a stop signal at any point gives exit status 0, quietly."""
    try:
        return run(argv) or 0
    except KeyboardInterrupt:
        return 0
    except BaseException as err:        # noqa: BLE001 - only swallowed after a stop signal
        if _STOP['signum'] is None or isinstance(err, SystemExit):
            raise
        # e.g. rcl's "context is invalid" from a call the signal's context shut-down cut
        # short: the program was asked to stop and stops
        return 0


def twin_main(argv: list[str] | None = None) -> int:
    """``twin [--ros-args ...]`` (argv[0] is the program name)."""
    install_stop_handlers()
    argv = list(sys.argv if argv is None else argv)
    if _wants_help(argv[1:]):
        sys.stdout.write(TWIN_USAGE)
        return 0

    def run(a):
        from floating_bridge_twin.ros.run_node import main
        return main(a)
    return _guarded(run, argv)


def play_main(argv: list[str] | None = None) -> int:
    """``play BAG [...]`` (argv[0] is the program name); ``--help`` without ROS."""
    install_stop_handlers()
    argv = list(sys.argv if argv is None else argv)

    def run(a):
        if _wants_help(a[1:]):
            from floating_bridge_twin.ros.player import build_parser   # imports rclpy, not init
            build_parser().print_help()
            return 0
        from floating_bridge_twin.ros.player import main
        return main(a)
    return _guarded(run, argv)


if __name__ == '__main__':  # pragma: no cover
    sys.exit(twin_main())
