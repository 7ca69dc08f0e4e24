"""The ROS-free core: vehicle, dynamics, faults, controllers, references, metrics, runner.

Nothing under this package may import rclpy (test/test_core_is_pure.py enforces it), so the
offline runner, the benchmarks and the bag scorer run the exact code the nodes wrap.
"""
