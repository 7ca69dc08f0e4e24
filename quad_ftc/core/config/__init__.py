"""Reading configuration files: the YAML dialect ROS 2 reads, field specs, where config/ is.

The lowest layer of the core: it imports nothing of quad_ftc.
"""
