"""Campaigns: validated files, the same table wherever the rows run, resumable, reproducible.

Real processes throughout: local worker processes, a Dask scheduler and workers started
with the ``dask`` command line on 127.0.0.1, a runner killed with SIGKILL, a worker killed
mid-campaign, graph flights of campaign rows.
"""

import io
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time

from conftest import campaign_refused_in_one_line
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from quad_ftc.analysis.progress import Progress
from quad_ftc.campaign.results import (axis_paths, load_results, outcome_summary,
                                       results_schema_markdown, row_at, row_differences,
                                       worst_row, write_row_files)
from quad_ftc.campaign.run import (batches, BATCHES_PER_WORKER, calibrated_estimate_s,
                                   CampaignError, done_rows, ESTIMATED_DRONE_S_PER_WORKER_S,
                                   estimated_wall_s, load_resolved, local_workers,
                                   LocalWorkers, resolved, run_campaign, WORKER_START_S)
from quad_ftc.campaign.spec import campaign_from_mapping, load_campaign
from quad_ftc.cli import main
from quad_ftc.core.config.parse import ConfigError
from quad_ftc.core.sim.scenario import load_controller
import yaml

VENV_BIN = Path(sys.executable).parent
HOVER = {'name': 'hover', 'duration_s': 5.0,
         'reference': {'kind': 'roll_profile', 'position_m': [0.0, 0.0, 1.0],
                       'roll_steps_deg': [[0.0, 0.0], [0.3, 3.0]]},
         'initial_state': {'position_m': [0.0, 0.0, 1.0]},
         'faults': [{'rotor': 2, 'loss': 0.3, 'onset_s': 0.8}]}


def _files(tmp_path, duration_s=5.0, **campaign):
    case = tmp_path / 'hover.yaml'
    case.write_text(yaml.safe_dump({**HOVER, 'duration_s': duration_s}))
    spec = {'name': 'small', 'base': {'case': str(case)}, 'controllers': ['nasmc', 'masmc'],
            'seed': 7,
            'grid': {'case.faults[0].rotor': {'values': [2, 3]},
                     'case.faults[0].loss': {'linspace': [0.0, 0.9, 4]}},
            'samples': 2, 'random': {'case.inertia_scale': {'uniform': [0.9, 1.1]}}}
    spec.update(campaign)
    path = tmp_path / f'{spec["name"]}.yaml'
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path


def _table(directory):
    """Read the results without wall_time_s (the one column that measures the machine)."""
    table = pq.read_table(Path(directory) / 'results.parquet')
    return table.drop_columns(['wall_time_s'])


@pytest.fixture(scope='module')
def small(tmp_path_factory):
    """Give the small campaign's file and its table computed in this process (one worker)."""
    tmp = tmp_path_factory.mktemp('small')
    path = _files(tmp)
    stream, estimates = io.StringIO(), []
    start = time.monotonic()
    with Progress(32, 'small', stream=stream, enabled=True, unit='flights') as bar:
        run_campaign(load_campaign(path), tmp / 'reference', workers=1, progress=bar,
                     log=lambda text: stream.write(text + '\n'),
                     estimate=lambda s, per_row: estimates.append((s, per_row)))
    SMALL_RUN.update(wall_s=time.monotonic() - start, estimates=estimates,
                     output=stream.getvalue())
    return path, _table(tmp / 'reference')


SMALL_RUN = {}   # how the small campaign's run went: its wall time, estimate and output


def test_the_small_campaign_has_its_rows_in_order(small):
    path, table = small
    campaign = load_campaign(path)
    assert len(campaign) == 2 * 4 * 2 * 2 == table.num_rows
    rows = table.to_pylist()
    assert [r['row'] for r in rows] == list(range(32))
    assert [r['controller'] for r in rows[:4]] == ['nasmc', 'masmc', 'nasmc', 'masmc']
    # Two samples per grid point, drawn per (seed, grid point, sample): distinct, in bounds,
    # shared by both controllers of a sample.
    scales = [r['inertia_scale'] for r in rows]
    assert scales[0] == scales[1] != scales[2] == scales[3]
    assert all(0.9 <= s <= 1.1 for s in scales)
    assert rows[0]['loss'] == 0.0 and rows[0]['outcome'] == 'no_fault'
    assert rows[-1]['loss'] == 0.9 and rows[-1]['rotor'] == 3
    assert len({r['scenario_hash'] for r in rows}) == 32
    # MASMC recovers a 30 % loss on rotor 2 where NASMC does not (case 1's finding).
    thirty = [r for r in rows if r['loss'] == 0.3]
    assert {r['outcome'] for r in thirty if r['controller'] == 'masmc'} == {'recovered'}
    assert {r['outcome'] for r in thirty if r['controller'] == 'nasmc'} == {'degraded'}


