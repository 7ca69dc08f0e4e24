"""One flight across two hosts: two network namespaces joined by a veth pair (root only).

plant_sim and the recorder run in one namespace, the controllers and the fault injector in
the other; they find each other through ROS_STATIC_PEERS or SUBNET multicast, and every
message between them crosses the veth as UDP (config/fastdds_network.xml pins user data to
UDPv4: the namespaces share /dev/shm, so shared memory could otherwise carry it; the byte
counters of the veth show it did not). The lockstep makes the flight deterministic, so its
bag must decode to the very messages of the same flight on one host.
"""

import json
import os
import secrets
import shutil
import signal
import subprocess
import time

import pytest
from quad_ftc.bag import open_bag, validate_bag
from quad_ftc.core.config.paths import config_dir
from quad_ftc.graph.topics import POSITION_TICK_STATE, recorded_in, topic as topic_row
from quad_ftc.launcher import (claim_domain_id, default_flight_file, FlightPlan, fly,
                               fly_graph, Graph, Host, ros_environment)
import yaml

NEEDS_ROOT = pytest.mark.skipif(os.geteuid() != 0 or not shutil.which('ip'),
                                reason='network namespaces need root and iproute2 (CI: root)')

# The two "hosts": each namespace holds only its loopback and one end of the veth, with no
# route anywhere else, so nothing the nodes send can leave the pair. The addresses are from
# 198.18.0.0/15 (RFC 2544: reserved for benchmarking, never routed on real networks); on
# this machine eth0 sits in 192.0.2.0/24 (TEST-NET-1), the usual choice for such tests.
# They live inside the namespaces only, so two test runs at once cannot collide either.
PREFIX_LEN = 30
ADDRESS = {'plant': '198.18.0.1', 'control': '198.18.0.2'}
# Who runs where: the plant's side records; the other flies the vehicle.
SIDE = {'plant_sim': 'plant', 'recorder': 'plant', 'fault_injector': 'control',
        'position_controller': 'control', 'attitude_controller': 'control'}
# Case 1 ten times faster: its roll steps and its fault at a tenth of their times, 3 s of
# flight (1500 ticks), so the whole protocol (setpoints, the fault, the recorder's
# progress) crosses the veth in a few seconds of wall time.
TIME_SCALE = 0.1
# How long a veth end may take to report its carrier (operstate UP) once both ends are up:
# the kernel batches such link events to one run a second (observed: up to 1.1 s), so 10 s
# is slack for a loaded machine, not a measured need.
LINK_UP_TIMEOUT_S = 10.0


@pytest.mark.parametrize('given, profile', [
    ({}, 'fastdds_localhost.xml'),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}, 'fastdds_localhost.xml'),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'}, 'fastdds_localhost.xml'),
    ({'ROS_STATIC_PEERS': ' '}, 'fastdds_localhost.xml'),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}, 'fastdds_network.xml'),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT'}, 'fastdds_network.xml'),
    ({'ROS_STATIC_PEERS': '192.168.1.7;robot.local'}, 'fastdds_network.xml'),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'FASTRTPS_DEFAULT_PROFILES_FILE': '/my.xml'},
     '/my.xml'),
])
def test_a_graph_that_may_span_hosts_gets_the_network_profile(given, profile):
    env = ros_environment(7, base=given)
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'] == (
        profile if profile.startswith('/') else str(config_dir() / profile))
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == given.get('ROS_AUTOMATIC_DISCOVERY_RANGE',
                                                             'LOCALHOST')


def _ip(*args, check=True):
    return subprocess.run(['ip', *args], check=check, capture_output=True, text=True)


def _wait_until_running(hosts):
    """Wait until each end of the veth has operstate UP (IFF_RUNNING) in its namespace.

    Fast DDS lists a participant's interfaces once, when it is created, and skips any not
    RUNNING (IPFinder::getIPs): a node started before its end of the veth is RUNNING never
    offers or uses that address, and neither side ever sees the other. Both ends are
    numbered 2 in their fresh namespaces, so the kernel takes the carrier change for a
    non-urgent link event and applies it up to a second later; nodes that start faster than
    that (a quiet machine) lost the race (docs/troubleshooting.md, the two-host test).
    """
    deadline = time.monotonic() + LINK_UP_TIMEOUT_S
    waiting = dict(hosts)
    while waiting:
        for side, (namespace, device) in list(waiting.items()):
            links = json.loads(_ip('-n', namespace, '-j', 'link', 'show').stdout)
            if any(link['ifname'] == device and link.get('operstate') == 'UP'
                   for link in links):
                del waiting[side]
        if waiting and time.monotonic() > deadline:
            raise TimeoutError(f'veth ends not RUNNING (operstate UP) after '
                               f'{LINK_UP_TIMEOUT_S:g} s: {sorted(waiting.values())}')
        if waiting:
            time.sleep(0.02)


