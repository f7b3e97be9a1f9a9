"""Data in and out of files: the MCAP recorder and its writer thread, the one MCAP reading
path (used by bag input, recovery and replay), recovery of truncated recordings, vehicle bag
input, message definitions and CDR encoders, and the topic contract (``contract``).
Imports ``core``, mcap and mcap-ros2-support; never rclpy (nor rosbags, kept for tests).
"""
