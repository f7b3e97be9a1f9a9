"""The ROS 2 face of the twin: the rclpy node shell over the ``runtime`` twin, conversions
between messages and core arrays, and the bag player.
The only subpackage that imports rclpy (with ``cli``, which starts the node).
"""
