"""colcon build in a scratch workspace; the installed executables run as `ros2 run` would.

`ros2 run quad_ftc NAME` looks up the package prefix with ament_index_python and runs
`<prefix>/lib/quad_ftc/NAME`. ros2cli is not on PyPI, so this test does the same two steps
by hand against a real `colcon build` of a copy of the sources (nothing is written into the
checkout).
"""

import hashlib
import json
import os
from pathlib import Path
import shlex
import shutil
import signal
import subprocess
import sys
import time

import pytest

from quad_ftc.launcher import claim_domain_id
from quad_ftc.node_list import CONSOLE_SCRIPTS, NODES, SIM_TIME_NODES, TOOLS

pytestmark = pytest.mark.graph

PACKAGE = 'quad_ftc'
CHECKOUT = Path(__file__).resolve().parents[1]
SOURCES = ('package.xml', 'setup.py', 'setup.cfg', 'resource', 'quad_ftc', 'config', 'launch')
COLCON = Path(sys.executable).parent / 'colcon'
# Claimed (a lock file) for the whole test session, so no concurrent run shares it.
DOMAIN_ID, _DOMAIN_LOCK = claim_domain_id(20, 89)
READY_TIMEOUT_S = 30.0
EXIT_TIMEOUT_S = 15.0

PREFIX_PROBE = """
import json
from ament_index_python.packages import get_package_prefix
import quad_ftc
from quad_ftc.core.config.paths import config_dir
from quad_ftc.core.jit import cache_dir
print(json.dumps({'prefix': get_package_prefix('quad_ftc'), 'module': quad_ftc.__file__,
                  'config': str(config_dir()), 'cache': str(cache_dir())}))
"""


def _env():
    """Return the environment for everything started here: this host, own domain."""
    env = dict(os.environ)
    env.pop('QUAD_FTC_CONFIG_DIR', None)
    env['ROS_DOMAIN_ID'] = str(DOMAIN_ID)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    return env


def _sourced(setup_bash, command):
    """Argv for bash running `command` (a list) after sourcing `setup_bash`."""
    return ['bash', '-c', 'source ' + shlex.quote(str(setup_bash)) + ' && exec '
            + shlex.join(str(part) for part in command)]


def _tail(path, limit=4000):
    text = Path(path).read_text(errors='replace') if Path(path).exists() else '<no log>'
    return text[-limit:]


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    """Build a copy of the package with colcon, once; return the workspace directory."""
    ws = tmp_path_factory.mktemp('colcon') / 'ws'
    src = ws / 'src' / PACKAGE
    src.mkdir(parents=True)
    for name in SOURCES:
        source = CHECKOUT / name
        if source.is_dir():
            shutil.copytree(source, src / name,
                            ignore=shutil.ignore_patterns('__pycache__', '*.pyc'))
        else:
            shutil.copy2(source, src / name)
    absent = [d for d in ('build', 'install', 'log') if not (CHECKOUT / d).exists()]
    assert COLCON.is_file(), f'no colcon next to {sys.executable}'
    result = subprocess.run(
        [str(COLCON), 'build', '--base-paths', 'src', '--event-handlers', 'console_direct+'],
        cwd=ws, env=_env(), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True, timeout=300)
    assert result.returncode == 0, f'colcon build failed:\n{result.stdout}'
    leaked = [d for d in absent if (CHECKOUT / d).exists()]
    assert not leaked, f'colcon build wrote into the checkout: {leaked}'
    assert (ws / 'install' / 'setup.bash').is_file(), result.stdout
    return ws


