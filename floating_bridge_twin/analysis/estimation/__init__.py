"""State and parameter estimation from pontoon sensors: the ensemble Kalman filter on plain
arrays (``enkf``), the sensor layout and observation operator (``sensors``) and the twin
estimator that runs the fast engine over the ensemble (``estimator``); imports ``core``
and numpy/scipy only, never ROS, MCAP, rosbags, rerun or matplotlib.
"""