def _documented_columns():
    """Every column name the schema table of docs/reference.md lists (patterns expanded)."""
    import itertools
    import re
    names = set()
    for line in results_schema_markdown().splitlines()[2:]:
        for name in line.split('`')[1].split(', '):
            name = name.replace('{axis}', '{roll,pitch,yaw}')
            parts = re.split(r'\{([^}]*)\}', name)
            options = [[p] if i % 2 == 0 else p.split(',') for i, p in enumerate(parts)]
            names |= {''.join(c) for c in itertools.product(*options)}
    return names


def test_the_results_have_short_documented_columns_pandas_reads(small):
    path, _ = small
    directory = path.parent / 'reference'
    table = pq.read_table(directory / 'results.parquet')
    axes = {'rotor': 'case.faults[0].rotor', 'loss': 'case.faults[0].loss',
            'inertia_scale': 'case.inertia_scale'}
    assert axis_paths(table) == axes == axis_paths(directory / 'results.parquet')
    assert table.schema.field('loss').metadata == {b'path': b'case.faults[0].loss'}
    undocumented = set(table.column_names) - _documented_columns() - set(axes)
    assert undocumented == set()
    assert len(table.column('scenario_hash')[0].as_py()) == 64   # all of the SHA-256
    import pandas as pd
    frame = pd.read_parquet(directory / 'results.parquet')
    assert frame['loss'].tolist() == table.column('loss').to_pylist()
    counts = frame.groupby('controller')['outcome'].count().to_dict()
    assert counts == {'masmc': 16, 'nasmc': 16}


def test_two_local_workers_give_the_same_table(small, tmp_path):
    path, reference = small
    run_campaign(load_campaign(path), tmp_path / 'two', workers=2, batch_rows=3)
    assert _table(tmp_path / 'two').equals(reference)


def test_workers_started_before_run_campaign_after_campaign(small, tmp_path):
    # LocalWorkers outlive a run (what bench_campaign's warm figure measures): the same
    # processes fly two runs, and each gives the table one process gives.
    path, reference = small
    with LocalWorkers(2) as pool:
        for name in ('first', 'second'):
            run_campaign(load_campaign(path), tmp_path / name, pool=pool, batch_rows=3)
            assert _table(tmp_path / name).equals(reference)
        processes = list(pool.context.processes)
        assert len(processes) == 2 and all(p.is_alive() for p in processes)
    assert not any(p.is_alive() for p in processes)   # closed with the context


