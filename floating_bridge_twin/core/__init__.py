"""The physics core: the immutable bridge model, its mutable state, and the algorithms on both.
Homogeneous (4x4) matrices and the chain's kinematics, the mass matrix and loads
(gravity, buoyancy, added mass, damping, the moving vehicle), the hinge stops, the
static solve, configuration loading and the error classes; ``core.engines`` holds the
step engines. Imports numpy, scipy and PyYAML only (numba in ``engines.fast``); never
ROS, MCAP, rerun or matplotlib, and nothing else of this package.
"""
