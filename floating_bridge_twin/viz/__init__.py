"""Pictures of recorded runs: replay of a twin recording into a rerun ``.rrd`` and plots
(matplotlib) of recordings and sweeps.

Imports ``core``, ``analysis`` and ``io``, rerun-sdk and matplotlib; never rclpy.
"""
