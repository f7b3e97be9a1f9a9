"""floating_bridge_twin: real-time digital twin of a floating ribbon-pontoon bridge.

The core (``homogeneous``, ``model``, ``config``, ``hydro``, ``vehicle``,
``dynamics``, ``hinges``, ``integrator``, ``statics``) imports numpy and scipy
only; the ROS 2 node, recorder and replay are thin layers over it.
"""

__version__ = '0.1.0'
