"""Thin rclpy nodes: plant, controller, reference, recorder."""
