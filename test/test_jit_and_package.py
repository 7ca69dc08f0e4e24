"""The compiled kernels equal their plain-Python source; the package metadata agrees."""

import configparser
import json
from pathlib import Path
import subprocess
import sys
import xml.etree.ElementTree as ElementTree

import quad_ftc
from quad_ftc.node_list import CONSOLE_SCRIPTS, NODES

ROOT = Path(__file__).resolve().parents[1]

# A 6 s flight through a fault and a roll step: every kernel branch runs.
SHORT_CASE = """
name: short
duration_s: 6.0
reference:
  kind: roll_profile
  position_m: [0.0, 0.0, 1.0]
  roll_steps_deg: [[0.0, 0.0], [1.0, 5.0], [4.0, 0.0]]
initial_state: {position_m: [0.0, 0.0, 1.0]}
faults: [{rotor: 2, loss: 0.5, onset_s: 2.0, ramp_s: 0.5}]
"""


def _state_trajectory(case_path, no_jit):
    code = ('import json, sys\n'
            'from quad_ftc.core import jit\n'
            'from quad_ftc.core.runner import run_case\n'
            'from quad_ftc.core.scenario import load_case, load_controller, load_flight\n'
            'from quad_ftc.core.vehicle import load_vehicle\n'
            f'log, _ = run_case(load_case({str(case_path)!r}), load_controller("masmc"), '
            'load_flight(), load_vehicle())\n'
            'from quad_ftc.core import flight_kernel\n'
            'compiled = type(flight_kernel.fly_kernel).__module__.startswith("numba")\n'
            'print(json.dumps([jit.JIT_ENABLED and compiled, log.state.tolist()]))\n')
    env = {'PATH': '/usr/bin:/bin', 'QUAD_FTC_NO_JIT': '1' if no_jit else '0'}
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         env=env, check=True, timeout=300)
    return json.loads(out.stdout)


def test_compiled_and_plain_python_kernels_agree(tmp_path):
    case = tmp_path / 'short.yaml'
    case.write_text(SHORT_CASE)
    jit_on, compiled = _state_trajectory(case, no_jit=False)
    jit_off, plain = _state_trajectory(case, no_jit=True)
    assert jit_on and not jit_off
    worst = max(abs(a - b) for row_a, row_b in zip(compiled, plain)
                for a, b in zip(row_a, row_b))
    # The same IEEE operations in the same order; libm and LLVM may round exp/sin apart in
    # the last bit, and the closed loop keeps such differences at that level.
    assert worst < 1e-12


def test_package_xml_is_format_3_ament_python_with_the_same_version():
    root = ElementTree.parse(ROOT / 'package.xml').getroot()
    assert root.get('format') == '3'
    assert root.findtext('name') == 'quad_ftc'
    assert root.findtext('version') == quad_ftc.__version__
    assert root.find('export/build_type').text == 'ament_python'
    depends = {e.text for e in root.findall('exec_depend')}
    assert {'rclpy', 'std_msgs', 'nav_msgs', 'diagnostic_msgs', 'rosgraph_msgs'} <= depends


def test_setup_cfg_installs_executables_where_ros2_run_looks():
    cfg = configparser.ConfigParser()
    cfg.read(ROOT / 'setup.cfg')
    assert cfg['develop']['script_dir'] == '$base/lib/quad_ftc'
    assert cfg['install']['install_scripts'] == '$base/lib/quad_ftc'
    assert (ROOT / 'resource' / 'quad_ftc').is_file()


def test_node_list_entries_resolve_to_functions():
    import importlib
    for name, target in {**CONSOLE_SCRIPTS, **NODES}.items():
        module, function = target.split(':')
        assert callable(getattr(importlib.import_module(module), function)), name


def test_readme_topic_table_is_the_code_table():
    from quad_ftc.graph.topics import markdown_table
    readme = (ROOT / 'README.md').read_text()
    start = readme.index('<!-- topics:begin -->\n') + len('<!-- topics:begin -->\n')
    end = readme.index('\n<!-- topics:end -->')
    assert readme[start:end] == markdown_table()


def test_launch_file_starts_every_node_of_the_one_list():
    import ast
    source = (ROOT / 'launch' / 'quad_ftc.launch.py').read_text()
    tree = ast.parse(source)
    imported = {alias.name for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
                and node.module == 'quad_ftc.node_list' for alias in node.names}
    assert {'NODES', 'SIM_TIME_NODES'} <= imported
    assert 'for name in NODES' in source
    # The graph's node names are the executables' names (the plant waits for them by name).
    from quad_ftc.ros.common import node_class
    assert all(node_class(name).node_name == name for name in NODES)
