"""The core must run without ROS: no module under quad_ftc/core imports rclpy or messages."""

import ast
from pathlib import Path
import subprocess
import sys

CORE = Path(__file__).resolve().parents[2] / 'quad_ftc' / 'core'
ROS_MODULES = ('rclpy', 'rosidl_runtime_py', 'std_msgs', 'geometry_msgs', 'nav_msgs',
               'sensor_msgs', 'diagnostic_msgs', 'rosgraph_msgs', 'rcl_interfaces',
               'launch', 'launch_ros', 'ament_index_python')


def _imported_modules(path):
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            yield node.module


def test_no_core_file_imports_ros():
    files = sorted(CORE.rglob('*.py'))
    assert len(files) >= 10, 'the core should be found and have its modules'
    offenders = [(f.relative_to(CORE), m) for f in files for m in _imported_modules(f)
                 if m.split('.')[0] in ROS_MODULES]
    assert offenders == []


def test_importing_every_core_module_loads_no_ros_module():
    modules = ['quad_ftc.core.' + '.'.join(f.relative_to(CORE).with_suffix('').parts)
               for f in sorted(CORE.rglob('*.py')) if f.name != '__init__.py']
    code = ('import importlib, sys\n'
            f'for m in {modules!r}: importlib.import_module(m)\n'
            f'print(sorted(m for m in sys.modules if m.split(".")[0] in {ROS_MODULES!r}))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == '[]'
