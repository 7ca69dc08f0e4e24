"""The rclpy layer: thin nodes around the core, and what they share."""
