"""Campaigns in a world: world fields as axes, ``seeds: N`` replicates, their summary.

Short hover flights (2 s, a 30 % loss on rotor 2 at 0.8 s, a 3 deg roll step at 1.2 s) in
real worlds (px4_sitl's file, or the ideal one switched on section by section), flown by the
compiled kernel; the summary's statistics are checked against values worked out by hand.
"""

import json
from pathlib import Path

from conftest import campaign_refused_in_one_line
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from quad_ftc.campaign.report import write_campaign_report
from quad_ftc.campaign.results import replicate_summary
from quad_ftc.campaign.run import load_resolved, resolved, run_batch, run_campaign
from quad_ftc.campaign.spec import load_campaign
from quad_ftc.cli import main
from quad_ftc.core.config.paths import config_dir
from quad_ftc.core.score.metrics import OUTCOMES, scorecard
from quad_ftc.core.sim.runner import run_case
from quad_ftc.core.sim.world import world_from_text
import yaml

HOVER = {'name': 'hover', 'duration_s': 2.0,
         'reference': {'kind': 'roll_profile', 'position_m': [0.0, 0.0, 1.0],
                       'roll_steps_deg': [[0.0, 0.0], [1.2, 3.0]]},   # after the fault
         'initial_state': {'position_m': [0.0, 0.0, 1.0]},
         'faults': [{'rotor': 2, 'loss': 0.3, 'onset_s': 0.8}]}
PX4_SITL = config_dir() / 'worlds' / 'px4_sitl.yaml'


def _files(tmp_path, **campaign):
    case = tmp_path / 'hover.yaml'
    case.write_text(yaml.safe_dump(HOVER))
    spec = {'name': 'noisy', 'base': {'case': str(case)}, 'controllers': ['nasmc', 'masmc'],
            'seed': 11, 'world': 'px4_sitl', 'seeds': 3,
            'grid': {'world.noise_scale': {'values': [0.0, 1.0]}}}
    spec.update(campaign)
    spec = {k: v for k, v in spec.items() if v is not None}
    path = tmp_path / f'{spec["name"]}.yaml'
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path


def _table(directory):
    return pq.read_table(Path(directory) / 'results.parquet').drop_columns(['wall_time_s'])


@pytest.fixture(scope='module')
def noisy(tmp_path_factory):
    """Give the noisy campaign's file, its results directory and table (one worker)."""
    tmp = tmp_path_factory.mktemp('noisy')
    path = _files(tmp)
    run_campaign(load_campaign(path), tmp / 'out', workers=1)
    return path, tmp / 'out', _table(tmp / 'out')


def test_seeds_fly_every_row_n_times_with_the_rows_entropy(noisy):
    _, _, table = noisy
    rows = table.to_pylist()
    assert len(rows) == 2 * 3 * 2   # noise scales x seeds x controllers
    # Row order: grid point, replicate, controller; replicate r of grid point g is
    # entropy (seed, g, 0, r), shared by both controllers of that replicate.
    expected = [(g, r, law) for g in (0, 1) for r in range(3) for law in ('nasmc', 'masmc')]
    assert [(x['grid_index'], x['replicate'], x['controller']) for x in rows] == expected
    assert [x['entropy'] for x in rows] == [f'11,{g},0,{r}' for g, r, _ in expected]
    assert {x['world'] for x in rows} == {'px4_sitl'} and {x['sample_index'] for x in rows} == {0}
    assert len({x['scenario_hash'] for x in rows}) == 12   # every flight its own scenario
    for g in (0, 1):
        for law in ('nasmc', 'masmc'):
            flights = [x for x in rows if x['grid_index'] == g and x['controller'] == law]
            # Another entropy is another flight: the replicates' errors all differ.
            errors = [x['roll_rmse_pre_fault_deg'] for x in flights]
            altitude = [x['altitude_rmse_m'] for x in flights]
            assert len(set(errors)) == 3 or len(set(altitude)) == 3, (g, law)