@pytest.fixture
def two_hosts():
    """Make two network namespaces joined by a veth pair: {side: (namespace, device)}.

    Names unique to this run (the PID and a random byte); the namespaces made here are
    removed whatever happens, after ending (by PID) any process still inside: only this
    test's nodes can be there.
    """
    tag = f'qftc{os.getpid()}{secrets.token_hex(1)}'   # at most 15 characters, as devices
    hosts = {side: (f'{tag}{side[0]}', f'{tag}{side[0]}') for side in ADDRESS}
    made = []
    try:
        for namespace, _ in hosts.values():
            _ip('netns', 'add', namespace)
            made.append(namespace)
            _ip('-n', namespace, 'link', 'set', 'lo', 'up')
        (ns_a, dev_a), (ns_b, dev_b) = hosts['plant'], hosts['control']
        _ip('-n', ns_a, 'link', 'add', dev_a, 'type', 'veth', 'peer', 'name', dev_b,
            'netns', ns_b)
        for side, (namespace, device) in hosts.items():
            _ip('-n', namespace, 'addr', 'add', f'{ADDRESS[side]}/{PREFIX_LEN}', 'dev', device)
            _ip('-n', namespace, 'link', 'set', device, 'up')
        _wait_until_running(hosts)
        yield hosts
    finally:
        for namespace in made:
            for pid in _ip('netns', 'pids', namespace, check=False).stdout.split():
                try:
                    os.kill(int(pid), signal.SIGKILL)
                except ProcessLookupError:
                    pass
            _ip('netns', 'del', namespace, check=False)


def _fast_case1(tmp_path):
    case = yaml.safe_load((config_dir() / 'cases' / 'case1.yaml').read_text())
    case['name'] = 'case1_fast'
    case['duration_s'] = case['duration_s'] * TIME_SCALE
    steps = case['reference']['roll_steps_deg']
    case['reference']['roll_steps_deg'] = [[t * TIME_SCALE, deg] for t, deg in steps]
    for fault in case['faults']:
        fault['onset_s'] = fault['onset_s'] * TIME_SCALE
    path = tmp_path / 'case1_fast.yaml'
    path.write_text(yaml.safe_dump(case))
    return path


def _plan(case_file, out):
    return FlightPlan(case_file, config_dir() / 'masmc.yaml', default_flight_file(), out)


def _interfaces(namespace):
    """{device: (rx bytes, tx bytes)} of a namespace."""
    links = json.loads(_ip('-n', namespace, '-s', '-j', 'link', 'show').stdout)
    return {link['ifname']: (link['stats64']['rx']['bytes'], link['stats64']['tx']['bytes'])
            for link in links}


def _streams(bag):
    """{topic: [(log time ns, decoded message)]}: a bag as timed streams, decoded.

    Every channel of the bag, those without a message too (/quad/parameter_changes: no
    node changes a parameter in this flight).
    """
    with open_bag(bag) as reader:
        out = {topic: [] for topic in reader.topics}
        for topic, t_ns, msg in reader.decoded():
            out[topic].append((t_ns, repr(msg)))
        custom = dict(reader.custom_data)
    return out, custom


def _payload_bytes(bag, topics):
    """Return the CDR bytes the bag holds on ``topics``."""
    with open_bag(bag) as reader:
        return sum(len(data) for _, _, _, _, data in reader.records(topics))


@pytest.fixture(scope='module')
def one_host(tmp_path_factory):
    """Fly the same flight on one host (LOCALHOST, every node here): (case file, bag)."""
    out = tmp_path_factory.mktemp('one_host')
    case = _fast_case1(out)
    domain, lock = claim_domain_id(20, 89)
    try:
        with pytest.MonkeyPatch.context() as patch:
            patch.setenv('QUAD_FTC_NO_JIT', '1')   # as the two-host flights
            patch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
            fly(_plan(case, out / 'bag'), domain_id=domain, timeout_s=300)
    finally:
        lock.close()
    return case, out / 'bag'


# How the two sides find each other. Static peers: LOCALHOST discovery plus the other
# side's address (no multicast at all). SUBNET: Fast DDS's multicast discovery, which inside
# the namespaces reaches only the other end of the veth.
DISCOVERY = {'static_peers': 'LOCALHOST', 'subnet': 'SUBNET'}


