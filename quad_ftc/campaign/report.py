"""``quad-ftc campaign report``: the envelope of a campaign as figures and one HTML page.

From results.parquet alone. The swept axes are mapped onto the figures by their meaning:
the loss axis (a path ending in ``loss``) runs along x, the onset axis (``onset_s``) along
y, the rotor axis (``rotor``) or another discrete axis picks the column, each controller a
row; without those, the first two numeric grid axes are x and y. Where several rows fall
in one cell (random samples, axes not drawn), the cell shows the mean of the metric and
the most frequent outcome.

Figures:
- outcome: the outcome of every cell (recovered, degraded, lost, crashed, ...);
- attitude_rmse: post-fault RMS attitude error (the larger of roll and pitch: a rotor on
  the pitch arm shows on pitch) [deg];
- recovery: time back into the 0.1 deg band [s] (blank: never);
- survival: the fraction of flights that kept control, over the x axis;
- difference: the second controller's attitude RMSE minus the first's [deg] (blue: the
  second is better).

With ``seeds: N`` (or a world), every row over its replicates: ``summary.parquet``
(results.replicate_summary: the median and p95 of every metric and the outcome counts), and
on the page a table of the outcome counts and the headline metrics' median and p95.
"""

import base64
from collections import Counter
import html
from pathlib import Path

import numpy as np
from quad_ftc.analysis.report import FIGURE_LOAD_CHECK, load_pyplot, PAGE_STYLE
from quad_ftc.campaign.results import replicate_summary
from quad_ftc.core.score.metrics import LOSS_OUTCOMES, OUTCOMES

OUTCOME_COLOURS = {'no_fault': '#bbbbbb', 'recovered': '#009E73', 'degraded': '#F0E442',
                   'lost_altitude': '#E69F00', 'lost_attitude': '#D55E00',
                   'crashed': '#882255', 'diverged': '#000000'}
CAPTIONS = {
    'outcome': 'Outcome of every flight (most frequent where a cell holds several).',
    'attitude_rmse': 'Post-fault RMS attitude error, the larger of roll and pitch [deg], log '
                     'scale; blank: control was lost (see the outcome map).',
    'recovery': 'Time from the first fault back into the 0.1 deg band, for good [s]; blank: '
                'never.',
    'survival': 'Fraction of flights that kept control (outcome not lost_altitude, '
                'lost_attitude, crashed or diverged).',
    'difference': 'Second controller minus first: post-fault RMS attitude error [deg]; '
                  'negative (blue): the second is better.',
}
DPI = 100
# The metrics the page's replicate table shows (summary.parquet has every one).
HEADLINE_METRICS = ('roll_rmse_post_fault_deg', 'pitch_rmse_post_fault_deg', 'recovery_time_s',
                    'altitude_drop_m')
MAX_PAGE_SUMMARY_ROWS = 300   # a page stays readable; summary.parquet has every row


def _numeric(values):
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def layout(campaign, rows):
    """(x axis path, y axis path or None, facet axis path or None) for the figures."""
    grid = [campaign.columns[a.path] for a in campaign.grid]
    distinct = {p: sorted({r[p] for r in rows}, key=str) for p in grid}
    numeric = [p for p in grid if _numeric(distinct[p]) and len(distinct[p]) > 1]

    def pick(suffix, pool):
        return next((p for p in pool if p.endswith(suffix)), None)

    x = pick('loss', numeric) or (numeric[0] if numeric else None)
    rest = [p for p in numeric if p != x]
    y = pick('onset_s', rest) or next((p for p in rest if not p.endswith('rotor')), None)
    facet = pick('rotor', grid) or next((p for p in grid if p not in (x, y)
                                         and len(distinct[p]) > 1), None)
    if x is None and campaign.random:
        x = campaign.columns[campaign.random[0].path]
    return x, y, facet


def _attitude_rmse(row):
    if row['outcome'] in LOSS_OUTCOMES:   # a falling vehicle's error is no tracking error
        return None
    values = [row.get('roll_rmse_post_fault_deg'), row.get('pitch_rmse_post_fault_deg')]
    values = [v for v in values if v is not None]
    return max(values) if values else None


