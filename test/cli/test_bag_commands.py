"""Scoring recorded bags: score, compare, bag repair, and every kind of bad bag."""

import json
import os
from pathlib import Path
import shutil
import subprocess
import sys

from conftest import fly_short_case, short_case
import pytest
from quad_ftc.bag import BagWriter, TopicSpec
from quad_ftc.cli import main
from quad_ftc.core.model.vehicle import load_vehicle
from quad_ftc.core.score.metrics import scorecard
from quad_ftc.core.sim.runner import run_case
from quad_ftc.core.sim.scenario import (case_from_mapping, load_controller, load_flight,
                                        uses_network)

pytestmark = pytest.mark.graph   # flies its bags through the node graph

CASE = short_case('short', duration_s=3.0, fault_onset_s=1.0, roll_step_s=0.5)


@pytest.fixture(scope='module')
def flights(tmp_path_factory):
    """Two recorded flights of one short case (MASMC, NASMC), flown in one process."""
    return fly_short_case(tmp_path_factory.mktemp('flights'), CASE, ('masmc', 'nasmc'))


def _offline_card(law):
    vehicle = load_vehicle()
    log, _ = run_case(case_from_mapping(CASE, 'short.yaml'), load_controller(law),
                      load_flight(), vehicle)
    return scorecard(log, vehicle, 'short', law, None, has_network=uses_network(law))


def test_score_of_a_bag_is_the_flights_scorecard(flights, capsys):
    assert main(['score', str(flights['masmc']), '--json']) == 0
    card = json.loads(capsys.readouterr().out)
    offline = _offline_card('masmc')
    for key, value in offline.items():
        assert card[key] == value, key
    assert card['case'] == 'short' and card['controller'] == 'masmc'


