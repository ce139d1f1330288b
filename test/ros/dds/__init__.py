"""The nodes over real DDS: each test starts real rclpy nodes on loopback."""