def _cells(rows, x, y):
    """{(x, y): [rows]} (y None: one row of cells)."""
    cells = {}
    for row in rows:
        cells.setdefault((row[x], row[y] if y else None), []).append(row)
    return cells


def _mean(values):
    values = [v for v in values if v is not None]
    return float(np.mean(values)) if values else np.nan


def _grid_image(cells, xs, ys, value):
    image = np.full((len(ys), len(xs)), np.nan)
    for (cx, cy), members in cells.items():
        image[ys.index(cy), xs.index(cx)] = value(members)
    return image


def _panels(plt, rows, x, y, facet, controllers):
    facets = sorted({r[facet] for r in rows}, key=str) if facet else [None]
    fig, axes = plt.subplots(len(controllers), len(facets), squeeze=False, sharex=True,
                             sharey=True, figsize=(2.6 * len(facets) + 1.6,
                                                   2.2 * len(controllers) + 1.0),
                             layout='constrained')
    for i, controller in enumerate(controllers):
        for j, value in enumerate(facets):
            members = [r for r in rows if r['controller'] == controller
                       and (facet is None or r[facet] == value)]
            title = controller + (f', {facet.split(".")[-1]} {value}' if facet else '')
            axes[i, j].set_title(title, fontsize='small')
            yield fig, axes, axes[i, j], members
    for ax in axes[-1]:
        ax.set_xlabel(x)
    for ax in axes[:, 0]:
        ax.set_ylabel(y or '')


def _heatmap(plt, rows, x, y, facet, controllers, value, cmap, label, log_scale=False):
    """One colour scale for every panel (they are compared with each other)."""
    from matplotlib.colors import LogNorm, Normalize
    xs = sorted({r[x] for r in rows})
    ys = sorted({r[y] for r in rows}) if y else [None]
    panels = [(fig, ax, _grid_image(_cells(members, x, y), xs, ys, value))
              for fig, _, ax, members in _panels(plt, rows, x, y, facet, controllers)]
    if not panels:
        return None
    values = np.concatenate([image[np.isfinite(image)] for _, _, image in panels] + [[]])
    positive = values[values > 0]
    if log_scale and len(positive):
        norm = LogNorm(max(positive.min(), positive.max() * 1e-4), positive.max())
    else:
        norm = Normalize(*(values.min(), values.max()) if len(values) else (0.0, 1.0))
    for _, ax, image in panels:
        mesh = ax.pcolormesh(*_edges(xs, ys), image, cmap=cmap, shading='flat', norm=norm)
    fig = panels[0][0]
    fig.colorbar(mesh, ax=fig.axes, label=label, shrink=0.8)
    return fig


def _edges(xs, ys):
    """Cell edges halfway between sorted axis values (unevenly spaced values stay true)."""
    def edges(values):
        if values == [None]:
            return np.array([-0.5, 0.5])
        v = np.asarray(values, dtype=float)
        if len(v) == 1:
            return np.array([v[0] - 0.5, v[0] + 0.5])
        mid = (v[1:] + v[:-1]) / 2
        return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])
    return edges(xs), edges(ys)


def outcome_figure(plt, rows, x, y, facet, controllers):
    """Outcome map over (x, y), per controller and facet."""
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch
    codes = {o: i for i, o in enumerate(OUTCOMES)}
    cmap = ListedColormap([OUTCOME_COLOURS[o] for o in OUTCOMES])
    xs = sorted({r[x] for r in rows})
    ys = sorted({r[y] for r in rows}) if y else [None]
    fig = None
    for fig, axes, ax, members in _panels(plt, rows, x, y, facet, controllers):
        image = _grid_image(_cells(members, x, y), xs, ys, lambda m: codes[
            Counter(r['outcome'] for r in m).most_common(1)[0][0]])
        ax.pcolormesh(*_edges(xs, ys), image, cmap=cmap, vmin=-0.5, vmax=len(OUTCOMES) - 0.5,
                      shading='flat')
    seen = [o for o in OUTCOMES if any(r['outcome'] == o for r in rows)]
    fig.legend(handles=[Patch(color=OUTCOME_COLOURS[o], label=o) for o in seen],
               loc='outside lower center', ncol=len(seen), frameon=False, fontsize='small')
    return fig


