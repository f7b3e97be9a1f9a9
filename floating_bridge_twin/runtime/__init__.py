"""The twin as a running program, without ROS: clock catch-up and lag, inputs through the
input guard, detector and advisor scheduling (in the tick or in a worker process), and the
health counters.
Imports ``core``, ``analysis`` and ``io``; never rclpy, so all of it is testable without ROS.
"""
