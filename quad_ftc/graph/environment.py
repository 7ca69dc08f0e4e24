"""The environment every quad_ftc ROS 2 process runs in: discovery range, domain, transport.

One place for the defaults, used by ``quad-ftc fly`` (each node's environment), the composed
graph and ``quad-ftc replay`` (this process's own): discovery stays on this host unless the
caller sets a range, each flight gets a ROS_DOMAIN_ID no other quad_ftc run on the machine
holds, and Fast DDS gets the project's profile (config/fastdds_localhost.xml, whose comments
say why). No rclpy here: the launcher and the CLI import it before any node exists.
"""

import argparse
import contextlib
import fcntl
import os
from pathlib import Path
import tempfile

from quad_ftc.core.config.paths import config_dir

DEFAULT_DISCOVERY_RANGE = 'LOCALHOST'
# The variables this module sets; a process copies exactly these (``use_ros_environment``).
ROS_KEYS = ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'FASTRTPS_DEFAULT_PROFILES_FILE', 'ROS_DOMAIN_ID')
DOMAIN_LOCK_DIR = Path(tempfile.gettempdir()) / 'quad_ftc_domains'
DOMAIN_IDS = range(0, 102)   # what ROS 2 allows with the default port mapping


def domain_id_argument(text):
    """Read a ROS_DOMAIN_ID (``--domain-id``), refused in one short line, not 102 choices."""
    try:
        value = int(text)
    except ValueError:
        value = None
    if value not in DOMAIN_IDS:
        raise argparse.ArgumentTypeError(
            f'expected an integer {DOMAIN_IDS[0]}..{DOMAIN_IDS[-1]}, got {text!r}')
    return value


class RosEnvironmentError(RuntimeError):
    """No domain could be had; the message says why."""


def claim_domain_id(first=1, last=101):
    """Take a ROS_DOMAIN_ID no other quad_ftc flight or test on this machine holds.

    Returns (domain id, lock file): the id is ours while the file stays open. Two graphs in
    one domain would hear each other's /quad/state.
    """
    DOMAIN_LOCK_DIR.mkdir(exist_ok=True)
    start = first + os.getpid() % (last - first + 1)
    for offset in range(last - first + 1):
        domain = first + (start - first + offset) % (last - first + 1)
        lock = open(DOMAIN_LOCK_DIR / f'{domain}.lock', 'w')
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return domain, lock
        except OSError:
            lock.close()
    raise RosEnvironmentError(f'every ROS_DOMAIN_ID in {first}..{last} is taken by a quad_ftc '
                              'run')


@contextlib.contextmanager
def flight_domain(domain_id=None):
    """Yield the domain a flight runs in: ``domain_id``, else $ROS_DOMAIN_ID, else a claimed one.

    A claimed domain is released when the block ends.
    """
    lock = None
    if domain_id is None and 'ROS_DOMAIN_ID' not in os.environ:
        domain_id, lock = claim_domain_id()
    try:
        yield domain_id if domain_id is not None else int(os.environ['ROS_DOMAIN_ID'])
    finally:
        if lock:
            lock.close()


# Ranges that keep every participant on this host (ROS_STATIC_PEERS aside).
ONE_HOST_RANGES = ('LOCALHOST', 'OFF')


def fastdds_profile(env, directory=None):
    """Return the Fast DDS profile for ``env``'s discovery range and static peers.

    On one host, user data goes over UDP on 127.0.0.1 (config/fastdds_localhost.xml); a
    graph that may span hosts (SUBNET, SYSTEM_DEFAULT, or any ROS_STATIC_PEERS) gets the
    same timings on every interface, UDPv4 only (config/fastdds_network.xml): a peer on
    another host cannot reach 127.0.0.1. ``directory``: where the profiles are (default
    config_dir(); the launch file gives the package's share/quad_ftc/config).
    """
    one_host = (env.get('ROS_AUTOMATIC_DISCOVERY_RANGE', DEFAULT_DISCOVERY_RANGE)
                in ONE_HOST_RANGES and not env.get('ROS_STATIC_PEERS', '').strip())
    return str(Path(directory or config_dir())
               / ('fastdds_localhost.xml' if one_host else 'fastdds_network.xml'))


def fastdds_variables(env, directory=None):
    """Return the Fast DDS variables a process with environment ``env`` gets: {name: value}.

    Empty if ``env`` names a profile of its own. ``quad-ftc fly`` (``ros_environment``) and
    the launch file both set these.
    """
    if env.get('FASTRTPS_DEFAULT_PROFILES_FILE'):
        return {}
    variables = {'FASTRTPS_DEFAULT_PROFILES_FILE': fastdds_profile(env, directory)}
    if variables['FASTRTPS_DEFAULT_PROFILES_FILE'].endswith('fastdds_network.xml') and \
            'FASTDDS_BUILTIN_TRANSPORTS' not in env:
        # No shared memory at all, discovery included. Its ports live in /dev/shm, which
        # network namespaces and containers on one machine share, while each picks its
        # participant ids by probing its own UDP ports: two "hosts" can then open the same
        # shared-memory port (suspected, not shown, for 2 in 8 two-host test flights that
        # never started; a race between the veth and the nodes explains them as well:
        # docs/troubleshooting.md, the two-host test).
        variables['FASTDDS_BUILTIN_TRANSPORTS'] = 'UDPv4'
    return variables


def ros_environment(domain_id=None, base=None, discovery_range=None):
    """Build a ROS 2 process's environment from ``base`` (default: this process's).

    ``discovery_range`` replaces the caller's; without either, LOCALHOST. The domain is
    ``domain_id``, else the caller's ROS_DOMAIN_ID; with neither it is an error (a flight
    never falls back to the default domain 0, where another graph may live).
    """
    env = dict(os.environ if base is None else base)
    if discovery_range:
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = discovery_range
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', DEFAULT_DISCOVERY_RANGE)
    env.update(fastdds_variables(env))
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    elif 'ROS_DOMAIN_ID' not in env:
        raise RosEnvironmentError('no ROS_DOMAIN_ID: give one (--domain-id) or claim one '
                                  '(claim_domain_id)')
    env.setdefault('PYTHONUNBUFFERED', '1')
    return env


def use_ros_environment(domain_id=None, discovery_range=None):
    """Set this process's ROS 2 variables (before rclpy starts) as ``ros_environment`` says."""
    env = ros_environment(domain_id, discovery_range=discovery_range)
    for key in ROS_KEYS:
        os.environ[key] = env[key]
    return env
