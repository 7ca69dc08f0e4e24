"""World flights through the graph: noisy sensors, lagging rotors and gusts, one flight.

A world flight (config/worlds/px4_sitl.yaml) through the real executables, one process per
node, on a domain of its own, is the flight ``quad-ftc sim --world px4_sitl --seed 1`` flies,
every FlightLog array equal to the bit: the truth, what the controllers read, the IMU, the
air and the rotor speeds. Case 2 is cut to 6 s with its fault at 3 s (the full 30 s flight
was checked the same way by hand: docs/graph.md), so the module flies about 10 s of
simulated time in all.
"""

import subprocess
import sys

from conftest import restore_environment
import numpy as np
import pytest
from quad_ftc.analysis.bag_log import read_flight
from quad_ftc.bag import open_bag, validate_bag
from quad_ftc.core.config.paths import config_dir
from quad_ftc.core.model.vehicle import load_vehicle
from quad_ftc.core.sim.runner import run_case
from quad_ftc.core.sim.scenario import load_case, load_controller, load_flight
from quad_ftc.core.sim.world import load_world
from quad_ftc.graph.topics import recorded_in, topic, TRUTH_STATE, world_topics
from quad_ftc.launcher import claim_domain_id, default_flight_file, FlightPlan, fly
from quad_ftc.ros.composed import fly_composed
import yaml

pytestmark = pytest.mark.graph

CONFIG = config_dir()
QUAD_FTC = [sys.executable, '-m', 'quad_ftc.cli']


def _short_case2(directory, duration_s=6.0, **fault):
    """Case 2 in small: its roll steps and inertia, the fault at half the flight."""
    case = yaml.safe_load((CONFIG / 'cases' / 'case2.yaml').read_text())
    case['name'] = 'case2_short'
    case['duration_s'] = duration_s
    case['faults'] = [{**case['faults'][0], 'onset_s': duration_s / 2, **fault}]
    path = directory / f'case2_short_{duration_s:g}_s{"_motor" if fault else ""}.yaml'
    path.write_text(yaml.safe_dump(case))
    return path


def _offline(case_file, world, seed, law='masmc'):
    log, _ = run_case(load_case(case_file), load_controller(law), load_flight(),
                      load_vehicle(), world=None if world is None else load_world(world),
                      entropy=(seed,))
    return log


def _plan(case_file, out, world='px4_sitl', seed=1):
    return FlightPlan(case_file, CONFIG / 'masmc.yaml', default_flight_file(), out,
                      world=world, entropy=(seed,))


@pytest.fixture(scope='module')
def world_flight(tmp_path_factory):
    """(case file, bag) of case 2 (6 s) in px4_sitl, seed 1, one process per node."""
    directory = tmp_path_factory.mktemp('world')
    case_file = _short_case2(directory)
    domain, lock = claim_domain_id(20, 89)
    try:
        fly(_plan(case_file, directory / 'bag'), domain_id=domain, timeout_s=600)
    finally:
        lock.close()
    return case_file, directory / 'bag'


def test_a_world_flight_through_the_graph_is_the_sim_flight_to_the_bit(world_flight):
    case_file, bag = world_flight
    flight = read_flight(bag)
    offline = _offline(case_file, 'px4_sitl', 1)
    assert flight.log.equals(offline)   # every array, the world's columns included
    log = flight.log
    # A world indeed: what the controllers read is not the truth, the gyro is not the true
    # rate, the air moves, the rotors lag their commands.
    assert np.all(np.any(log.measured_state != log.state, axis=1))
    assert not np.array_equal(log.imu[:, 0:3], log.state[:, 9:12])
    assert np.all(np.linalg.norm(log.wind_m_s, axis=1) > 0.0)
    b = load_vehicle().thrust_coefficient_n_s2
    assert not np.allclose(log.rotor_speed_rad_s, np.sqrt(log.rotor_force_cmd_n / b),
                           rtol=1e-6, atol=0.0)
    # Lossless, and only a world flight's topics beside the usual ones.
    summary = validate_bag(bag)
    assert set(summary['topics']) == {t.name for t in recorded_in('masmc', world=True)}
    for row in world_topics():
        assert summary['topics'][row.name] == len(offline), row.name
    assert summary['topics']['/quad/state'] == len(offline)


