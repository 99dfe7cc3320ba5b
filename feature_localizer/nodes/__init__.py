"""The rclpy nodes of the package, one per module, thin wrappers over `core`."""
