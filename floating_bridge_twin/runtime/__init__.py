"""The twin as a running program, without ROS: ``twin`` (the :class:`Twin`: clock catch-up and
lag, vehicle inputs through the input guard and tracker, detector and advisor scheduling,
sensor hooks), ``params`` (the parameter table and its rule), ``health`` and
``tick_stats`` (the health counters), ``recording_sink`` (recordings to the writer thread),
``advisor`` / ``advice_worker`` (the speed advice, in the tick or a child process),
``twin_outputs`` (what a tick publishes), ``sensor_fusion`` / ``assimilation`` /
``assimilation_worker`` (the pontoon sensors' ensemble Kalman filter, in the tick or a
child process), ``input_guard``, ``wave_detector`` and ``log``. Imports ``core``, ``analysis`` and ``io``;
never rclpy, so all of it is testable without ROS.
"""
