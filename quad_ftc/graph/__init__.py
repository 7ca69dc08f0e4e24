"""The node graph as data (no rclpy): topics, QoS, types, who publishes and subscribes."""
