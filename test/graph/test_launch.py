"""The launch file under the real ROS 2 launch (ros2/launch, launch_ros), wherever it imports.

The launch packages are not on PyPI: these tests run where a ROS 2 install (or its launch
packages on PYTHONPATH) makes them importable, and skip, saying how to get them, elsewhere.
Each test lays out the ament prefix it needs itself, as a colcon symlink install does
(setup.py's data_files linked under share/, lib/quad_ftc the development install's
executables), so quad_ftc is in the ament index without a colcon build. Then the launch
description is built from node_list's wiring table, ``--show-args`` lists every argument,
and cases 2 (MASMC) and 5 (active FTC) fly through ``ros2 launch`` in a subprocess, on a
domain of their own, to bags that score exactly as ``quad-ftc sim`` scores the same
flights, and the launch ends by itself, the recorder stopped last.
"""

import importlib.util
import json
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import time

from conftest import offline_flight
import pytest
from quad_ftc.node_list import flight_nodes, NODES, SIM_TIME_NODES, WIRING

ROOT = Path(__file__).resolve().parents[2]
LAUNCH_FILE = ROOT / 'launch' / 'quad_ftc.launch.py'
# A flight is 30 simulated s; under load (two cores, six processes) case 5 took 200 s.
FLIGHT_TIMEOUT_S = 900.0
SHOW_ARGS_TIMEOUT_S = 120.0
HOW_TO_INSTALL = (
    'the ROS 2 launch packages are not importable (ros2/launch and launch_ros; not on '
    'PyPI): source a ROS 2 Jazzy install (source /opt/ros/jazzy/setup.bash), or put both '
    '(with osrf_pycommon, and ros2cli/ros2launch for `ros2 launch`) on PYTHONPATH')


def _importable(*names):
    return all(importlib.util.find_spec(name) is not None for name in names)


def _launch_importable():
    # launch_ros first: without the real package, the checkout's launch/ folder would
    # import as a namespace package named 'launch'.
    if not _importable('launch_ros', 'osrf_pycommon'):
        return False
    import launch
    return hasattr(launch, 'LaunchDescription')


pytestmark = pytest.mark.skipif(not _launch_importable(), reason=HOW_TO_INSTALL)

# `ros2 launch` where ros2cli and ros2launch import (a ROS 2 install), else launch's own
# LaunchService with the same arguments.
ROS2 = [sys.executable, '-c', 'import sys; from ros2cli.cli import main; sys.exit(main())']
LAUNCH_SERVICE = """
import sys
from launch import LaunchService
from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
path, *arguments = sys.argv[1:]
service = LaunchService(argv=arguments)
service.include_launch_description(IncludeLaunchDescription(
    PythonLaunchDescriptionSource(path),
    launch_arguments=[tuple(a.split(':=', 1)) for a in arguments]))
sys.exit(service.run())
"""
DATA_FILES = """
import json
import setuptools  # noqa: F401 - first: its distutils
from distutils.core import run_setup
print(json.dumps(run_setup('setup.py', stop_after='init').data_files))
"""


def _launch_command(prefix, arguments):
    """Argv of ``ros2 launch quad_ftc quad_ftc.launch.py ARGUMENTS`` (or LaunchService)."""
    if _importable('ros2cli', 'ros2launch'):
        return [*ROS2, 'launch', 'quad_ftc', 'quad_ftc.launch.py', *arguments]
    launch_file = prefix / 'share' / 'quad_ftc' / 'launch' / 'quad_ftc.launch.py'
    return [sys.executable, '-c', LAUNCH_SERVICE, str(launch_file), *arguments]


@pytest.fixture(scope='module')
def ament_prefix(tmp_path_factory):
    """Lay out quad_ftc's ament prefix as ``colcon build --symlink-install`` would.

    Every data file of setup.py linked at its place under share/ (real directories: the
    launch file is found by walking share/quad_ftc), lib/quad_ftc linked to the
    development install's executables (setup.cfg's script_dir).
    """
    prefix = tmp_path_factory.mktemp('ament') / 'prefix'
    listed = subprocess.run([sys.executable, '-c', DATA_FILES], cwd=ROOT, check=True,
                            capture_output=True, text=True, timeout=60)
    for directory, files in json.loads(listed.stdout.strip().splitlines()[-1]):
        (prefix / directory).mkdir(parents=True, exist_ok=True)
        for name in files:
            (prefix / directory / Path(name).name).symlink_to(ROOT / name)
    scripts = Path(sys.prefix) / 'lib' / 'quad_ftc'
    assert (scripts / 'plant_sim').is_file(), f'no executables in {scripts} (make venv)'
    (prefix / 'lib').mkdir()
    (prefix / 'lib' / 'quad_ftc').symlink_to(scripts)
    return prefix


