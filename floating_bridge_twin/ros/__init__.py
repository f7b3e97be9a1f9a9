"""The ROS 2 face of the twin: the rclpy node shell over the ``runtime`` twin, conversions
between messages and core arrays, the bag player and the lock-step ``/clock`` driver.
The only subpackage that imports rclpy (``cli`` reaches rclpy only through it).
"""
