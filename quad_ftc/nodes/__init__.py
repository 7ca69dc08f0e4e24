"""The graph's executables: thin rclpy nodes around quad_ftc.core."""
