"""Pictures of recorded runs: replay of a twin recording or a ``simulate --csv`` history into
rerun (``replay`` drives ``scene``, ``geometry``, ``csv_replay`` and ``summary``) and
matplotlib plots of recordings (``plots``) and sweeps (``sweep_plot``); imports ``core``,
``analysis`` and ``io``, rerun-sdk and matplotlib, never rclpy.
"""