@pytest.fixture(scope='module')
def installed(workspace):
    """Resolve, in the sourced workspace, the package prefix, module file and config dir."""
    setup_bash = workspace / 'install' / 'setup.bash'
    result = subprocess.run(
        _sourced(setup_bash, [sys.executable, '-c', PREFIX_PROBE]), cwd=workspace.parent,
        env=_env(), stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr
    found = json.loads(result.stdout.strip().splitlines()[-1])
    # The installed copy's numba cache (numba keys it by source path: the checkout's does
    # not serve it; in the folder of its core's version, core/jit.py), filled once here,
    # as conftest fills the checkout's: each node below
    # would otherwise compile the kernels at its start (fault_detector took over the 30 s
    # READY_TIMEOUT_S of a loaded machine doing so), and the CLI's `sim` its flight kernel.
    warm = subprocess.run(
        _sourced(setup_bash, [sys.executable, str(Path(__file__).with_name('numba_warm.py')),
                              'nasmc']),
        cwd=workspace.parent, env=_env(), stdin=subprocess.DEVNULL, capture_output=True,
        text=True, timeout=600)
    assert warm.returncode == 0, warm.stdout + warm.stderr
    # numba names a source folder's cache <name>_<SHA-1 of its absolute path>.
    model = os.path.join(os.path.dirname(os.path.abspath(found['module'])), 'core', 'model')
    folder = Path(found['cache']) / f'model_{hashlib.sha1(model.encode()).hexdigest()}'
    assert any(folder.glob('*.nbi')), f'no numba cache for the install in {folder}'
    return {'setup_bash': setup_bash, 'install': workspace / 'install',
            'prefix': Path(found['prefix']), 'module': Path(found['module']),
            'config': Path(found['config']), 'tmp': workspace.parent}


def test_the_package_prefix_is_the_workspace_install(installed):
    install = installed['install'].resolve()
    prefix = installed['prefix'].resolve()
    assert prefix.is_relative_to(install), (prefix, install)
    # The sourced environment imports the installed copy, not the checkout.
    assert installed['module'].resolve().is_relative_to(prefix), installed['module']
    assert installed['config'].resolve() == prefix / 'share' / PACKAGE / 'config'


def test_every_executable_and_data_file_is_installed(installed):
    prefix = installed['prefix']
    for name in list(NODES) + list(TOOLS) + list(CONSOLE_SCRIPTS):
        exe = prefix / 'lib' / PACKAGE / name
        assert exe.is_file(), f'{exe} not installed'
        assert os.access(exe, os.X_OK), f'{exe} is not executable'
    share = prefix / 'share' / PACKAGE
    for relative in ('config/cases/case1.yaml', 'package.xml', 'launch/quad_ftc.launch.py'):
        assert (share / relative).is_file(), f'{share / relative} not installed'


def _wait_for_ready(proc, log, name):
    marker = f'[{name}]: ready'
    deadline = time.monotonic() + READY_TIMEOUT_S
    while time.monotonic() < deadline:
        if marker in _tail(log, limit=1 << 20):
            return
        if proc.poll() is not None:
            pytest.fail(f'{name} exited ({proc.returncode}) before ready:\n{_tail(log)}')
        time.sleep(0.05)
    pytest.fail(f'{name} not ready within {READY_TIMEOUT_S} s:\n{_tail(log)}')


@pytest.mark.parametrize('name', list(NODES))
def test_installed_node_starts_and_stops_on_sigint(installed, name):
    tmp = installed['tmp']
    exe = installed['prefix'] / 'lib' / PACKAGE / name
    sim_time = 'true' if name in SIM_TIME_NODES else 'false'
    args = [exe, '--ros-args', '-p', f'use_sim_time:={sim_time}']
    if name == 'recorder':
        args += ['-p', f'out:={tmp / ("bag_" + name)}']
    log = tmp / f'{name}.log'
    proc = None
    try:
        with open(log, 'wb') as out:
            proc = subprocess.Popen(_sourced(installed['setup_bash'], args), cwd=tmp,
                                    env=_env(), stdin=subprocess.DEVNULL, stdout=out,
                                    stderr=subprocess.STDOUT, start_new_session=True)
        _wait_for_ready(proc, log, name)
        os.kill(proc.pid, signal.SIGINT)
        try:
            code = proc.wait(timeout=EXIT_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            pytest.fail(f'{name} still running {EXIT_TIMEOUT_S} s after SIGINT:\n{_tail(log)}')
        assert code == 0, f'{name} exited with {code} on SIGINT:\n{_tail(log)}'
    finally:
        if proc is not None and proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait()


def test_installed_bag_replay_refuses_a_missing_bag_in_one_line(installed):
    # A tool, not a flight node: it needs a bag, so without one it stops at once, exit 2.
    exe = installed['prefix'] / 'lib' / PACKAGE / 'bag_replay'
    missing = installed['tmp'] / 'no_such_bag'
    result = subprocess.run(
        _sourced(installed['setup_bash'], [exe, '--ros-args', '-p', f'bag:={missing}']),
        cwd=installed['tmp'], env=_env(), stdin=subprocess.DEVNULL, capture_output=True,
        text=True, timeout=60)
    assert result.returncode == 2, result.stdout + result.stderr
    assert result.stderr.strip() == f'[bag_replay] error: {missing}: bag not found (no such ' \
        'directory)', result.stderr


def test_installed_cli_finds_the_installed_config(installed):
    exe = installed['prefix'] / 'lib' / PACKAGE / 'quad-ftc'
    result = subprocess.run(
        _sourced(installed['setup_bash'],
                 [exe, 'sim', '--case', 'case1', '--controller', 'nasmc', '--json']),
        cwd=installed['tmp'], env=_env(), stdin=subprocess.DEVNULL, capture_output=True,
        text=True, timeout=90)
    assert result.returncode == 0, result.stdout + result.stderr
    card = json.loads(result.stdout)
    assert card['case'] == 'case1', card