def test_each_worker_gets_several_batches_shrinking_toward_the_end(small):
    campaign = load_campaign(small[0])   # 32 rows, far fewer drone-s than one batch's
    for workers in (1, 2, 8):
        work = batches(campaign, list(range(len(campaign))), workers=workers)
        sizes = [len(rows) for rows in work]
        assert sum(work, []) == list(range(len(campaign)))   # every row once, in order
        assert len(work) >= min(len(campaign), BATCHES_PER_WORKER * workers)
        assert sizes == sorted(sizes, reverse=True) and sizes[-1] <= max(1, sizes[0] // 2)
    assert [len(rows) for rows in batches(campaign, list(range(32)), size=5)] == \
        [5] * 6 + [2]   # a size asked for is kept


class _Cluster(tuple):
    """(address, worker processes), and ``scheduler``: its process (a test that kills it)."""

    scheduler = None


@pytest.fixture
def dask_cluster(tmp_path):
    """Start a Dask scheduler and two workers, processes on 127.0.0.1 (the dask CLI)."""
    scheduler_file = tmp_path / 'scheduler.json'
    env = {**os.environ, 'PYTHONUNBUFFERED': '1'}
    processes = []
    logs = []

    def start(args, name):
        log = open(tmp_path / f'{name}.log', 'w')
        logs.append(log)
        processes.append(subprocess.Popen([str(VENV_BIN / 'dask'), *args], stdout=log,
                                          stderr=subprocess.STDOUT, env=env,
                                          start_new_session=True))
        return processes[-1]

    try:
        scheduler = start(['scheduler', '--host', '127.0.0.1', '--port', '0', '--no-dashboard',
                           '--scheduler-file', str(scheduler_file)], 'scheduler')
        _wait_for(lambda: scheduler_file.is_file() and scheduler_file.read_text().strip(),
                  60.0, 'the Dask scheduler to write its file')
        address = json.loads(scheduler_file.read_text())['address']
        assert address.startswith('tcp://127.0.0.1:'), address
        workers = [start(['worker', address, '--nthreads', '1', '--no-nanny',
                          '--no-dashboard', '--host', '127.0.0.1', '--name', f'w{i}'],
                         f'worker{i}') for i in range(2)]
        from distributed import Client
        with Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=60)
        cluster = _Cluster((address, workers))
        cluster.scheduler = scheduler
        yield cluster
    finally:
        for process in processes:
            if process.poll() is None:
                process.terminate()
        for process in processes:
            try:
                process.wait(10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        for log in logs:
            log.close()


# 4 rotors x 10 losses: a campaign long enough to be interrupted mid-run.
FORTY_ROWS = {'case.faults[0].rotor': {'values': [1, 2, 3, 4]},
              'case.faults[0].loss': {'linspace': [0.0, 0.9, 10]}}


def _running(errors, *args, **kwargs):
    """Start ``run_campaign(*args, **kwargs)`` in a thread; its exception goes to ``errors``."""
    runner = threading.Thread(target=lambda: _catch(errors, run_campaign, *args, **kwargs))
    runner.start()
    return runner


def _wait_for(condition, timeout_s, what):
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f'timed out after {timeout_s:g} s waiting for {what}'
        time.sleep(0.05)


@pytest.mark.graph
def test_a_dask_cluster_gives_the_same_table(small, tmp_path, dask_cluster, capsys):
    path, reference = small
    address, _ = dask_cluster
    assert main(['campaign', 'run', str(path), '--out', str(tmp_path / 'dask'),
                 '--scheduler', address, '--batch-flights', '4']) == 0
    assert _table(tmp_path / 'dask').equals(reference)
    assert 'on the Dask cluster at tcp://127.0.0.1:' in capsys.readouterr().err


@pytest.mark.graph
def test_killing_a_dask_worker_loses_and_duplicates_nothing(tmp_path, dask_cluster):
    address, workers = dask_cluster
    path = _files(tmp_path, duration_s=6.0, name='long', grid=FORTY_ROWS)
    campaign = load_campaign(path)
    out = tmp_path / 'killed'
    errors = []
    runner = _running(errors, campaign, out, scheduler=address, batch_rows=2)
    _wait_for(lambda: errors or len(list((out / 'parts').glob('rows-*.parquet'))) >= 3,
              120.0, 'three batches from the cluster')
    assert not errors, errors
    os.kill(workers[0].pid, signal.SIGKILL)
    runner.join(300)
    assert not runner.is_alive() and not errors, errors
    assert workers[0].wait(10) == -signal.SIGKILL
    table = _table(out)
    assert table.column('row').to_pylist() == list(range(len(campaign)))
    run_campaign(campaign, tmp_path / 'whole', workers=1)
    assert table.equals(_table(tmp_path / 'whole'))


@pytest.mark.graph
def test_a_dead_scheduler_ends_the_run_in_one_line_and_the_same_command_finishes(
        tmp_path, dask_cluster, capsys):
    address, _ = dask_cluster
    path = _files(tmp_path, duration_s=6.0, name='orphaned', grid=FORTY_ROWS)
    out = tmp_path / 'orphaned_out'
    codes = []
    runner = threading.Thread(target=lambda: codes.append(main(
        ['campaign', 'run', str(path), '--out', str(out), '--scheduler', address,
         '--batch-flights', '2'])))
    runner.start()
    _wait_for(lambda: codes or len(list((out / 'parts').glob('rows-*.parquet'))) >= 3,
              120.0, 'three batches from the cluster')
    dask_cluster.scheduler.kill()
    runner.join(120)
    assert not runner.is_alive() and codes == [2], codes
    err = capsys.readouterr().err.strip().splitlines()[-1]
    written = len(done_rows(out))
    assert err.startswith(f'quad-ftc: error: the Dask cluster at {address} failed: '), err
    assert err.endswith(f'{written} of {len(load_campaign(path))} flights are written in '
                        f'{out}/: run the same command again to finish'), err
    assert 0 < written < len(load_campaign(path))
    # The same command, on local workers now, finishes it: the one-worker table.
    assert main(['campaign', 'run', str(path), '--out', str(out), '--workers', '2']) == 0
    run_campaign(load_campaign(path), tmp_path / 'whole', workers=1)
    assert _table(out).equals(_table(tmp_path / 'whole'))


def _catch(errors, function, *args, **kwargs):
    try:
        function(*args, **kwargs)
    except Exception as exc:   # noqa: B902 - reported by the test thread
        errors.append(exc)


@pytest.mark.graph
def test_a_dead_local_worker_ends_the_run_in_one_line_and_a_rerun_finishes(tmp_path):
    # A local worker killed mid-run (the OOM killer, a user's kill -9): the run ends in one
    # line (no BrokenProcessPool traceback), what was written stays, the rerun finishes.
    path = _files(tmp_path, duration_s=30.0, name='killed_worker', grid=FORTY_ROWS)
    campaign = load_campaign(path)
    out = tmp_path / 'out'
    errors = []
    with LocalWorkers(2) as pool:
        runner = _running(errors, campaign, out, pool=pool, batch_rows=2)
        _wait_for(lambda: errors or len(list((out / 'parts').glob('rows-*.parquet'))) >= 2,
                  120.0, 'two batches from the workers')
        victim = pool.context.processes[0]
        os.kill(victim.pid, signal.SIGKILL)   # ours, by handle
        runner.join(120)
        assert not runner.is_alive()
    assert victim.exitcode == -signal.SIGKILL
    written = len(done_rows(out))
    assert len(errors) == 1 and isinstance(errors[0], CampaignError), errors
    message = str(errors[0])
    assert '\n' not in message and message.startswith('a local worker process died'), message
    assert message.endswith(f'{written} of {len(campaign)} flights are written in {out}/: '
                            'run the same command again to finish'), message
    assert 0 < written < len(campaign)
    run_campaign(campaign, out, workers=2)
    run_campaign(campaign, tmp_path / 'whole', workers=1)
    assert _table(out).equals(_table(tmp_path / 'whole'))


@pytest.mark.graph
def test_sigkill_of_the_runner_then_a_rerun_loses_and_duplicates_nothing(tmp_path):
    path = _files(tmp_path, duration_s=10.0, name='resume', samples=1, random={},
                  grid={'case.faults[0].rotor': {'values': [1, 2, 3, 4]},
                        'case.faults[0].loss': {'linspace': [0.0, 0.95, 20]},
                        'case.faults[0].onset_s': {'values': [1.0, 3.0, 5.0]}})
    out = tmp_path / 'out'
    command = [str(VENV_BIN / 'quad-ftc'), 'campaign', 'run', str(path), '--out', str(out),
               '--workers', '1', '--batch-flights', '2']
    first = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                             start_new_session=True)
    try:
        _wait_for(lambda: len(list((out / 'parts').glob('rows-*.parquet'))) >= 2, 120.0,
                  'the first batches of the runner')
        os.kill(first.pid, signal.SIGKILL)
        first.wait(10)
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    parts = list((out / 'parts').glob('rows-*.parquet'))
    written = sum(pq.read_metadata(p).num_rows for p in parts)
    assert 0 < written < 480 and not (out / 'results.parquet').exists()
    again = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr[-2000:]
    assert f'{480 - written} flights in ' in again.stderr   # only the missing rows
    table = _table(out)
    assert table.column('row').to_pylist() == list(range(480))
    reference = tmp_path / 'reference'
    run_campaign(load_campaign(path), reference, workers=1)
    assert table.equals(_table(reference))
    assert not list((out / 'parts').glob('*'))   # merged


