"""``quad-ftc sim --world NAME|FILE --seed N``: the world flight, and bad worlds and seeds."""

import json

import pytest
from quad_ftc.cli import main
from quad_ftc.core.model.vehicle import load_vehicle
from quad_ftc.core.score.metrics import scorecard
from quad_ftc.core.sim.runner import run_case
from quad_ftc.core.sim.scenario import load_case, load_controller, load_flight
from quad_ftc.core.sim.world import load_world
import yaml


def _sim(capsys, *args):
    code = main(['sim', '--case', 'case1', '--json', *args])
    out, err = capsys.readouterr()
    return code, out, err


def test_sim_in_a_world_is_run_case_in_it(capsys):
    code, out, _ = _sim(capsys, '--world', 'px4_sitl', '--seed', '4')
    assert code == 0
    card = json.loads(out)
    vehicle, controller = load_vehicle(), load_controller('masmc')
    log, _ = run_case(load_case('case1'), controller, load_flight(), vehicle,
                      world=load_world('px4_sitl'), entropy=(4,))
    expected = scorecard(log, vehicle, 'case1', 'masmc', None, has_network=True)
    card.pop('wall_time_s')
    expected.pop('wall_time_s')
    assert card.pop('compile_s') >= 0.0   # sim's own key: numba's time, apart from the flight's
    assert card == json.loads(json.dumps(expected))
    assert card['measured_position_error_rms_m'] > 0.0


def test_a_world_file_of_your_own_and_the_default_seed(capsys, tmp_path):
    world = tmp_path / 'lag.yaml'
    world.write_text(yaml.safe_dump({'name': 'lag', 'rotors': {
        'dynamics': 'first_order_speed', 'time_constant_up_s': 0.02,
        'time_constant_down_s': 0.04}}))
    code, out, _ = _sim(capsys, '--world', str(world))
    assert code == 0
    lag = json.loads(out)
    code, out, _ = _sim(capsys)
    ideal = json.loads(out)
    assert 'measured_position_error_rms_m' in lag and 'measured_position_error_rms_m' not in ideal
    assert lag['roll_rmse_post_fault_deg'] != ideal['roll_rmse_post_fault_deg']


@pytest.mark.parametrize('args, words', [
    (['--world', 'mars'], "unknown world 'mars' (known: harsh, ideal, px4_sitl"),
    (['--world', 'px4_sitl', '--seed', '-3'], 'seed: must be >= 0, got -3'),
    (['--world', 'px4_sitl', '--seed', 'abc'], 'expected a whole number >= 0'),
])
def test_a_bad_world_or_seed_is_one_line(capsys, args, words):
    assert main(['sim', '--case', 'case1', *args]) == 2
    err = capsys.readouterr().err
    assert words in err
    assert err.strip().splitlines()[-1].startswith(('quad-ftc: error:', 'quad-ftc sim: error:'))


def test_a_world_whose_delay_is_not_whole_ticks_is_refused(capsys, tmp_path):
    world = tmp_path / 'odd.yaml'
    world.write_text(yaml.safe_dump({'name': 'odd', 'odometry': {'delay_s': 0.003}}))
    assert main(['sim', '--case', 'case1', '--world', str(world)]) == 2
    err = capsys.readouterr().err
    assert 'odometry.delay_s: 0.003 s is not a whole number of attitude ticks' in err
    assert err.count('\n') == 1