def test_no_controller_reads_the_truth(world_flight):
    # The table gives the truth to the recorder alone, and so the flight had it.
    assert topic(TRUTH_STATE).subscribers == ('recorder',)
    logs = world_flight[1].parent / 'bag.logs'
    plant = (logs / 'plant_sim.log').read_text()
    assert 'world px4_sitl (entropy [1])' in plant
    for name in ('attitude_controller', 'position_controller', 'fault_injector'):
        assert TRUTH_STATE not in (logs / f'{name}.log').read_text()


def test_a_world_flights_bag_records_its_world_and_seed(world_flight):
    with open_bag(world_flight[1]) as bag:
        custom = dict(bag.custom_data)
    assert custom['quad_ftc/world_yaml'] == load_world('px4_sitl').text
    assert custom['quad_ftc/world_entropy'] == '[1]'
    assert custom['quad_ftc/numpy_version'] == np.__version__
    plant = yaml.safe_load(custom['quad_ftc/parameters/plant_sim'])['parameters']
    assert plant['world'] == 'px4_sitl' and plant['world_entropy'] == [1]
    recorder = yaml.safe_load(custom['quad_ftc/parameters/recorder'])['parameters']
    assert recorder['world_topics'] is True


def test_rerun_flies_the_same_world_flight_again(world_flight, tmp_path, domain_id):
    _, bag = world_flight
    again = tmp_path / 'again'
    done = subprocess.run([*QUAD_FTC, 'rerun', str(bag), '--composed', '--out', str(again),
                           '--domain-id', str(domain_id), '--json'],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert read_flight(again).log.equals(read_flight(bag).log)


def test_another_seed_is_another_flight(world_flight, tmp_path, domain_id):
    # Through the command line a user types: `quad-ftc fly --world px4_sitl --seed 2`.
    case_file = _short_case2(tmp_path, duration_s=2.0)
    result = subprocess.run(
        QUAD_FTC + ['fly', '--case', str(case_file), '--controller', 'masmc', '--world',
                    'px4_sitl', '--seed', '2', '--composed', '--out', str(tmp_path / 'bag'),
                    '--domain-id', str(domain_id), '--json'],
        capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-2000:]
    # The nodes' lines are in the log the command names, not among its own lines.
    logs = tmp_path / 'bag.logs' / 'composed.log'
    assert f'node logs: {logs}' in result.stderr and 'attitude law: masmc' in logs.read_text()
    assert 'attitude law' not in result.stderr
    log = read_flight(tmp_path / 'bag').log
    assert log.equals(_offline(case_file, 'px4_sitl', 2))
    seed_1 = _offline(case_file, 'px4_sitl', 1)
    # Other noise from the first tick on (the turn-on bias, the first pose sample).
    assert np.all(log.imu[0] != seed_1.imu[0])
    assert not np.array_equal(log.measured_state, seed_1.measured_state)
    assert not np.array_equal(log.state, seed_1.state)


def test_a_motor_fault_flies_apart_from_the_propeller_faults_over_the_graph(
        tmp_path, domain_id):
    # A stopped motor (mode: motor) in the ideal world: the world path all the same (the
    # rotor speeds), its effectiveness in /quad/rotor_effectiveness's effort.
    case_file = _short_case2(tmp_path, duration_s=2.0, loss=1.0, mode='motor')
    saved = dict(__import__('os').environ)
    try:
        fly_composed(_plan(case_file, tmp_path / 'bag', world=None, seed=1),
                     domain_id=domain_id, timeout_s=600, discovery_range='OFF')
    finally:
        restore_environment(saved)
    flight = read_flight(tmp_path / 'bag')
    offline = _offline(case_file, None, 1)
    assert offline.rotor_speed_rad_s is not None   # the world path, in the ideal world
    assert flight.log.equals(offline)
    assert flight.log.effectiveness[-1, 1] == 0.0   # the motor's loss, in the scored log
    with open_bag(tmp_path / 'bag') as bag:
        efforts = {tuple(msg.effort) for _, _, msg in
                   bag.decoded(topics=['/quad/rotor_effectiveness'])}
    assert (1.0, 0.0, 1.0, 1.0) in efforts and (1.0, 1.0, 1.0, 1.0) in efforts
