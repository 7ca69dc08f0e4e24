"""A finished campaign's results: load them, pick a row, write its files, summarise outcomes.

What ``quad-ftc campaign case``, ``fly`` and ``run`` do with a results directory, as
functions of the library (the command line parses and prints). Errors are CampaignError
(or ConfigError for a bad campaign.yaml), one line each.
"""

from collections import Counter
from pathlib import Path

from quad_ftc.campaign.run import CampaignError, load_resolved
from quad_ftc.core.score.metrics import OUTCOMES
import yaml

# Scorecard keys a flown row may differ in from its row without being a different flight:
# the wall time measures the machine.
MACHINE_KEYS = ('wall_time_s',)
# Suffixes of the metric columns (units), named when a metric is not found.
METRIC_SUFFIXES = ('_deg', '_m', '_s')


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

    Returns {'case', 'controller', 'flight', 'vehicle': path}: ``quad-ftc sim`` on them
    reproduces the row.
    """
    scenario = campaign.scenario(row)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files = {'case': (out / 'case.yaml', scenario.case),
             'controller': (out / 'controller.yaml',
                            {'/**': {'ros__parameters': scenario.controller_parameters}}),
             'flight': (out / 'flight.yaml', {'/**': {'ros__parameters': scenario.flight}}),
             'vehicle': (out / 'vehicle.yaml', scenario.vehicle)}
    for path, mapping in files.values():
        path.write_text(f'# Row {row} of campaign {campaign.name} ({scenario.hash})\n'
                        + yaml.safe_dump(mapping, sort_keys=False))
    return {name: path for name, (path, _) in files.items()}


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
