"""quad_ftc: fault-tolerant quadrotor control research on ROS 2 (Nguyen & Hong 2019)."""

__version__ = '0.1.0'