def test_several_bags_give_one_table_and_compare_shows_differences(flights, capsys):
    assert main(['score', str(flights['nasmc']), str(flights['masmc'])]) == 0
    table = capsys.readouterr().out
    assert 'short nasmc' in table and 'short masmc' in table
    assert main(['compare', str(flights['nasmc']), str(flights['masmc']), '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    a, b = _offline_card('nasmc'), _offline_card('masmc')
    key = 'roll_rmse_post_fault_deg'
    assert out['b_minus_a'][key] == pytest.approx(b[key] - a[key], rel=1e-12)
    assert out['b_minus_a'][key] < 0.0   # MASMC does better
    assert main(['compare', str(flights['nasmc']), str(flights['masmc'])]) == 0
    assert 'B - A' in capsys.readouterr().out


def _one_line_error(capsys, argv, *words):
    assert main(argv) == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert len(err.splitlines()) == 1 and 'Traceback' not in captured.err, err
    for word in words:
        assert word in err, err
    return err


def _truncated_copy(bag, dst):
    """Copy ``bag`` as a recorder killed before close leaves it: no metadata.yaml, no summary.

    The last third of the MCAP file is cut off, so the final chunks are lost.
    """
    shutil.copytree(bag, dst)
    (dst / 'metadata.yaml').unlink()
    mcap = next(dst.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) * 2 // 3])
    return dst


def test_bad_bags_get_one_clear_line(flights, tmp_path, capsys):
    _one_line_error(capsys, ['score', str(tmp_path / 'nope')], 'bag not found')
    (tmp_path / 'empty').mkdir()
    _one_line_error(capsys, ['score', str(tmp_path / 'empty')], 'not a bag')
    cut = _truncated_copy(flights['masmc'], tmp_path / 'cut')
    _one_line_error(capsys, ['score', str(cut)], 'truncated', 'bag repair')
    # A flipped byte inside a chunk: the chunk CRC catches it.
    bad = tmp_path / 'bad'
    shutil.copytree(flights['masmc'], bad)
    mcap = next(bad.glob('*.mcap'))
    data = bytearray(mcap.read_bytes())
    data[len(data) // 3] ^= 0xFF
    mcap.write_bytes(bytes(data))
    _one_line_error(capsys, ['score', str(bad)], 'CRC')
    # A bag of other topics.
    other = tmp_path / 'other'
    with BagWriter(other, [TopicSpec('/chatter', 'std_msgs/msg/String')]):
        pass
    _one_line_error(capsys, ['score', str(other)], 'missing topic', '/quad/state')


def test_bag_repair_recovers_every_complete_chunk_and_the_bag_scores(
        flights, tmp_path, capsys):
    cut = _truncated_copy(flights['nasmc'], tmp_path / 'cut')
    assert main(['bag', 'repair', str(cut), '--out', str(tmp_path / 'fixed')]) == 0
    out = capsys.readouterr().out
    recovered = int(out.split('recovered ')[1].split()[0])
    assert 0 < recovered < 7000   # 1500 ticks x 4 topics + the rest, minus the lost chunk
    assert main(['score', str(tmp_path / 'fixed'), '--json']) == 0
    card = json.loads(capsys.readouterr().out)
    assert 0.0 < card['sim_time_s'] < 3.0
    assert Path(tmp_path / 'fixed' / 'metadata.yaml').is_file()


def test_rerun_reproduces_the_recorded_flight_and_swaps_the_controller(
        flights, tmp_path, domain_id, capfd):
    # capfd, not capsys: rclpy's EventsExecutor enables faulthandler on the real stderr.
    assert main(['score', str(flights['masmc']), '--json']) == 0
    original = json.loads(capfd.readouterr().out)
    # The recorded controller and gains: the same flight again, to the bit.
    assert main(['rerun', str(flights['masmc']), '--composed', '--json',
                 '--out', str(tmp_path / 'again')]) == 0
    again = json.loads(capfd.readouterr().out)
    for key, value in original.items():
        if key not in ('bag', 'wall_time_s'):
            assert again[key] == value, key
    # Counterfactual: the same fault and reference, flown by NASMC.
    assert main(['rerun', str(flights['masmc']), '--controller', 'nasmc', '--composed',
                 '--json', '--out', str(tmp_path / 'nasmc')]) == 0
    swapped = json.loads(capfd.readouterr().out)
    offline = _offline_card('nasmc')
    assert swapped['controller'] == 'nasmc'
    for key, value in offline.items():
        if key != 'wall_time_s':
            assert swapped[key] == value, key


@pytest.mark.parametrize('argv', [['score', '{masmc}', '{nasmc}'],
                                  ['compare', '{masmc}', '{nasmc}', '--json'], ['--help']])
def test_a_reader_that_leaves_early_gets_no_traceback(flights, argv):
    # `quad-ftc score A B | head -1`: the pipe's reader is gone before the command writes,
    # so its first write (the flush at exit, with output this short) fails with EPIPE.
    argv = [a.format(**{k: str(v) for k, v in flights.items()}) for a in argv]
    read, write = os.pipe()
    os.close(read)   # the reader left before anything was written
    try:
        done = subprocess.run([sys.executable, '-m', 'quad_ftc.cli'] + argv, stdout=write,
                              stderr=subprocess.PIPE, text=True, timeout=300)
    finally:
        os.close(write)
    assert 'Traceback' not in done.stderr and 'BrokenPipe' not in done.stderr, done.stderr
    assert done.returncode == 0, done.stderr


def test_rerun_replays_the_runtime_faults_and_names_what_it_does_not():
    from quad_ftc.analysis.provenance import describe_change, replayed_faults
    import yaml
    custom = {'quad_ftc/parameters/fault_injector': yaml.safe_dump(
        {'parameters': {'rotor_1_loss': 0.25, 'rotor_2_loss': 0.0, 'case': 'case1'}})}
    changes = [
        {'t_s': 1.5, 'stamp_ns': 1_500_000_000, 'node': '/fault_injector',
         'name': 'rotor_2_loss', 'old': 0.0, 'new': 0.3},
        {'t_s': 2.002, 'stamp_ns': 2_002_000_000, 'node': '/attitude_controller',
         'name': 'surface_slope_c', 'old': [5.0] * 3, 'new': [6.0] * 3},
        {'t_s': 3.0, 'stamp_ns': 3_000_000_000, 'node': '/fault_injector',
         'name': 'rotor_2_loss', 'old': 0.3, 'new': 0.0}]
    args, others = replayed_faults(custom, changes)
    # The start-up loss as -p, the runtime ones at their ticks; ROS reads a -p value as YAML,
    # so the list is quoted (a string), as the node's runtime_losses parameter is.
    assert args == ['-p', 'rotor_1_loss:=0.25',
                    '-p', 'runtime_losses:="[[1.5, 2, 0.3], [3.0, 2, 0.0]]"']
    assert others == [changes[1]]
    assert describe_change(others[0]) == \
        'at 2.002 s: /attitude_controller surface_slope_c [5.0, 5.0, 5.0] -> [6.0, 6.0, 6.0]'
    assert replayed_faults({}, []) == ([], [])
