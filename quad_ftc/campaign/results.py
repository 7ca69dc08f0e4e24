"""A finished campaign's results: load them, pick a row, write its files, summarise outcomes.

What ``quad-ftc campaign case``, ``fly`` and ``run`` do with a results directory, as
functions of the library (the command line parses and prints). Errors are CampaignError
(or ConfigError for a bad campaign.yaml), one line each.
"""

from collections import Counter
from pathlib import Path

import numpy as np
from quad_ftc.campaign.run import AXIS_PATHS_KEY, CampaignError, load_resolved
from quad_ftc.core.score.metrics import OUTCOMES
import yaml

# Scorecard keys a flown row may differ in from its row without being a different flight:
# the wall time measures the machine.
MACHINE_KEYS = ('wall_time_s',)
# Suffixes of the metric columns (units), named when a metric is not found.
METRIC_SUFFIXES = ('_deg', '_m', '_s')
# The columns that say which flight a row is (not metrics of it).
ROW_COLUMNS = ('row', 'scenario_hash', 'controller', 'law', 'case', 'world', 'grid_index',
               'sample_index', 'replicate', 'entropy')
# Numeric columns that are no metric of the flight: the machine's wall time, the count of
# the case's fault events (the same in every replicate).
NOT_METRICS = ('wall_time_s', 'fault_events')
# The replicates' percentile the summary gives besides the median.
SUMMARY_PERCENTILE = 95


# results.parquet's columns that say which flight a row is, and the ones after the metrics:
# (name, type, meaning). The schema page (docs/reference.md) is made from these.
IDENTITY_COLUMNS = (
    ('row', 'int64', 'the row: 0 .. rows - 1, in the order grid points x samples x seeds x '
                     'controllers (``quad-ftc campaign case DIR --row N``)'),
    ('scenario_hash', 'string', "SHA-256 (64 hex digits) of the row's four resolved files "
                                '(case, controller, flight, vehicle; in a world other than '
                                'ideal, its world and entropy too): the same hash, the same '
                                'flight'),
    ('controller', 'string', "the campaign's label of the law: its name (``masmc``) or its "
                             "parameter file's stem"),
    ('law', 'string', 'the attitude law the parameter file names (nasmc, masmc, nasmc_robust, '
                      'masmc_robust, active_ftc)'),
    ('case', 'string', "the case's name"),
    ('grid_index', 'int64', "which grid point: 0 .. product of the grid axes' lengths - 1"),
    ('sample_index', 'int64', 'which draw of the random axes at that grid point: 0 .. '
                              'samples - 1'),
)
WORLD_COLUMNS = (
    ('world', 'string', "the row's world (a campaign that names a world or seeds only)"),
    ('replicate', 'int64', 'which of the seeds: 0 .. seeds - 1'),
    ('entropy', 'string', "the noise's entropy ``SEED,GRID,SAMPLE,REPLICATE``, as "
                          '``quad-ftc sim --seed`` takes it'),
)
TRAILING_COLUMNS = (
    ('outcome_time_s', 'float64 or null', 'when the outcome happened [s] (for recovered, when '
                                          'the error entered the band for good; null for '
                                          'degraded and no_fault)'),
    ('outcome_reason', 'string', 'what the scorecard saw to decide the outcome'),
    ('finite', 'bool', 'every logged value is finite (false: the flight diverged)'),
    ('fault_events', 'int64', "how many fault events the case's schedule has"),
    ('events_json', 'string', "the scorecard's per-event list (onset, rotor, loss, recovery "
                              '...) as JSON text'),
)