def test_a_results_directory_loads_and_says_what_it_lacks(small, tmp_path):
    path, table = small
    campaign = load_campaign(path)
    with pytest.raises(CampaignError, match='no campaign.yaml'):
        load_results(tmp_path)
    (tmp_path / 'campaign.yaml').write_text(yaml.safe_dump(resolved(campaign), sort_keys=False))
    with pytest.raises(CampaignError, match=r'no results.parquet yet \(finish the campaign'):
        load_results(tmp_path)
    pq.write_table(table, tmp_path / 'results.parquet')
    loaded, results = load_results(tmp_path)
    assert loaded.fingerprint() == campaign.fingerprint()
    assert results.equals(table)


def test_the_worst_row_has_the_largest_value_and_comes_first_among_equals(small):
    _, table = small
    rows = table.to_pylist()
    # A float metric (unset where control was lost), and an int column full of ties.
    for column in ('roll_rmse_post_fault_deg', 'sample_index'):
        largest = max(r[column] for r in rows if r[column] is not None)
        row, found = worst_row(table, column)
        assert found == rows[row] and found[column] == largest
        assert row == min(r['row'] for r in rows if r[column] == largest)
    with pytest.raises(CampaignError, match=r'^nope: not a column of the results \(metrics: .*'
                                            'roll_rmse_post_fault_deg'):
        worst_row(table, 'nope')
    empty = pa.table({'row': [0, 1], 'x_deg': pa.array([None, None], pa.float64())})
    with pytest.raises(CampaignError, match='^x_deg: no row has a value$'):
        worst_row(empty, 'x_deg')