def survival_figure(plt, rows, x, facet, controllers):
    """Fraction of flights that kept control over x, one line per controller."""
    facets = sorted({r[facet] for r in rows}, key=str) if facet else [None]
    fig, axes = plt.subplots(1, len(facets), squeeze=False, sharey=True,
                             figsize=(2.8 * len(facets) + 1.2, 3.0), layout='constrained')
    xs = sorted({r[x] for r in rows})
    for j, value in enumerate(facets):
        ax = axes[0, j]
        for controller in controllers:
            kept = []
            for xv in xs:
                members = [r for r in rows if r['controller'] == controller and r[x] == xv
                           and (facet is None or r[facet] == value)]
                kept.append(np.mean([r['outcome'] not in LOSS_OUTCOMES for r in members])
                            if members else np.nan)
            ax.plot(xs, kept, marker='.', label=controller)
        ax.set_title(f'{facet.split(".")[-1]} {value}' if facet else 'all flights',
                     fontsize='small')
        ax.set_xlabel(x)
        ax.set_ylim(-0.05, 1.05)
        ax.grid(True, linewidth=0.3)
    axes[0, 0].set_ylabel('fraction kept control')
    axes[0, 0].legend(fontsize='small')
    return fig


def difference_figure(plt, rows, x, y, facet, controllers):
    """Second controller minus first, attitude RMSE, per facet."""
    first, second = controllers[:2]
    by_key = {}
    for row in rows:
        key = (row['grid_index'], row['sample_index'], row.get('replicate', 0))
        by_key.setdefault(key, {})[row['controller']] = row
    diffs = []
    for pair in by_key.values():
        if first in pair and second in pair:
            a, b = _attitude_rmse(pair[first]), _attitude_rmse(pair[second])
            diff = dict(pair[second])
            diff['controller'] = f'{second} - {first}'
            diff['difference'] = None if a is None or b is None else b - a
            diffs.append(diff)
    limit = np.nanmax(np.abs([d['difference'] for d in diffs if d['difference'] is not None]
                             or [1.0]))
    fig = _heatmap(plt, diffs, x, y, facet, [f'{second} - {first}'],
                   lambda m: _mean(r['difference'] for r in m), 'RdBu_r', 'deg')
    for ax in fig.axes:
        for mesh in ax.collections:
            mesh.set_clim(-limit, limit)
    return fig


def write_campaign_report(campaign, table, out_dir):
    """Draw the figures and write report.html into ``out_dir``; return (page, figure count)."""
    plt = load_pyplot()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = table.to_pylist()
    controllers = list(dict.fromkeys(r['controller'] for r in rows))
    x, y, facet = layout(campaign, rows)
    figures = {}
    if x is not None:
        builders = {
            'outcome': lambda: outcome_figure(plt, rows, x, y, facet, controllers),
            'attitude_rmse': lambda: _heatmap(plt, rows, x, y, facet, controllers,
                                              lambda m: _mean(_attitude_rmse(r) for r in m),
                                              'viridis', 'deg', log_scale=True),
            'recovery': lambda: _heatmap(plt, rows, x, y, facet, controllers,
                                         lambda m: _mean(r['recovery_time_s'] for r in m),
                                         'magma_r', 's'),
            'survival': lambda: survival_figure(plt, rows, x, facet, controllers),
        }
        if len(controllers) >= 2:
            builders['difference'] = lambda: difference_figure(plt, rows, x, y, facet,
                                                               controllers)
        for name, build in builders.items():
            fig = build()
            fig.suptitle(f'campaign {campaign.name}: {CAPTIONS[name]}', fontsize='small')
            path = out_dir / f'{campaign.name}_{name}.png'
            fig.savefig(path, dpi=DPI, metadata={'Software': None})
            plt.close(fig)
            figures[name] = path
    import pyarrow.parquet as pq
    summary = replicate_summary(table, [campaign.columns[a.path] for a in campaign.axes
                                        if a.path not in ('case', 'world')])
    pq.write_table(summary, out_dir / 'summary.parquet')
    page = out_dir / 'report.html'
    page.write_text(_page(campaign, rows, controllers, x, y, facet, figures, summary),
                    encoding='utf-8')
    return page, len(figures)


