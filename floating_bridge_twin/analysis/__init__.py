"""What the core's motion means: offline crossings, accumulation, modes, the wave detector,
prediction and speed advice (the physics, not its scheduling), sweeps and energy; imports
``core`` and numpy/scipy only, never ROS, MCAP, rosbags, rerun or matplotlib (the sweep's
plot is in ``viz``).
"""
