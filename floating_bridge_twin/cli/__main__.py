"""``python -m floating_bridge_twin.cli``: the command line."""
import sys

from floating_bridge_twin.cli.main import main

sys.exit(main())
