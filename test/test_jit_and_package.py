"""The compiled kernels equal their plain-Python source; the package and its wiring hold.

Behaviour, not restated literals: package.xml declares every ROS package the code imports;
the development install puts every executable where ``ros2 run`` looks; the node wiring
table drives the launcher's command lines, and each parameter it sets is one the node
declares (rclpy silently ignores an override of a parameter a node never declares).
test_launch.py checks the launch file builds its nodes from the same table.
"""

import ast
import importlib
import importlib.metadata
import importlib.util
import json
from pathlib import Path
import subprocess
import sys
import xml.etree.ElementTree as ElementTree

import pytest
import quad_ftc
from quad_ftc.core.config.parse import ros_scalar
from quad_ftc.core.config.paths import config_dir
from quad_ftc.launcher import executable, FlightPlan
from quad_ftc.node_list import (CONSOLE_SCRIPTS, flight_nodes, NODES, SIM_TIME_NODES,
                                TOOLS, WIRING)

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
            'from quad_ftc.core.sim.runner import run_case\n'
            'from quad_ftc.core.sim.scenario import load_case, load_controller, load_flight\n'
            'from quad_ftc.core.model.vehicle import load_vehicle\n'
            f'log, _ = run_case(load_case({str(case_path)!r}), load_controller("masmc"), '
            'load_flight(), load_vehicle())\n'
            'from quad_ftc.core.sim import flight_kernel\n'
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


def _ros_packages_imported():
    """Top-level ROS packages the package's modules and launch file import."""
    distributions = importlib.metadata.packages_distributions()
    sources = list((ROOT / 'quad_ftc').rglob('*.py')) + [ROOT / 'launch' / 'quad_ftc.launch.py']
    found = {}
    for path in sources:
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module] if isinstance(node, ast.ImportFrom) and node.level == 0
                     else [])
            for name in names:
                top = name.split('.')[0]
                ros = any(d.startswith('ros-') for d in distributions.get(top, ()))
                # The launch packages are not on PyPI: what the launch file imports from
                # outside the package is ROS.
                in_launch = path.suffix == '.py' and path.parent.name == 'launch' and \
                    top != 'quad_ftc' and top not in sys.stdlib_module_names
                if ros or in_launch:
                    found.setdefault(top, path.relative_to(ROOT))
    return found


def test_package_xml_declares_every_ros_package_the_code_imports():
    root = ElementTree.parse(ROOT / 'package.xml').getroot()
    assert root.findtext('version') == quad_ftc.__version__
    declared = {e.text for e in root.findall('exec_depend')}
    imported = _ros_packages_imported()
    assert {'rclpy', 'nav_msgs', 'launch_ros'} <= set(imported)   # the scan sees them
    missing = {name: str(path) for name, path in imported.items() if name not in declared}
    assert not missing, f'imported but not an exec_depend of package.xml: {missing}'


def test_the_development_install_puts_every_executable_where_ros2_run_looks():
    # `make venv` installs the package editable; setup.cfg's script_dir puts the scripts
    # in <prefix>/lib/quad_ftc/, where `ros2 run` (and the launcher) look for them.
    for name in list(NODES) + list(TOOLS) + list(CONSOLE_SCRIPTS):
        found = executable(name)
        assert found == [str(Path(sys.prefix) / 'lib' / 'quad_ftc' / name)], (name, found)


def test_node_list_entries_resolve_to_functions():
    for name, target in {**CONSOLE_SCRIPTS, **NODES, **TOOLS}.items():
        module, function = target.split(':')
        assert callable(getattr(importlib.import_module(module), function)), name


def _parse_ros_args(args):
    """(parameter files, {name: value}) of a ``--ros-args`` list, values read as ROS does."""
    assert args[0] == '--ros-args'
    files, params = [], {}
    for flag, value in zip(args[1::2], args[2::2]):
        if flag == '--params-file':
            files.append(value)
        else:
            assert flag == '-p', flag
            name, text = value.split(':=', 1)
            params[name] = ros_scalar(text)
    return files, params


@pytest.mark.parametrize('vehicle', [None, '/some/vehicle.yaml'])
@pytest.mark.parametrize('law', ['masmc', 'active_ftc'])
def test_the_wiring_table_drives_the_launchers_arguments_for_every_node(law, vehicle):
    from quad_ftc.ros.common import node_class
    plan = FlightPlan(Path('/c/case.yaml'), config_dir() / f'{law}.yaml', Path('/c/f.yaml'),
                      Path('/bags/out'), Path(vehicle) if vehicle else None, lockstep=False,
                      real_time_factor=2.5)
    values = {'case_file': '/c/case.yaml', 'vehicle_file': vehicle, 'law': law,
              'out': '/bags/out', 'lockstep': False, 'real_time_factor': 2.5,
              # the ideal world: no world parameter is passed (test_world_graph: a world's)
              'world': None, 'world_entropy': None, 'world_topics': None}
    paths = {'flight': '/c/f.yaml', 'controller': str(config_dir() / f'{law}.yaml')}
    assert plan.nodes() == flight_nodes(law)
    for name in plan.nodes():
        files, params = _parse_ros_args(plan.arguments(name))
        row = WIRING[name]
        assert files == [paths['flight']] + [paths[key] for key in row['files']], name
        expected = {'use_sim_time': name in SIM_TIME_NODES}
        for parameter, source in row['parameters'].items():
            value = values[source] if isinstance(source, str) else source
            if value is not None:
                expected[parameter] = value
        assert params == expected, name
        # Each parameter set is one the node declares, and its value passes the node's
        # own field (a misspelt name would be ignored by rclpy, silently).
        fields = importlib.import_module(node_class(name).__module__).FIELDS
        for parameter, value in params.items():
            if parameter != 'use_sim_time':
                assert parameter in fields, (name, parameter)
                fields[parameter].parse(value, f'{name}: {parameter}', ros_types=True)
