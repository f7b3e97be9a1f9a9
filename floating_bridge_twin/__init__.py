"""floating_bridge_twin: real-time digital twin of a floating ribbon-pontoon bridge.

Layers, each a subpackage that imports only the ones listed before it: ``core``
(model, multi-body dynamics, hydrostatics, hinges, the two step engines),
``analysis`` (offline crossings, modes, the wave detector, prediction, sweeps),
``io`` (MCAP recording and reading, bag input, the topic contract), ``runtime``
(the ROS-free twin: clock catch-up, input guard, advice scheduling), ``viz``
(rerun replay, plots), ``ros`` (the rclpy node shell, message conversions, the
player) and ``cli`` (the command line). The mathematics is in ``docs/physics.md``.
"""

__version__ = '0.1.0'
