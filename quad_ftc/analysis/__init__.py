"""Post-flight analysis from bags (no rclpy): flight logs, scorecards."""