def results_schema_markdown():
    """Render the table of results.parquet's columns (docs/reference.md; a test checks it)."""
    from quad_ftc.core.score.metrics import DEFINITIONS
    lines = ['| column | type | meaning |', '|---|---|---|']

    def add(name, kind, meaning):
        meaning = ' '.join(meaning.split()).replace('|', '\\|')
        lines.append(f'| `{name}` | {kind} | {meaning} |')
    for column in IDENTITY_COLUMNS + WORLD_COLUMNS:
        add(*column)
    add('AXIS', 'per axis', "one column per axis but ``case`` and ``world``: the path's last "
        'key (``case.faults[0].loss`` is ``loss``, ``world.noise_scale`` is '
        '``noise_scale``), longer only where two axes or another column would share it '
        "(``faults_0_loss``, ``faults_1_loss``); its path is in the column's metadata "
        "(``path``) and the table's (``quad_ftc_axis_paths``: results.axis_paths)")
    for name, meaning in DEFINITIONS:
        if name == 'faults[]':
            continue
        kind = 'string' if name == 'outcome' else 'float64 or null'
        add(name, kind, meaning)
    for column in TRAILING_COLUMNS:
        add(*column)
    return '\n'.join(lines).replace('``', '`')


def axis_paths(table):
    """Return {column: axis path} of a results table (a pyarrow Table or Schema, or a path).

    ``axis_paths('campaigns/severity/results.parquet')`` gives ``{'loss':
    'case.faults[0].loss', ...}``: the paths the short column names stand for.
    """
    import json

    import pyarrow.parquet as pq
    if isinstance(table, (str, Path)):
        table = pq.read_schema(table)
    schema = getattr(table, 'schema', table)
    return json.loads((schema.metadata or {}).get(AXIS_PATHS_KEY.encode(), b'{}'))


def load_results(directory):
    """Return (the Campaign recorded in ``directory``, its results table)."""
    import pyarrow.parquet as pq
    campaign = load_resolved(directory)
    results = Path(directory) / 'results.parquet'
    if not results.is_file():
        raise CampaignError(f'{directory}: no results.parquet yet (finish the campaign: '
                            'quad-ftc campaign run)')
    return campaign, pq.read_table(results)


def worst_row(table, metric):
    """Return (index, row dict) of the row with the largest ``metric`` (ties: the first row).

    Rows without a value (a metric a lost flight does not have) are left out.
    """
    if metric not in table.column_names:
        metrics = [n for n in table.column_names if n.endswith(METRIC_SUFFIXES)]
        raise CampaignError(f'{metric}: not a column of the results (metrics: '
                            f'{", ".join(metrics)})')
    scored = [r for r in table.to_pylist() if isinstance(r[metric], (int, float))]
    if not scored:
        raise CampaignError(f'{metric}: no row has a value')
    worst = max(scored, key=lambda r: (r[metric], -r['row']))
    return worst['row'], worst


def row_at(table, row):
    """Return (``row``, its row dict)."""
    if not 0 <= row < table.num_rows:
        raise CampaignError(f'{row}: the campaign has rows 0..{table.num_rows - 1}')
    return row, table.slice(row, 1).to_pylist()[0]


def write_row_files(campaign, row, out):
    """Write row ``row``'s case, controller, flight and vehicle files into ``out``.

    Returns {'case', 'controller', 'flight', 'vehicle': path}, and 'world' for a campaign in
    a world (the row's world file: the base world with the row's values): ``quad-ftc sim``
    on them (``sim_command``) reproduces the row.
    """
    scenario = campaign.scenario(row)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files = {'case': (out / 'case.yaml', scenario.case),
             'controller': (out / 'controller.yaml',
                            {'/**': {'ros__parameters': scenario.controller_parameters}}),
             'flight': (out / 'flight.yaml', {'/**': {'ros__parameters': scenario.flight}}),
             'vehicle': (out / 'vehicle.yaml', scenario.vehicle)}
    if scenario.world is not None:
        files['world'] = (out / 'world.yaml', scenario.world)
    for path, mapping in files.values():
        path.write_text(f'# Row {row} of campaign {campaign.name} ({scenario.hash})\n'
                        + yaml.safe_dump(mapping, sort_keys=False))
    return {name: path for name, (path, _) in files.items()}


def sim_command(campaign, row, files):
    """Return the ``quad-ftc sim`` command line that flies row ``row`` from its ``files``."""
    command = (f'quad-ftc sim --case {files["case"]} --controller {files["controller"]} '
               f'--flight {files["flight"]} --vehicle {files["vehicle"]}')
    if 'world' in files:   # the row's noise: its entropy, not the case's seed
        command += f' --world {files["world"]} --seed {campaign.scenario(row).entropy_text}'
    return command