def test_a_row_by_index_is_that_row_and_the_range_is_named(small):
    _, table = small
    assert row_at(table, 21) == (21, table.to_pylist()[21])
    for outside in (-1, table.num_rows):
        with pytest.raises(CampaignError, match=rf'^{outside}: the campaign has rows '
                                                rf'0\.\.{table.num_rows - 1}$'):
            row_at(table, outside)


def test_a_rows_files_hold_its_scenario(small, tmp_path):
    path, table = small
    campaign = load_campaign(path)
    scenario = campaign.scenario(21)
    files = write_row_files(campaign, 21, tmp_path / 'row21')
    assert sorted(files) == ['case', 'controller', 'flight', 'vehicle']
    for file in files.values():
        assert file.read_text().startswith(f'# Row 21 of campaign small ({scenario.hash})\n')
    assert yaml.safe_load(files['case'].read_text()) == scenario.case
    assert yaml.safe_load(files['vehicle'].read_text()) == scenario.vehicle
    assert load_controller(str(files['controller'])).law == table.to_pylist()[21]['law']


def test_a_flown_rows_differences_leave_out_the_machine_and_the_rows_own_columns():
    row = {'row': 3, 'case.faults[0].loss': 0.3, 'outcome': 'recovered',
           'roll_rmse_post_fault_deg': 0.5, 'wall_time_s': 1.0}
    card = {'outcome': 'recovered', 'roll_rmse_post_fault_deg': 0.5, 'wall_time_s': 9.0}
    assert row_differences(row, card) == []
    assert row_differences(row, {**card, 'outcome': 'degraded',
                                 'roll_rmse_post_fault_deg': 0.6}) == [
        'outcome', 'roll_rmse_post_fault_deg']


def test_the_outcome_summary_counts_every_row_per_controller(small):
    _, table = small
    lines = outcome_summary(table).splitlines()
    header = lines[0].split()
    assert header[0] == 'controller' and len(lines) == 3   # nasmc, masmc
    rows = table.to_pylist()
    for line in lines[1:]:
        controller, *counts = line.split()
        assert counts == [str(sum(1 for r in rows if r['controller'] == controller
                                  and r['outcome'] == outcome)) for outcome in header[1:]]
    assert sum(int(n) for line in lines[1:] for n in line.split()[1:]) == len(rows)


def test_the_row_options_name_themselves_in_their_one_line_errors(small, tmp_path, capsys):
    path, table = small
    (tmp_path / 'campaign.yaml').write_text(yaml.safe_dump(resolved(load_campaign(path)),
                                                           sort_keys=False))
    pq.write_table(table, tmp_path / 'results.parquet')
    out = str(tmp_path / 'files')
    for option, message in ((['--row', '99'], '--row 99: the campaign has rows 0..31'),
                            (['--worst', 'nope'], '--worst nope: not a column of the results '
                                                  '(metrics: ')):
        assert main(['campaign', 'case', str(tmp_path), *option, '--out', out]) == 2
        err = capsys.readouterr().err
        assert err.startswith(f'quad-ftc: error: {message}') and err.count('\n') == 1, err