@pytest.mark.graph
@pytest.mark.two_hosts
@NEEDS_ROOT
@pytest.mark.parametrize('discovery', sorted(DISCOVERY))
def test_a_flight_across_two_hosts_records_the_one_host_bag(
        tmp_path, domain_id, two_hosts, one_host, monkeypatch, discovery):
    monkeypatch.setenv('QUAD_FTC_NO_JIT', '1')   # 1500 ticks need no numba cache load
    case, one_host_bag = one_host
    hosts = {}
    for side, (namespace, _) in two_hosts.items():
        # Without this process's own profile and transports: a composed flight earlier in
        # the session sets them here (for one host), and a profile already set would win.
        base = {key: value for key, value in os.environ.items()
                if key not in ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_BUILTIN_TRANSPORTS',
                               'ROS_STATIC_PEERS')}
        if discovery == 'static_peers':
            base['ROS_STATIC_PEERS'] = ADDRESS['control' if side == 'plant' else 'plant']
        env = ros_environment(domain_id, base=base, discovery_range=DISCOVERY[discovery])
        # A graph that may span hosts gets the profile without 127.0.0.1 (which a peer on
        # another host cannot reach: with it, neither side ever sees the other's topics).
        assert env['FASTRTPS_DEFAULT_PROFILES_FILE'].endswith('fastdds_network.xml')
        hosts[side] = Host(env, ('ip', 'netns', 'exec', namespace))
    plan = _plan(case, tmp_path / 'bag')
    graph = Graph(plan, None, tmp_path / 'bag.logs',
                  hosts={name: hosts[SIDE[name]] for name in plan.nodes()})
    before = {side: _interfaces(ns) for side, (ns, _) in two_hosts.items()}
    fly_graph(graph, timeout_s=120)
    after = {side: _interfaces(ns) for side, (ns, _) in two_hosts.items()}

    # Nothing but loopback and the veth on either side, and no route beyond the pair.
    for side, (namespace, device) in two_hosts.items():
        assert set(after[side]) == {'lo', device}, after[side]
        routes = json.loads(_ip('-n', namespace, '-j', 'route', 'show', 'table', 'all').stdout)
        assert not [r for r in routes if r.get('dst') == 'default'], routes

    # Every message between the sides went over the veth, as UDP: the plant's side sent
    # each state once per reader there (one datagram each: the attitude controller on
    # /quad/state; the position controller and the fault injector on the state of each
    # position tick), and received at least every byte the other side published (the
    # recorder holds them all) plus the rotor commands and effectiveness again (plant_sim).
    bag = tmp_path / 'bag'
    validate_bag(bag)
    device = two_hosts['plant'][1]
    received, sent = (a - b for a, b in zip(after['plant'][device], before['plant'][device]))
    published = [t.name for t in recorded_in('masmc') if SIDE.get(t.publisher) == 'control']
    state_bytes = _payload_bytes(bag, ['/quad/state'])
    states = validate_bag(bag)['topics']['/quad/state']
    position_states = -(-states // 5)   # ticks 0, 5, 10, ... (config/flight.yaml: 500/100 Hz)
    readers = {name: sum(SIDE.get(node) == 'control' for node in topic_row(name).subscribers)
               for name in ('/quad/state', POSITION_TICK_STATE)}
    assert readers == {'/quad/state': 1, POSITION_TICK_STATE: 2}   # what the copies count
    assert sent >= state_bytes * (states + 2 * position_states) // states
    assert received >= _payload_bytes(bag, published) + _payload_bytes(
        bag, ['/quad/rotor_cmd', '/quad/rotor_effectiveness'])

    # The same flight: every topic, message for message, at the same stamps.
    one, one_custom = _streams(one_host_bag)
    two, two_custom = _streams(bag)
    assert sorted(one) == sorted(two) == sorted(t.name for t in recorded_in('masmc'))
    for topic in one:
        assert len(one[topic]) == len(two[topic]), topic
        assert one[topic] == two[topic], topic
    assert len(one['/quad/state']) == round(3.0 / 0.002)
    # The provenance too, but for where each recorder wrote its bag.
    assert set(one_custom) == set(two_custom)
    for key in set(one_custom) - {'quad_ftc/parameters/recorder'}:
        assert one_custom[key] == two_custom[key], (
            f'{key}: the checkout changed between the flights' if key.endswith('revision')
            else key)
    recorders = [yaml.safe_load(c['quad_ftc/parameters/recorder'])
                 for c in (one_custom, two_custom)]
    assert [r['parameters'].pop('out') for r in recorders] == [str(one_host_bag), str(bag)]
    assert recorders[0] == recorders[1]
    print(f'{discovery}: {sent} bytes over the veth from the plant side, {received} to it')