def test_the_noise_scale_axis_changes_the_noise_the_controllers_read(noisy):
    _, _, table = noisy
    rows = table.to_pylist()
    quiet = [x for x in rows if x['noise_scale'] == 0.0]
    loud = [x for x in rows if x['noise_scale'] == 1.0]
    # Noise scale 0 leaves the lag, the delay and the gusts; this vehicle's drag acts at the
    # centre of mass, so gusts never torque it: before the fault the attitude is exact.
    assert {x['roll_rmse_pre_fault_deg'] for x in quiet} == {0.0}
    assert all(x['roll_rmse_pre_fault_deg'] > 1e-3 for x in loud)


def test_a_row_is_the_flight_of_its_world_and_entropy(noisy, tmp_path):
    path, _, table = noisy
    campaign = load_campaign(path)
    row = 9   # grid point 1 (noise 1), replicate 1, masmc
    built = campaign.build(row)
    assert built.scenario.entropy == (11, 1, 0, 1) and built.world.noise_scale == 1.0
    world = world_from_text(PX4_SITL.read_text(), PX4_SITL)   # noise scale 1: the file's
    log, _ = run_case(built.case, built.controller, built.flight, built.vehicle, world=world,
                      entropy=(11, 1, 0, 1))
    card = scorecard(log, built.vehicle, built.case.name, built.controller.law)
    expected = table.to_pylist()[row]
    for key, value in card.items():
        if key in expected and key not in ('controller', 'case', 'wall_time_s'):
            assert expected[key] == value, key


def test_a_rotor_time_constant_axis_reaches_the_flight(tmp_path):
    path = _files(tmp_path, name='lag', controllers=['masmc'], seeds=1,
                  grid={'world.rotors.time_constant_up_s': {'values': [0.0125, 0.05]}})
    campaign = load_campaign(path)
    rows = run_batch(campaign, [0, 1])
    assert [r['time_constant_up_s'] for r in rows] == [0.0125, 0.05]
    for row, tau_s in ((0, 0.0125), (1, 0.05)):
        built = campaign.build(row)
        assert built.world.rotors['time_constant_up_s'] == tau_s
        assert built.world.rotors['time_constant_down_s'] == 0.025   # px4_sitl's, untouched
        # The row is the flight of px4_sitl's file with that one value changed.
        text = PX4_SITL.read_text().replace('time_constant_up_s: 0.0125',
                                            f'time_constant_up_s: {tau_s}', 1)
        log, _ = run_case(built.case, built.controller, built.flight, built.vehicle,
                          world=world_from_text(text, PX4_SITL), entropy=(11, row, 0, 0))
        card = scorecard(log, built.vehicle, built.case.name, built.controller.law)
        assert card['roll_peak_error_post_fault_deg'] == rows[row][
            'roll_peak_error_post_fault_deg']
    assert rows[0]['roll_peak_error_post_fault_deg'] != rows[1]['roll_peak_error_post_fault_deg']


def test_a_section_the_base_world_leaves_off_is_switched_on_by_its_axis(tmp_path):
    # The ideal world has no odometry and no wind: an axis on either switches it on, every
    # other field at its default (no noise), so only what the axis says changes.
    path = _files(tmp_path, name='delays', world=None, seeds=1, controllers=['masmc'],
                  grid={'world.odometry.delay_s': {'values': [0.0, 0.01]},
                        'world.wind.dryden_sigma_m_s[*]': {'values': [0.0]}})
    campaign = load_campaign(path)
    worlds = [campaign.build(row).world for row in (0, 1)]
    assert [w.name for w in worlds] == ['ideal', 'ideal']
    assert [w.odometry['delay_s'] for w in worlds] == [0.0, 0.01]
    assert worlds[1].odometry['position_noise_density_m_rthz'] == 0.0
    assert worlds[1].wind['dryden_sigma_m_s'] == (0.0, 0.0, 0.0) and worlds[1].imu is None
    assert worlds[1].measurement_delay_ticks(500.0) == 5
    rows = run_batch(campaign, [0, 1])
    # No noise anywhere: the attitude before the fault is exact; the 10 ms delay shows after.
    assert rows[0]['roll_rmse_pre_fault_deg'] == rows[1]['roll_rmse_pre_fault_deg'] == 0.0
    assert rows[1]['roll_peak_error_post_fault_deg'] > rows[0]['roll_peak_error_post_fault_deg']


