"""ROS-free core: geometry and vision that the nodes and the command line share.

Nothing below this package imports rclpy or any message package; a test enforces it.
"""
