"""The one list of executables: setup.py, the launcher and the launch file read it.

Kept free of imports so setup.py can read it before any dependency is installed.
"""

# Console scripts: name -> 'module:function'. ROS nodes are marked by NODES below.
CONSOLE_SCRIPTS = {
    'quad-ftc': 'quad_ftc.cli:main',
}

# ROS 2 node executables (`ros2 run quad_ftc NAME`), in launch order.
NODES = {}
