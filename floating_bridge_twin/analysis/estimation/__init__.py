"""State estimation from pontoon sensors: what an IMU or a GNSS receiver on a pontoon
reads for a state of the model (:mod:`~floating_bridge_twin.analysis.estimation.sensors`:
the sensor layout of the parameters file and the observation operator, vectorised over
ensemble members), the ensemble Kalman filter's analysis on plain arrays (``enkf``, a
local ETKF) and the twin estimator that forecasts with the fast engine over the ensemble
(``estimator``). Like the rest of ``analysis``, it imports ``core`` and numpy/scipy only,
never ROS, MCAP, rosbags, rerun or matplotlib: bags are read and written in ``io`` and
``cli``, the node's subscriptions live in ``ros``.
"""
