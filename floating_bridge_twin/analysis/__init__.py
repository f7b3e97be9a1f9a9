"""What the core's motion means: offline crossings, accumulation, modes, the wave detector,
prediction and speed advice (the physics, not its scheduling), sweeps and energy.

Imports ``core`` and numpy/scipy (``sweep`` draws its plot with matplotlib only in the
function that writes it, never at import); never ROS, MCAP, rosbags or rerun.
"""