def _summary_table(rows, controllers):
    seen = [o for o in OUTCOMES if any(r['outcome'] == o for r in rows)]
    head = ''.join(f'<th>{html.escape(o)}</th>' for o in seen)
    lines = [f'<tr><th>controller</th>{head}<th>flights</th></tr>']
    for c in controllers:
        counts = Counter(r['outcome'] for r in rows if r['controller'] == c)
        cells = ''.join(f'<td>{counts[o]}</td>' for o in seen)
        lines.append(f'<tr><td>{html.escape(c)}</td>{cells}<td>{sum(counts.values())}</td>'
                     '</tr>')
    return '<table class="scorecard">' + '\n'.join(lines) + '</table>'


def _number(value):
    return 'n/a' if value is None else f'{value:.4g}'


def _replicate_table(summary):
    """Make the page's table of every row over its replicates ('' when each flew once)."""
    rows = summary.to_pylist()
    if not rows or max(r['flights'] for r in rows) < 2:
        return ''
    seen = [o for o in OUTCOMES if any(r[f'outcome_{o}'] for r in rows)]
    metrics = [m for m in HEADLINE_METRICS if f'median_{m}' in summary.column_names]
    identity = [c for c in summary.column_names[:summary.column_names.index('flights')]
                if c not in ('law', 'grid_index', 'sample_index')]
    head = ''.join(f'<th>{html.escape(c)}</th>' for c in identity + ['flights'] + seen)
    head += ''.join(f'<th>{html.escape(m)} median</th><th>p95</th>' for m in metrics)
    lines = [f'<tr>{head}</tr>']
    for r in rows[:MAX_PAGE_SUMMARY_ROWS]:
        cells = [html.escape(str(r[c])) for c in identity] + [str(r['flights'])]
        cells += [str(r[f'outcome_{o}']) for o in seen]
        for m in metrics:
            cells += [_number(r[f'median_{m}']), _number(r[f'p95_{m}'])]
        lines.append('<tr>' + ''.join(f'<td>{c}</td>' for c in cells) + '</tr>')
    shown = (f'the first {MAX_PAGE_SUMMARY_ROWS} of {len(rows)} rows; '
             if len(rows) > MAX_PAGE_SUMMARY_ROWS else '')
    return ('<h2>Every row over its replicates</h2><p>Outcome counts, and the median and p95 '
            f'of the headline metrics over the replicates that have a value ({shown}every '
            'metric in <code>summary.parquet</code>).</p><table class="scorecard" '
            'id="replicates">' + '\n'.join(lines) + '</table>')


def _page(campaign, rows, controllers, x, y, facet, figures, summary):
    body = [f'<h1>quad_ftc campaign report: {html.escape(campaign.name)}</h1>',
            f'<p>{html.escape(campaign.description)}</p>',
            f'<p>{len(rows)} flights; x: <code>{html.escape(str(x))}</code>, y: '
            f'<code>{html.escape(str(y))}</code>, columns: '
            f'<code>{html.escape(str(facet))}</code>.</p>',
            _summary_table(rows, controllers), _replicate_table(summary)]
    for name, png in figures.items():
        data = base64.b64encode(Path(png).read_bytes()).decode('ascii')
        body.append(f'<figure><img id="{name}" alt="{name}" src="data:image/png;base64,'
                    f'{data}"><figcaption>{html.escape(CAPTIONS[name])} '
                    f'(<code>{Path(png).name}</code>)</figcaption></figure>')
    body.append('<h2>Campaign file</h2><pre>' + html.escape(_yaml(campaign.raw)) + '</pre>')
    for world in campaign.worlds:   # the worlds the rows start from (their provenance)
        body.append(f'<h2>World file <code>{html.escape(world.world_file)}</code></h2><pre>'
                    + html.escape(world.text) + '</pre>')
    return ('<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            f'<title>quad_ftc campaign {html.escape(campaign.name)}</title>'
            f'<style>{PAGE_STYLE}</style></head><body>\n' + '\n'.join(body)
            + f'\n<script>{FIGURE_LOAD_CHECK}</script>\n</body></html>\n')


def _yaml(data):
    import yaml
    return yaml.safe_dump(data, sort_keys=False)