def row_differences(expected, card):
    """Return the keys of row ``expected`` whose value the scorecard ``card`` does not equal.

    Keys the card lacks (the row's own columns: axes, hashes) and MACHINE_KEYS are skipped.
    """
    return [k for k, v in expected.items() if k in card and k not in MACHINE_KEYS
            and card[k] != v]


def outcome_summary(table):
    """Outcome counts per controller, as a small text table."""
    counts = Counter(zip(table.column('controller').to_pylist(),
                         table.column('outcome').to_pylist()))
    controllers = list(dict.fromkeys(table.column('controller').to_pylist()))
    seen = [o for o in OUTCOMES if any(counts[(c, o)] for c in controllers)]
    width = max(len(c) for c in controllers + ['controller'])
    lines = ['controller'.ljust(width) + ''.join(o.rjust(15) for o in seen)]
    for c in controllers:
        lines.append(c.ljust(width) + ''.join(str(counts[(c, o)]).rjust(15) for o in seen))
    return '\n'.join(lines)


def _metric_columns(table, axis_columns):
    """Return the numeric columns of a results table that are metrics of the flight."""
    import pyarrow as pa
    skip = set(ROW_COLUMNS) | set(NOT_METRICS) | set(axis_columns)
    return [f.name for f in table.schema if f.name not in skip
            and (pa.types.is_floating(f.type) or pa.types.is_integer(f.type))]


def replicate_summary(table, axis_columns=()):
    """One row per campaign row over its replicates (``seeds: N``): a pyarrow Table.

    Rows are (grid point, sample, controller) in the table's order. Each gives the row's
    identity (controller, law, case, world, grid_index, sample_index, the axis columns
    ``axis_columns``), ``flights`` (its replicates), ``first_row`` (replicate 0's row),
    ``outcome_<name>``: how many replicates ended so, for every outcome, and for every
    metric (every numeric column but the row's identity and NOT_METRICS)
    ``median_<metric>`` and ``p95_<metric>`` over the replicates that have a value (a lost
    flight has no post-fault RMSE: the outcome counts say how many); None where none has.
    The p95 is NumPy's default percentile (linear between order statistics, Hyndman and
    Fan's type 7): with 5 replicates it is the 4th largest plus 0.8 of the way to the largest.
    """
    import pyarrow as pa
    metrics = _metric_columns(table, axis_columns)
    rows = table.to_pylist()
    groups = {}
    for row in rows:
        key = (row['grid_index'], row['sample_index'], row['controller'])
        groups.setdefault(key, []).append(row)
    named = ('controller', 'law', 'case', 'world', 'grid_index', 'sample_index')
    identity = [c for c in (*named, *axis_columns) if c in table.column_names]
    fields = [table.schema.field(c) for c in identity]
    fields += [pa.field('flights', pa.int64()), pa.field('first_row', pa.int64())]
    fields += [pa.field(f'outcome_{o}', pa.int64()) for o in OUTCOMES]
    for metric in metrics:
        fields += [pa.field(f'median_{metric}', pa.float64()),
                   pa.field(f'p95_{metric}', pa.float64())]
    out = []
    for members in groups.values():
        summary = {c: members[0][c] for c in identity}
        summary['flights'] = len(members)
        summary['first_row'] = min(r['row'] for r in members)
        counts = Counter(r['outcome'] for r in members)
        summary.update({f'outcome_{o}': counts[o] for o in OUTCOMES})
        for metric in metrics:
            values = [float(r[metric]) for r in members if r[metric] is not None]
            summary[f'median_{metric}'] = float(np.median(values)) if values else None
            summary[f'p95_{metric}'] = (float(np.percentile(values, SUMMARY_PERCENTILE))
                                        if values else None)
        out.append(summary)
    schema = pa.schema(fields)
    return pa.Table.from_pydict({f.name: [r[f.name] for r in out] for f in fields},
                                schema=schema)
