"""Bags, image messages and dataset folders: the package's files on disk (no running ROS graph)."""