@pytest.fixture
def ament_environment(ament_prefix, monkeypatch):
    """Put the prefix first on AMENT_PREFIX_PATH (this process and its children)."""
    monkeypatch.setenv('AMENT_PREFIX_PATH', os.pathsep.join([str(ament_prefix), sys.prefix]))
    monkeypatch.delenv('QUAD_FTC_CONFIG_DIR', raising=False)
    return ament_prefix


def _launch_module():
    spec = importlib.util.spec_from_file_location('quad_ftc_launch', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_launch_description_is_built_from_the_wiring_table(ament_environment, monkeypatch):
    from launch import LaunchContext
    from launch.actions import DeclareLaunchArgument, SetEnvironmentVariable
    from launch.utilities import perform_substitutions
    from launch_ros.actions import Node
    from launch_ros.utilities import evaluate_parameters, normalize_parameters
    monkeypatch.delenv('FASTRTPS_DEFAULT_PROFILES_FILE', raising=False)
    monkeypatch.delenv('ROS_STATIC_PEERS', raising=False)
    module = _launch_module()
    description = module.generate_launch_description()
    context = LaunchContext()
    context.launch_configurations.update({'case': 'case1', 'controller': 'active_ftc',
                                          'out': '/bags/x'})
    for entity in description.entities:
        if isinstance(entity, DeclareLaunchArgument):
            context.launch_configurations.setdefault(entity.name, entity.default_value[0].text)
    share = ament_environment / 'share' / 'quad_ftc'
    config = share / 'config'
    # The environment of quad-ftc fly: LOCALHOST unless set, and its Fast DDS profile.
    environment = {perform_substitutions(context, entity.name):
                   perform_substitutions(context, entity.value)
                   for entity in description.entities
                   if isinstance(entity, SetEnvironmentVariable)}
    assert environment == {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                           'FASTRTPS_DEFAULT_PROFILES_FILE':
                           str(config / 'fastdds_localhost.xml')}
    nodes = [e for e in description.entities if isinstance(e, Node)]
    assert [n.node_executable for n in nodes] == list(NODES)
    # What a Node does with its parameters when it runs (normalize, then evaluate in the
    # context), through launch_ros's public functions.
    parameters_of = module.node_parameters(str(config))
    for node in nodes:
        name = node.node_executable
        evaluated = evaluate_parameters(context, normalize_parameters(parameters_of[name]))
        files = [str(p) for p in evaluated if isinstance(p, Path)]
        params = {}
        for group in evaluated:
            if isinstance(group, dict):
                params.update(group)
        row = WIRING[name]
        assert files == [str(config / 'flight.yaml')] + [
            str(config / 'active_ftc.yaml') for _ in row['files']], name
        assert params['use_sim_time'] is (name in SIM_TIME_NODES), name
        assert set(params) == {'use_sim_time', *row['parameters']}, name
        if 'case' in params:
            assert params['case'] == str(config / 'cases' / 'case1.yaml'), name


def _environment(domain_id):
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    return env


def test_show_args_lists_every_argument(ament_environment, domain_id):
    arguments = _launch_module().ARGUMENTS
    assert len(arguments) == 8
    if not _importable('ros2cli', 'ros2launch'):
        pytest.skip("--show-args is ros2launch's (ros2cli): " + HOW_TO_INSTALL)
    result = subprocess.run(_launch_command(ament_environment, ['--show-args']),
                            env=_environment(domain_id), stdin=subprocess.DEVNULL,
                            capture_output=True, text=True, timeout=SHOW_ARGS_TIMEOUT_S)
    assert result.returncode == 0, result.stdout + result.stderr
    shown = re.findall(r"^    '(\w+)':\n        (.*)\n        \(default: '(.*)'\)$",
                       result.stdout, re.MULTILINE)
    assert shown == [(name, description, default)
                     for name, (default, description) in arguments.items()], result.stdout


_STARTED = re.compile(r'\[INFO\] \[(\w+)-\d+\]: process started with pid \[(\d+)\]')


def _started(log_text):
    """{process label: pid} of what launch started (label: the node's executable name)."""
    return {name: int(pid) for name, pid in _STARTED.findall(log_text)}


def _end_everything(launch, log_text):
    """Kill the launch's process group, and every process it started by PID.

    The recorder runs in a session of its own: the group does not hold it.
    """
    pids = list(_started(log_text).values())
    if launch.poll() is None:
        os.killpg(launch.pid, signal.SIGKILL)
        launch.wait()
    for pid in pids:
        try:
            with open(f'/proc/{pid}/cmdline', 'rb') as cmdline:
                ours = b'quad_ftc' in cmdline.read()
        except OSError:
            continue   # gone
        if ours:
            os.kill(pid, signal.SIGKILL)


def _launch_flight(ament_environment, domain_id, tmp_path, case, law, *more):
    """Fly ``ros2 launch`` with these arguments; check it ended as quad-ftc fly ends one.

    Returns (the bag, wall seconds).
    """
    bag = tmp_path / 'bag'
    log_path = tmp_path / 'launch.log'
    command = _launch_command(ament_environment, [f'case:={case}', f'controller:={law}',
                                                  f'out:={bag}', *more])
    with open(log_path, 'wb') as log:
        launch = subprocess.Popen(command, env=_environment(domain_id), cwd=tmp_path,
                                  stdin=subprocess.DEVNULL, stdout=log,
                                  stderr=subprocess.STDOUT, start_new_session=True)
    start = time.monotonic()
    try:
        try:
            status = launch.wait(timeout=FLIGHT_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            pytest.fail(f'ros2 launch still running after {FLIGHT_TIMEOUT_S:g} s; its log '
                        f'ends:\n{log_path.read_text(errors="replace")[-3000:]}')
        text = log_path.read_text(errors='replace')
        assert status == 0, f'ros2 launch exited {status}:\n{text[-3000:]}'
        started = _started(text)
        assert sorted(started) == sorted(flight_nodes(law)), started
        # Ended by itself: nothing it started is still there.
        alive = [name for name, pid in started.items() if Path(f'/proc/{pid}').exists()]
        assert not alive, f'still running after the launch ended: {alive}'
    finally:
        _end_everything(launch, log_path.read_text(errors='replace'))
    # The flight's end, in launch's own log lines: plant_sim first, the recorder last.
    order = [m.group(1) for m in re.finditer(
        r'\[INFO\] \[(\w+)-\d+\]: process has finished cleanly', text)]
    assert order[0] == 'plant_sim' and order[-1] == 'recorder', order
    assert sorted(order) == sorted(flight_nodes(law)), order
    return bag, time.monotonic() - start


@pytest.mark.graph
@pytest.mark.slow
@pytest.mark.parametrize('case, law', [('case2', 'masmc'), ('case5', 'active_ftc')])
def test_ros2_launch_flies_to_a_bag_that_scores_as_sim_and_ends_by_itself(
        ament_environment, domain_id, tmp_path, case, law):
    from quad_ftc.analysis.bag_log import score_bag
    bag, wall_s = _launch_flight(ament_environment, domain_id, tmp_path, case, law)
    card = score_bag(bag)[2]
    _, offline = offline_flight(case, law)
    differ = {key: (card.get(key), value) for key, value in offline.items()
              if key != 'wall_time_s' and card.get(key) != value}
    assert not differ, f'the bag scores unlike quad-ftc sim ({wall_s:.0f} s flight): {differ}'


@pytest.mark.graph
@pytest.mark.slow
def test_ros2_launch_flies_a_world_flight_as_sim_flies_it(ament_environment, domain_id,
                                                          tmp_path):
    from quad_ftc.analysis.bag_log import read_flight
    from quad_ftc.core.model.vehicle import load_vehicle
    from quad_ftc.core.sim.runner import run_case
    from quad_ftc.core.sim.scenario import load_case, load_controller, load_flight
    from quad_ftc.core.sim.world import load_world
    bag, _ = _launch_flight(ament_environment, domain_id, tmp_path, 'case2', 'masmc',
                            'world:=px4_sitl', 'seed:=1')
    offline, _ = run_case(load_case('case2'), load_controller('masmc'), load_flight(),
                          load_vehicle(), world=load_world('px4_sitl'), entropy=(1,))
    assert read_flight(bag).log.equals(offline)
