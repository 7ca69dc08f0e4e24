"""A bag scores to the same outcome and fault events as the offline run of the flight.

Fault shapes that used to be mis-scored (a ramp, several rotors on one tick, two faults a
tick apart, a fault that ends) and a crash, flown through the real node graph.
"""

import json

from conftest import fly_composed_bags
import numpy as np
import pytest
from quad_ftc.analysis.bag_log import read_flight, score_bag
from quad_ftc.cli import main
from quad_ftc.core.model.vehicle import load_vehicle
from quad_ftc.core.score.metrics import scorecard
from quad_ftc.core.sim.runner import run_case
from quad_ftc.core.sim.scenario import load_case, load_controller, load_flight, uses_network
import yaml

pytestmark = pytest.mark.graph

SHAPES = {
    'name': 'shapes', 'duration_s': 6.0,
    'reference': {'kind': 'roll_profile', 'position_m': [0.0, 0.0, 1.0],
                  'roll_steps_deg': [[0.0, 0.0]]},
    'initial_state': {'position_m': [0.0, 0.0, 1.0]},
    'faults': [
        {'rotor': 3, 'loss': 0.3, 'onset_s': 0.5, 'ramp_s': 0.4, 'end_s': 4.0},  # ramp, ends
        {'rotor': 1, 'loss': 0.2, 'onset_s': 2.0},                               # together
        {'rotor': 2, 'loss': 0.2, 'onset_s': 2.0},                               # with this
        {'rotor': 4, 'loss': 0.1, 'onset_s': 2.002},                             # a tick on
    ]}
CRASH = {**SHAPES, 'name': 'crash', 'duration_s': 3.0,
         'faults': [{'rotor': 2, 'loss': 1.0, 'onset_s': 0.5}]}


def _offline(case_file, law):
    vehicle = load_vehicle()
    case = load_case(case_file)
    log, _ = run_case(case, load_controller(law), load_flight(), vehicle)
    return log, scorecard(log, vehicle, case.name, law, None, has_network=uses_network(law))


def _same(bag_card, offline_card):
    for key, value in offline_card.items():
        if key not in ('wall_time_s', 'bag'):
            assert bag_card[key] == value, key


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    out = tmp_path_factory.mktemp('shapes')
    flights = []
    for case in (SHAPES, CRASH):
        path = out / f'{case["name"]}.yaml'
        path.write_text(yaml.safe_dump(case))
        flights += [(f'{case["name"]}_{law}', path, law) for law in ('nasmc', 'masmc')]
    return fly_composed_bags(out, flights), out


@pytest.mark.parametrize('law', ['nasmc', 'masmc'])
def test_fault_shapes_score_alike_from_the_bag(bags, law):
    bag_dirs, out = bags
    offline_log, offline_card = _offline(out / 'shapes.yaml', law)
    _, _, bag_card = score_bag(bag_dirs[f'shapes_{law}'])
    _same(bag_card, offline_card)
    events = bag_card['faults']
    assert [(e['kind'], e['onset_s'], e['rotors']) for e in events] == [
        ('fault', 0.5, [3]), ('fault', 2.0, [1, 2]), ('fault', 2.002, [4]),
        ('fault_end', 4.0, [3])]
    assert events[0]['ramp_s'] == pytest.approx(0.4) and events[0]['losses'] == [
        pytest.approx(0.3, abs=1e-12)]
    assert events[1]['attitude_recovery_time_s'] is None   # one tick to the next event


@pytest.mark.parametrize('law', ['nasmc', 'masmc'])
def test_a_crash_ends_the_graph_flight_on_the_offline_tick(bags, law):
    bag_dirs, out = bags
    offline_log, offline_card = _offline(out / 'crash.yaml', law)
    assert offline_card['outcome'] == 'crashed'
    flight = read_flight(bag_dirs[f'crash_{law}'])
    assert flight.log.equals(offline_log)       # the same ticks, to the bit, the crash last
    _same(score_bag(bag_dirs[f'crash_{law}'])[2], offline_card)


def test_fly_of_a_crash_exits_zero_unless_asked(tmp_path, domain_id, capsys):
    case = tmp_path / 'crash.yaml'
    case.write_text(yaml.safe_dump({**CRASH, 'duration_s': 2.0}))
    bag = tmp_path / 'bag'
    # The domain from the environment (the fixture's), and the banner says which it is.
    assert main(['fly', '--case', str(case), '--controller', 'masmc', '--out', str(bag),
                 '--json', '--fail-on-loss']) == 1
    captured = capsys.readouterr()
    assert f'ROS_DOMAIN_ID {domain_id} from the environment) ...' in captured.err
    card = json.loads(captured.out)
    assert card['outcome'] == 'crashed' and card['sim_time_s'] < 2.0
    assert main(['score', str(bag), '--json']) == 0
    assert json.loads(capsys.readouterr().out)['outcome'] == 'crashed'
    log = (tmp_path / 'bag.logs' / 'plant_sim.log').read_text()
    assert 'flight ended at t = ' in log and 'crashed' in log
    assert np.isfinite(card['altitude_drop_m'])