def test_the_run_estimate_is_measured_on_a_first_flight_and_holds_within_2x(small, tmp_path):
    path, table = small
    (estimate_s, per_row), = SMALL_RUN['estimates']
    assert set(per_row) == {'nasmc', 'masmc'} and all(0 < s < 1 for s in per_row.values())
    assert 0.5 < SMALL_RUN['wall_s'] / estimate_s < 2.0, (SMALL_RUN['wall_s'], estimate_s)
    # The bar's last line ends before the run's own line; the rows it measured are results.
    bar, line = SMALL_RUN['output'].rsplit('\r', 1)[1].split('\n')[:2]
    assert bar.startswith('small [##############################] 100%')
    assert line.startswith('32 flights in ') and line.endswith(' s on 1 local worker')
    # A finished directory: nothing flies, and the run says so.
    log = []
    again = run_campaign(load_campaign(path), path.parent / 'reference', workers=1,
                         log=log.append, estimate=lambda *_: log.append('estimated'))
    assert log == [f'nothing to do: all 32 rows done in {path.parent / "reference"}/']
    assert again.drop_columns(['wall_time_s']).equals(table)

    def cost(load):
        return calibrated_estimate_s(load_campaign(path), list(range(8, 32)),
                                     {'nasmc': 0.5, 'masmc': 0.25}, 2, jit_s=2.0, load=load)
    # An idle machine: the two workers share the rows; a busy one: they take turns.
    assert cost(0.0) == pytest.approx(2.0 + WORKER_START_S + 9.0 / min(2, os.cpu_count()))
    assert cost(float(os.cpu_count())) == pytest.approx(2.0 + WORKER_START_S + 9.0)


def test_the_run_estimate_is_simulated_time_over_the_workers_speed(small):
    path, _ = small
    campaign = load_campaign(path)
    assert local_workers(3) == 3 and local_workers(None) == (os.cpu_count() or 1)
    assert estimated_wall_s(campaign, 2) == pytest.approx(
        campaign.simulated_seconds() / (2 * ESTIMATED_DRONE_S_PER_WORKER_S), rel=1e-15)


def test_a_row_reproduces_with_sim(small, tmp_path, capsys):
    path, table = small
    directory = tmp_path / 'camp'
    run_campaign(load_campaign(path), directory, workers=1)
    row = table.to_pylist()[21]
    assert main(['campaign', 'case', str(directory), '--row', '21', '--out',
                 str(tmp_path / 'row21')]) == 0
    command = capsys.readouterr().out.strip().splitlines()[-1].split()
    assert command[:2] == ['quad-ftc', 'sim']
    assert main(command[1:] + ['--json']) == 0
    card = json.loads(capsys.readouterr().out)
    for key, value in row.items():
        if key in card and key not in ('wall_time_s', 'controller', 'case'):
            assert card[key] == value, key
    assert card['outcome'] == row['outcome']


@pytest.mark.graph
def test_campaign_fly_gives_a_bag_that_scores_to_its_row(small, tmp_path, domain_id, capsys):
    path, table = small
    directory = tmp_path / 'camp'
    run_campaign(load_campaign(path), directory, workers=1)
    assert main(['campaign', 'fly', str(directory), '--worst', 'roll_rmse_post_fault_deg',
                 '--domain-id', str(domain_id), '--json']) == 0
    err = capsys.readouterr().err
    assert "the bag's scorecard equals row" in err
    worst = max((r for r in table.to_pylist() if r['roll_rmse_post_fault_deg'] is not None),
                key=lambda r: r['roll_rmse_post_fault_deg'])
    assert (directory / 'rows' / f'row_{worst["row"]}_bag' / 'metadata.yaml').is_file()


