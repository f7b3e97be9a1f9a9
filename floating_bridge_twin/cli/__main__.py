"""``python -m floating_bridge_twin.cli``: the command line."""
import sys

if sys.argv[1:2] == ['twin']:
    # straight to the node's launcher: a clean stop on SIGINT / SIGTERM from here on
    from floating_bridge_twin.ros.launch import twin_main
    sys.exit(twin_main(['twin'] + sys.argv[2:]))

from floating_bridge_twin.cli.main import main  # noqa: E402

sys.exit(main())