def test_the_same_campaign_twice_gives_the_same_table(noisy, tmp_path):
    path, _, table = noisy
    # Again, in two worker processes and batches of 5 rows (cut inside a grid point).
    run_campaign(load_campaign(path), tmp_path / 'again', workers=2, batch_rows=5)
    assert _table(tmp_path / 'again').equals(table)


def test_a_world_grid_axis_flies_each_world_and_ideal_rows_are_todays(tmp_path):
    grid = {'case.faults[0].loss': {'values': [0.0, 0.3]}}
    plain = _files(tmp_path, name='plain', world=None, seeds=None, grid=grid)
    both = _files(tmp_path, name='both', world=None, seeds=2,
                  grid={'world': {'values': ['ideal', str(PX4_SITL)]}, **grid})
    today = run_batch(load_campaign(plain), range(4))
    rows = run_batch(load_campaign(both), range(16))
    assert [r['world'] for r in rows] == ['ideal'] * 8 + ['px4_sitl'] * 8
    assert 'world' not in today[0] and 'replicate' not in today[0]
    skip = ('row', 'grid_index', 'wall_time_s', 'world', 'replicate', 'entropy')
    for r in rows[:8]:   # the ideal world ignores the entropy: every replicate is today's
        twin = today[r['row'] // 4 * 2 + r['row'] % 2]
        assert {k: v for k, v in r.items() if k not in skip} == \
            {k: v for k, v in twin.items() if k not in skip}
    assert rows[8]['scenario_hash'] != rows[10]['scenario_hash']   # px4_sitl: two flights
    # One schema for both: the world rows' measured-vs-true keys, null in the ideal rows
    # (a table made of ideal rows first must still take them).
    from quad_ftc.campaign.run import to_table
    table = to_table(load_campaign(both), rows)
    measured = table.column('measured_position_error_rms_m').to_pylist()
    assert measured[:8] == [None] * 8 and all(v > 0.0 for v in measured[8:])


def test_provenance_keeps_the_world_text_and_rebuilds_every_row(noisy):
    path, directory, _ = noisy
    record = yaml.safe_load((directory / 'campaign.yaml').read_text())
    assert record['worlds'] == [{'world_file': str(PX4_SITL), 'text': PX4_SITL.read_text()}]
    assert record['numpy_version'] == np.__version__
    campaign, again = load_campaign(path), load_resolved(directory)
    assert again.fingerprint() == campaign.fingerprint() and len(again) == len(campaign)
    for row in range(len(campaign)):
        assert again.scenario(row) == campaign.scenario(row)
    # A campaign without a world records none (its campaign.yaml is as it was).
    plain = load_campaign('severity')
    assert 'worlds' not in resolved(plain) and not plain.has_world_columns


def test_a_world_rows_files_and_seed_reproduce_it_with_sim(noisy, tmp_path, capsys):
    _, directory, table = noisy
    assert main(['campaign', 'case', str(directory), '--row', '9', '--out',
                 str(tmp_path / 'row9')]) == 0
    command = capsys.readouterr().out.strip().splitlines()[-1].split()
    assert command[:2] == ['quad-ftc', 'sim']
    assert command[command.index('--seed') + 1] == '11,1,0,1'
    world = yaml.safe_load(Path(command[command.index('--world') + 1]).read_text())
    assert world['name'] == 'px4_sitl' and world['noise_scale'] == 1.0
    assert main(command[1:] + ['--json']) == 0
    card = json.loads(capsys.readouterr().out)
    row = table.to_pylist()[9]
    for key, value in row.items():
        if key in card and key not in ('wall_time_s', 'controller', 'case'):
            assert card[key] == value, key


def test_a_world_row_flies_through_the_graph_as_its_row(noisy, capsys, domain_id, tmp_path):
    # Row 3: noise scale 0, replicate 1, MASMC: the graph flies the row's world with the
    # row's entropy, and its bag scores as the row.
    _, directory, table = noisy
    out = tmp_path / 'row3_bag'
    assert main(['campaign', 'fly', str(directory), '--row', '3', '--out', str(out),
                 '--domain-id', str(domain_id), '--json']) == 0
    err = capsys.readouterr().err
    assert "the bag's scorecard equals row 3" in err, err


def test_the_report_gives_every_row_over_its_replicates(noisy, tmp_path):
    path, _, table = noisy
    page, figures = write_campaign_report(load_campaign(path), table, tmp_path / 'report')
    assert figures == 5
    summary = pq.read_table(tmp_path / 'report' / 'summary.parquet')
    assert summary.num_rows == 4 and summary.column('flights').to_pylist() == [3] * 4
    text = page.read_text()
    assert 'id="replicates"' in text and 'World file' in text


def test_the_summary_is_the_median_and_p95_of_each_rows_replicates():
    # Two rows (grid point 0 with nasmc, grid point 1 with nasmc) of 5 and 2 replicates.
    table = pa.table({
        'row': [0, 1, 2, 3, 4, 5, 6], 'controller': ['nasmc'] * 7, 'law': ['nasmc'] * 7,
        'case': ['hover'] * 7, 'world': ['px4_sitl'] * 7,
        'grid_index': [0, 0, 0, 0, 0, 1, 1], 'sample_index': [0] * 7,
        'replicate': [0, 1, 2, 3, 4, 0, 1],
        'world.noise_scale': [0.5] * 5 + [2.0] * 2,
        'outcome': ['recovered', 'degraded', 'recovered', 'crashed', 'recovered',
                    'crashed', 'crashed'],
        'roll_rmse_post_fault_deg': pa.array([3.0, 1.0, 5.0, None, 2.0, None, None],
                                             pa.float64()),
        'altitude_drop_m': [0.5, 0.1, 0.4, 0.2, 0.3, 1.0, 3.0],
        'false_alarms': pa.array([0, 0, 1, 0, 0, 2, 4], pa.int64()),
        'wall_time_s': [9.0] * 7})
    rows = replicate_summary(table, ['world.noise_scale']).to_pylist()
    assert len(rows) == 2
    first, second = rows
    assert first['flights'] == 5 and first['first_row'] == 0 and second['first_row'] == 5
    assert first['world.noise_scale'] == 0.5 and second['world.noise_scale'] == 2.0
    assert {o: first[f'outcome_{o}'] for o in OUTCOMES if first[f'outcome_{o}']} == {
        'recovered': 3, 'degraded': 1, 'crashed': 1}
    assert second['outcome_crashed'] == 2 and second['outcome_recovered'] == 0
    # The lost flight has no RMSE: over 1, 2, 3, 5 the median is 2.5, the p95 at rank
    # 0.95 * 3 = 2.85 is 3 + 0.85 * (5 - 3) = 4.7.
    assert first['median_roll_rmse_post_fault_deg'] == 2.5
    assert first['p95_roll_rmse_post_fault_deg'] == pytest.approx(4.7, abs=1e-12)
    assert second['median_roll_rmse_post_fault_deg'] is None
    # 0.1, 0.2, 0.3, 0.4, 0.5: median 0.3, p95 at rank 3.8: 0.4 + 0.8 * 0.1 = 0.48;
    # 1, 3: median 2, p95 at rank 0.95: 1 + 0.95 * 2 = 2.9.
    assert first['median_altitude_drop_m'] == 0.3
    assert first['p95_altitude_drop_m'] == pytest.approx(0.48, abs=1e-12)
    assert second['median_altitude_drop_m'] == 2.0
    assert second['p95_altitude_drop_m'] == pytest.approx(2.9, abs=1e-12)
    assert first['median_false_alarms'] == 0.0 and first['p95_false_alarms'] == \
        pytest.approx(0.8, abs=1e-12)
    # Not metrics: the machine's time, the row's identity and its axis values.
    names = set(replicate_summary(table, ['world.noise_scale']).column_names)
    assert not {'median_wall_time_s', 'median_replicate', 'median_world.noise_scale',
                'median_row'} & names


# (what to change in the noisy campaign, the words the one-line message must contain)
WORLD_MALFORMED = [
    ({'grid': {'world.rotors.tau_s': {'values': [0.01]}}},
     ['world.rotors.tau_s', 'not a world field', 'time_constant_up_s']),
    ({'grid': {'world.noise': {'values': [1.0]}}},
     ['world.noise', 'not a world field', "did you mean 'world.noise_scale'"]),
    ({'grid': {'world.wind': {'values': [1.0]}}}, ['world.wind', 'name a field', 'steady_m_s']),
    ({'grid': {'world.name': {'values': ['x']}}}, ['world.name', 'not a world field']),
    ({'grid': {'world.noise_scale[0]': {'values': [1.0]}}},
     ['world.noise_scale[0]', 'not a list']),
    ({'grid': {'world.noise_scale': {'values': [-1.0]}}},
     ['row 0', 'world.noise_scale = -1', 'world: noise_scale', '>= 0']),
    ({'grid': {'world.odometry.delay_s': {'values': [0.003]}}},
     ['row 0', 'world.odometry.delay_s = 0.003', 'not a whole number of attitude ticks']),
    ({'world': None, 'grid': {'world.rotors.time_constant_up_s': {'values': [0.01]}}},
     ['row 0', 'world: rotors', "missing required key 'time_constant_down_s'"]),
    ({'world': 'mars'}, ['world', "unknown world 'mars'", 'px4_sitl']),
    ({'seeds': 0}, ['seeds', '>= 1']),
    ({'grid': {}, 'random': {'world': {'choice': ['ideal']}}}, ['random', 'world', 'grid axis']),
]


@pytest.mark.parametrize('change, words', WORLD_MALFORMED,
                         ids=[f'{i:02d}' for i in range(len(WORLD_MALFORMED))])
def test_bad_world_axes_are_one_line(tmp_path, capsys, change, words):
    campaign_refused_in_one_line(_files(tmp_path, **change), tmp_path, capsys, words)


def test_the_shipped_world_campaign_flies_both_cases_in_px4_sitl():
    campaign = load_campaign('px4_sitl_seeds')
    assert len(campaign) == 2 * 3 * 5 * 2 and campaign.seeds == 5
    assert [w.world_file for w in campaign.worlds] == [str(PX4_SITL)]
    last = campaign.build(len(campaign) - 1)
    assert last.case.name == 'case2' and last.world.noise_scale == 2.0
    assert last.scenario.entropy == (2019, 5, 0, 4)


def test_active_ftc_rows_fly_closed_loop_in_the_rows_world():
    from quad_ftc.campaign.spec import campaign_from_mapping
    campaign = campaign_from_mapping({
        'name': 'ftc', 'base': {'case': 'case5'}, 'controllers': ['active_ftc'],
        'world': 'px4_sitl', 'seeds': 2,
        'grid': {'case.duration_s': {'values': [2.0]},
                 'case.faults[0].onset_s': {'values': [1.0]}}}, '<ftc>')
    rows = run_batch(campaign, [0, 1])
    assert rows[0]['roll_rmse_pre_fault_deg'] != rows[1]['roll_rmse_pre_fault_deg']
    built = campaign.build(1)
    log, _ = run_case(built.case, built.controller, built.flight, built.vehicle,
                      compiled=False, world=built.world, entropy=(0, 0, 0, 1))
    card = scorecard(log, built.vehicle, built.case.name, built.controller.law,
                     has_network=built.controller.uses_network)
    for key in ('outcome', 'roll_rmse_pre_fault_deg', 'detection_delay_s', 'altitude_drop_m'):
        assert rows[1][key] == card[key], key