def test_the_campaign_report_renders_every_figure_in_chromium(small, tmp_path):
    from conftest import CHROMIUM, CHROMIUM_FLAGS
    path, _ = small
    directory = tmp_path / 'camp'
    run_campaign(load_campaign(path), directory, workers=1)
    assert main(['campaign', 'report', str(directory)]) == 0
    page = directory / 'report' / 'report.html'
    figures = list((directory / 'report').glob('*.png'))
    assert len(figures) == 5
    result = subprocess.run(
        [CHROMIUM, *CHROMIUM_FLAGS, f'--user-data-dir={tmp_path / "profile"}',
         '--virtual-time-budget=10000', '--dump-dom', page.as_uri()],
        capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    assert 'data-figures-loaded="5/5"' in result.stdout
    assert 'campaign small' in result.stdout and 'recovered' in result.stdout
    # Named axes (rotor picks the column, no y axis: curves), and the envelope table.
    dom = result.stdout
    assert ('x: loss γ of the faulty rotor (<code>loss</code> = <code>case.faults[0].loss'
            '</code>), y: none: one swept axis, so its metrics are curves over x, columns: '
            'faulty rotor') in dom
    assert 'id="envelope"' in dom and 'largest_loss_recovered' in dom
    envelope = (directory / 'report' / 'small_envelope.csv').read_text().splitlines()
    assert envelope[0] == ('controller,rotor,flights,largest_loss_survived,'
                           'largest_loss_recovered')
    assert envelope[1:] == ENVELOPE_OF_SMALL, envelope
    tex = (directory / 'report' / 'small_envelope.tex').read_text()
    assert tex.startswith('\\begin{tabular}{lrrrr}') and 'largest $\\gamma$ survived' in tex


# The small campaign's envelope: law, rotor, flights, largest loss kept and settled (both
# keep control to 0.6 and crash at 0.9; MASMC settles at 0.3, NASMC only without a fault).
ENVELOPE_OF_SMALL = ['nasmc,2,8,0.6,0.0', 'nasmc,3,8,0.6,0.0', 'masmc,2,8,0.6,0.3',
                     'masmc,3,8,0.6,0.3']


def test_the_directory_remembers_its_campaign(small, tmp_path, capsys):
    path, _ = small
    directory = tmp_path / 'camp'
    run_campaign(load_campaign(path), directory, workers=1)
    assert load_resolved(directory).fingerprint() == load_campaign(path).fingerprint()
    (tmp_path / 'other').mkdir()
    other = _files(tmp_path / 'other', name='other')
    assert main(['campaign', 'run', str(other), '--out', str(directory)]) == 2
    assert 'holds another campaign' in capsys.readouterr().err


# (what to change in the small campaign, the words the one-line message must contain)
MALFORMED = [
    ({'grd': {}}, ['grd', 'unknown key', "did you mean 'grid'"]),
    ({'base': {}}, ['base', "missing required key 'case'"]),
    ({'base': {'case': 'case9'}}, ['base', "unknown case 'case9'"]),
    ({'controllers': ['pid']}, ['controllers', "unknown controller 'pid'",
                                'masmc, masmc_robust, nasmc, nasmc_robust']),
    ({'controllers': []}, ['controllers', 'non-empty list']),
    ({'controllers': ['masmc', 'masmc']}, ['controllers', 'listed twice']),
    ({'grid': {'plant.mass': {'values': [1.0]}}}, ['plant.mass', 'starts with one of']),
    ({'grid': {'case.faults[x].loss': {'values': [0.1]}}}, ['case.faults[x].loss',
                                                            'cannot read the path']),
    ({'grid': {'case.faults[0].loss': {'range': [0, 1]}}}, ['case.faults[0].loss',
                                                            'values, linspace']),
    ({'grid': {'case.faults[0].loss': {'linspace': [0.0, 1.0, 0]}}},
     ['linspace[2]', 'must be >= 1']),
    ({'grid': {'case.faults[0].loss': {'values': []}}}, ['values', 'non-empty list']),
    ({'random': {'case.inertia_scale': {'uniform': [1.2, 0.8]}}}, ['uniform', 'above high']),
    ({'random': {'case.inertia_scale': {'normal': {'mean': 1.0, 'std': -0.1}}}},
     ['normal.std', 'must be >= 0']),
    ({'grid': {'case.faults[0].loss': {'values': [0.5, 1.5]}}},
     ['row', 'case.faults[0].loss = 1.5', 'faults[0].loss', '<= 1']),
    ({'grid': {'case.faults[3].loss': {'values': [0.5]}}}, ['case.faults[3].loss',
                                                            'past the end']),
    ({'seed': -1}, ['seed', '>= 0']),
    ({'samples': 0}, ['samples', '>= 1']),
    ({'grid': {'controller.rbf_widths[*]': {'values': [0.0]}}}, ['rbf_widths[0]',
                                                                 '>= 0.001']),
]


@pytest.mark.parametrize('change, words', MALFORMED,
                         ids=[f'{i:02d}' for i in range(len(MALFORMED))])
def test_malformed_campaign_files_are_one_line(tmp_path, capsys, change, words):
    campaign_refused_in_one_line(_files(tmp_path, **change), tmp_path, capsys, words)


def test_the_shipped_campaigns_load():
    for name in ('severity', 'mismatch', 'rbf'):
        campaign = load_campaign(name)
        assert len(campaign) > 100
    assert len(load_campaign('severity')) == 4 * 21 * 3 * 2


def test_a_campaign_mapping_refuses_too_many_rows():
    with pytest.raises(ConfigError, match='at most'):
        campaign_from_mapping({'name': 'huge', 'base': {'case': 'case1'},
                               'grid': {'case.faults[0].loss': {'linspace': [0, 1, 100000]},
                                        'case.faults[0].onset_s': {
                                            'linspace': [1, 20, 100]}}}, '<huge>')


def test_rows_of_the_papers_cases_are_their_offline_scorecards(tmp_path):
    from conftest import offline_flight
    path = tmp_path / 'papers.yaml'
    path.write_text(yaml.safe_dump({'name': 'papers', 'base': {'case': 'case1'},
                                    'controllers': ['nasmc', 'masmc'],
                                    'grid': {'case': {'values': ['case1', 'case2', 'case3',
                                                                 'case4']}}}))
    run_campaign(load_campaign(path), tmp_path / 'out', workers=1)
    rows = pq.read_table(tmp_path / 'out' / 'results.parquet').to_pylist()
    assert [(r['case'], r['controller']) for r in rows] == [
        (c, law) for c in ('case1', 'case2', 'case3', 'case4') for law in ('nasmc', 'masmc')]
    for row in rows:
        card = offline_flight(row['case'], row['controller'])[1]
        for key, value in card.items():
            if key in row and key != 'wall_time_s':
                assert row[key] == value, (row['case'], row['controller'], key)
        assert json.loads(row['events_json']) == card['faults']


# The campaigns docs/campaigns.md ships, with the number of flights it gives for each.
SHIPPED = {'severity': 504, 'mismatch': 336, 'rbf': 120, 'rotor_loss': 88, 'px4_sitl_seeds': 60,
           'realistic': 600, 'harsh': 90}


def test_every_shipped_campaign_loads_with_the_flights_the_docs_give():
    root = Path(__file__).resolve().parents[2]
    files = sorted(p.stem for p in (root / 'config' / 'campaigns').glob('*.yaml'))
    assert files == sorted(SHIPPED)
    page = ' '.join((root / 'docs' / 'campaigns.md').read_text().split())
    for name, flights in SHIPPED.items():
        # "`severity.yaml` (every rotor × ...: 504 flights)": the count within its own entry.
        entry = page[page.index(f'`{name}.yaml`'):].split('.yaml`')[1]
        assert f'{flights} flights' in entry, name
        campaign = load_campaign(str(root / 'config' / 'campaigns' / f'{name}.yaml'))
        assert len(campaign) == flights, name


def test_a_part_left_half_written_by_a_killed_runner_is_removed_at_the_merge(tmp_path):
    # A runner SIGKILLed inside pq.write_table leaves parts/.rows-*.PID.tmp (never renamed
    # into place, so never read as rows); the run that completes the campaign removes it,
    # but not one whose writer still runs.
    path = _files(tmp_path, duration_s=1.0, samples=1, random={})
    out = tmp_path / 'out'
    (out / 'parts').mkdir(parents=True)
    dead = subprocess.run([sys.executable, '-c', 'import os; print(os.getpid())'],
                          capture_output=True, text=True, check=True).stdout.strip()
    stale = out / 'parts' / f'.rows-000000-000001.parquet.{dead}.tmp'
    live = out / 'parts' / f'.rows-000002-000003.parquet.{os.getpid()}.tmp'
    stale.write_bytes(b'PAR1 cut short')
    live.write_bytes(b'PAR1 being written')
    table = run_campaign(load_campaign(path), out, workers=1)
    assert table.num_rows == 16
    assert not stale.exists() and live.exists()
