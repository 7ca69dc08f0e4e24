"""Running a campaign: batches of rows, locally or on a Dask cluster, landing atomically.

Every row is flown by ``run_case`` (the compiled flight kernel, core/sim/flight_kernel.py,
where it covers the flight: every built-in law on either plant; ClosedLoop for a plain
Python law of your own), in the row's world with its noise
seeded by the row's (seed, grid point, sample, replicate), and scored by the one
scorecard; only the row of scalars is kept, never the flight log, so memory does not grow
with the campaign. Rows are computed in batches (contiguous ranges of rows); each
finished batch is written as its own Parquet file under ``DIR/parts/`` by an atomic rename,
so an interrupted run (Ctrl-C, SIGKILL, a lost worker) loses nothing already written and
the same command recomputes only the missing rows. When every row is there, the parts are
merged into ``DIR/results.parquet`` (sorted by row; again an atomic rename).

Where the rows are computed does not change them: a row depends only on the campaign
(``Campaign.scenario``), so 1 worker, N local worker processes and a Dask cluster write the
same table (every column but ``wall_time_s``, which measures the machine).
"""

import concurrent.futures
import json
import multiprocessing
import os
from pathlib import Path
import signal
import threading
import time

from quad_ftc import __version__, git_revision
from quad_ftc.campaign.spec import Base, Campaign, Controller
from quad_ftc.core.config.names import safe_name
from quad_ftc.core.config.parse import ConfigError, cut
from quad_ftc.core.score.metrics import MEASUREMENT_KEYS
import yaml

# A batch is about this many simulated seconds: long enough that scheduling costs nothing
# (a Dask task costs about a millisecond), short enough that an interruption loses little.
BATCH_DRONE_S = 600.0
BATCHES_PER_WORKER = 2   # of the rows left: batches shrink as the run ends
# For the estimate printed before a run starts (measured on this project's machine, one
# worker; bench/bench_campaign.py measures it again).
ESTIMATED_DRONE_S_PER_WORKER_S = 2000.0
# Scorecard keys that are not numbers.
_TEXT_KEYS = ('outcome', 'outcome_reason')
_BOOL_KEYS = ('finite',)
_SKIPPED_KEYS = ('case', 'controller', 'bag', 'bands', 'faults')
# results.parquet's schema metadata: {column: axis path} as JSON (``axis_paths``).
AXIS_PATHS_KEY = 'quad_ftc_axis_paths'


class CampaignError(Exception):
    """The campaign cannot run as asked (its directory, its cluster); one line."""


def local_workers(workers=None):
    """Return the local worker processes a run asks for: ``workers``, or every core."""
    return workers or os.cpu_count() or 1


# A local worker's start-up besides numba's cache load (measured in the calibration): a
# spawned interpreter importing numpy, numba, pyarrow and quad_ftc (1.8-2.6 s on the
# project's 2-core machine at load 8.5).
WORKER_START_S = 2.0


def estimated_wall_s(campaign, workers):
    """Return about how long ``campaign`` takes on ``workers`` local workers [s].

    From the simulated time alone (ESTIMATED_DRONE_S_PER_WORKER_S, the compiled kernel's
    speed): a rough figure before anything flew. ``run_campaign(..., estimate=...)``
    measures the first flight of each controller instead (``calibrate``).
    """
    return campaign.simulated_seconds() / (ESTIMATED_DRONE_S_PER_WORKER_S * workers)


# A calibration row faster than this is flown twice (its next row too), and the faster
# counts: a compiled flight of 0.05 s pays about 0.1 s of first-call set-up besides numba's.
CALIBRATE_AGAIN_BELOW_S = 1.0


def calibration_rows(campaign, missing, count=1):
    """Return {controller label: ``count`` rows of it in ``missing``} (rows cycle them).

    From the middle of the missing rows on: a grid's first rows are its mildest corner (loss
    0, a healthy flight, cheaper than a faulty one: active_ftc's detector and reduced law).
    """
    first = {}
    controllers = len(campaign.controllers)
    middle = len(missing) // 2
    for row in list(missing[middle:]) + list(missing[:middle]):
        rows = first.setdefault(campaign.controllers[row % controllers].label, [])
        if len(rows) < count:
            rows.append(row)
        if len(first) == controllers and all(len(r) == count for r in first.values()):
            break
    return first


def calibrate(campaign, out_dir, missing):
    """Fly one or two missing rows of each controller here and write them; return the cost.

    Returns ({label: wall seconds of one row}, {label: [rows flown]}, numba's compile and
    cache-load seconds); a row faster than CALIBRATE_AGAIN_BELOW_S is flown twice (the
    faster counts). A row's cost is its law's and plant's (active_ftc on the rigid body
    costs 1.5x MASMC on eq. 1 in the kernel; a plain Python law of one's own 10-50x) plus
    building and scoring it, so a
    measured row predicts the others of its controller far better than the simulated time
    does (issue 24: "about 0 s" for 2 min 17 s). The rows flown are results like any other.
    """
    from quad_ftc.core.jit import compile_timer
    seconds, flown = {}, {}
    with compile_timer() as compile_s:   # numba's loads: what each worker's start-up pays
        warm_up(campaign)   # the first calls, out of the rows measured (as a worker's)
        jit_s = compile_s()
    for label, rows in calibration_rows(campaign, missing, count=2).items():
        flown[label] = []
        for row in rows:
            start = time.perf_counter()   # before numba's import, which compile_s counts
            with compile_timer() as compile_s:
                results = run_batch(campaign, [row])
                elapsed_s = time.perf_counter() - start
                compiling_s = compile_s()
            row_s = max(elapsed_s - compiling_s, 1e-4)
            seconds[label] = min(seconds.get(label, row_s), row_s)
            jit_s += compiling_s
            flown[label].append(row)
            _write_atomically(to_table(campaign, results),
                              out_dir / 'parts' / f'rows-{row:07d}-{row:07d}.parquet')
            if seconds[label] >= CALIBRATE_AGAIN_BELOW_S:
                break
    return seconds, flown, jit_s


def calibrated_estimate_s(campaign, rest, seconds, workers, jit_s, load=None):
    """Return how long the rows ``rest`` take on ``workers`` local workers [s] (``calibrate``).

    Each row costs its controller's measured row; the workers share them, as many at once
    as there are idle cores: on a machine already busy (``load``, the 1-minute load
    average, default the system's) a second worker mostly takes turns with the others'
    processes (measured: 504 flights of severity in 30 s on 2 workers at load 8.5 on 2
    cores, where 2 cores' worth of speed-up predicts 14 s). A pool of processes adds each
    worker's start-up (numba's cache load, measured, and WORKER_START_S).
    """
    count = len(campaign.controllers)
    per_label = {}
    for row in rest:
        label = campaign.controllers[row % count].label
        per_label[label] = per_label.get(label, 0) + 1
    flights_s = sum(n * seconds[label] for label, n in per_label.items())
    cores = os.cpu_count() or 1
    load = os.getloadavg()[0] if load is None else load
    idle = max(0.0, 1.0 - load / cores)   # the share of the cores nobody else uses
    parallel = 1.0 + (max(1, min(workers, cores, len(rest) or 1)) - 1) * idle
    start_s = 0.0 if workers == 1 or not rest else jit_s + WORKER_START_S
    return start_s + flights_s / parallel


# -- one batch (runs in the worker) ------------------------------------------------------

def run_batch(campaign, rows):
    """Fly and score ``rows`` of ``campaign``; return one dict of scalars per row."""
    from quad_ftc.core.score.metrics import scorecard
    from quad_ftc.core.sim.runner import run_case
    out = []
    for row in rows:
        scenario, case, controller, flight, vehicle, world = campaign.build(row)
        # No world named: world None, today's call to the bit (the entropy is unused).
        log, wall_s = run_case(case, controller, flight, vehicle, world=world,
                               entropy=None if world is None else scenario.entropy)
        card = scorecard(log, vehicle, case.name, controller.label, wall_s,
                         has_network=controller.uses_network)
        out.append(row_of(campaign, scenario, case, card, world))
    return out


def warm_batch(campaign, rows):
    """Run ``rows`` as ``run_batch`` does, ``warm_up`` first if this process has not yet.

    What a worker runs (local or Dask): its first batch of a campaign flies the warm-up
    rows before its own, so no row's time carries a process's first calls.
    """
    warm_up(campaign)
    return run_batch(campaign, rows)


def warm_up(campaign):
    """Fly the first row of each of ``campaign``'s controllers in this process; keep nothing.

    A process's first flight pays, besides numba's cache load (which ``run_case`` keeps out
    of a row's wall time), about 0.1 s of first calls (dispatchers made, types resolved,
    the first calls of NumPy and of the scorecard's per-fault metrics): 6-9x a severity
    row's median (measured). A worker flies these before its first row, so no row carries
    it: one row per controller and worker (a whole row: a flight cut before its fault
    leaves the fault's first calls to the first real one, measured). Once a process and
    campaign: the estimate's calibration and the in-process runner share one.
    """
    key = campaign.fingerprint()
    if key not in _WARMED:
        run_batch(campaign, list(range(min(len(campaign), len(campaign.controllers)))))
        _WARMED.add(key)


_WARMED = set()   # the campaigns (fingerprints) this process has flown warm_up for


def row_of(campaign, scenario, case, card, world=None):
    """Make the results row of a scenario and its scorecard (see ``to_table``)."""
    row = {'row': scenario.row, 'scenario_hash': scenario.hash,
           'controller': scenario.controller.label, 'law': card['controller'],
           'case': case.name, 'grid_index': scenario.grid_index,
           'sample_index': scenario.sample_index}
    if campaign.has_world_columns:
        row.update(world='ideal' if world is None else world.name,
                   replicate=scenario.replicate, entropy=scenario.entropy_text)
    for axis in campaign.axes:
        if axis.path not in ('case', 'world'):   # those are the case and world columns
            value = scenario.values[axis.path]
            # A list value (a wind vector) is kept as its JSON text.
            column = campaign.columns[axis.path]
            row[column] = json.dumps(value) if isinstance(value, (list, dict)) else value
    for key, value in card.items():
        if key not in _SKIPPED_KEYS:
            row[key] = value
    row['fault_events'] = len(card['faults'])
    row['events_json'] = json.dumps(card['faults'], sort_keys=True)
    return row


# -- the table ---------------------------------------------------------------------------

def _axis_type(axis):
    import pyarrow as pa
    if axis.kind in ('uniform', 'normal'):
        return pa.float64()
    values = list(axis.spec) if axis.kind == 'choice' else axis.grid_values()
    if any(isinstance(v, (list, dict)) for v in values):
        return pa.string()
    if all(isinstance(v, bool) for v in values):
        return pa.bool_()
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return pa.int64()
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return pa.float64()
    return pa.string()


def to_table(campaign, rows):
    """Make a pyarrow Table of result rows, with the campaign's fixed schema."""
    import pyarrow as pa
    fields = [('row', pa.int64()), ('scenario_hash', pa.string()), ('controller', pa.string()),
              ('law', pa.string()), ('case', pa.string()), ('grid_index', pa.int64()),
              ('sample_index', pa.int64())]
    if campaign.has_world_columns:
        fields += [('world', pa.string()), ('replicate', pa.int64()), ('entropy', pa.string())]
        # A world flight's scorecard has these and an ideal one not: every batch of a
        # campaign that may mix them has them (null in the ideal rows), one schema for all.
        fields += [(key, pa.float64()) for key in MEASUREMENT_KEYS]
    axes = [axis for axis in campaign.axes if axis.path not in ('case', 'world')]
    fields += [(campaign.columns[axis.path], _axis_type(axis)) for axis in axes]
    named = {name for name, _ in fields}
    for key in rows[0]:
        if key in named:
            continue
        kind = pa.string() if key in _TEXT_KEYS or key == 'events_json' else \
            pa.bool_() if key in _BOOL_KEYS else pa.int64() if key == 'fault_events' else \
            pa.float64()
        fields.append((key, kind))
    # An axis's column keeps its path (``case.faults[0].loss``) in its field's metadata, and
    # the table all of them (AXIS_PATHS_KEY): a short name never loses what it varies.
    paths = {campaign.columns[axis.path]: axis.path for axis in axes}
    schema = pa.schema([pa.field(name, kind, metadata={'path': paths[name]} if name in paths
                                 else None) for name, kind in fields],
                       metadata={AXIS_PATHS_KEY: json.dumps(paths)})
    columns = {name: [r.get(name) for r in rows] for name in schema.names}
    for name, kind in fields:
        if kind == pa.float64():
            columns[name] = [None if v is None else float(v) for v in columns[name]]
    return pa.Table.from_pydict(columns, schema=schema)


def _write_atomically(table, path):
    import pyarrow.parquet as pq
    tmp = path.with_name(f'.{path.name}.{os.getpid()}.tmp')
    pq.write_table(table, tmp)
    os.replace(tmp, path)


def done_rows(out_dir):
    """Rows already written (in results.parquet or a part)."""
    import pyarrow.parquet as pq
    done = set()
    files = list((out_dir / 'parts').glob('rows-*.parquet'))
    if (out_dir / 'results.parquet').is_file():
        files.append(out_dir / 'results.parquet')
    for path in files:
        done.update(pq.read_table(path, columns=['row']).column('row').to_pylist())
    return done


def _merge(campaign, out_dir):
    """Merge every part into results.parquet, sorted by row, once every row is there."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    parts = sorted((out_dir / 'parts').glob('rows-*.parquet'))
    tables = [pq.read_table(p) for p in parts]
    if (out_dir / 'results.parquet').is_file():
        tables.append(pq.read_table(out_dir / 'results.parquet'))
    table = pa.concat_tables(tables).sort_by('row')
    rows = table.column('row').to_pylist()
    if rows != list(range(len(campaign))):
        return None
    _write_atomically(table, out_dir / 'results.parquet')
    for part in parts:
        part.unlink()
    for tmp in (out_dir / 'parts').glob('.rows-*.tmp'):   # a writer killed mid-write
        if not _alive(tmp.suffixes[-2].lstrip('.')):
            tmp.unlink(missing_ok=True)
    return table


def _alive(pid_text):
    """Tell whether the process ``pid_text`` (a part file's writer) still runs."""
    try:
        os.kill(int(pid_text), 0)
    except (ValueError, ProcessLookupError):
        return False
    except PermissionError:   # someone else's process: alive
        pass
    return True


# -- the resolved campaign (campaign.yaml) ---------------------------------------------

def resolved(campaign):
    """Return what campaign.yaml records: enough to rebuild every row without the files.

    A campaign in a world adds the base worlds' text and NumPy's version (a noise stream
    is the same for the same seed on the same NumPy build: core/sim/streams.py).
    """
    record = {'name': campaign.name, 'source': campaign.source, 'fingerprint':
              campaign.fingerprint(), 'rows': len(campaign), 'campaign': campaign.raw,
              'bases': [b.__dict__ for b in campaign.bases],
              'controllers': [c.__dict__ for c in campaign.controllers],
              'package_version': __version__, 'git_revision': git_revision()}
    if campaign.uses_world:
        import numpy as np
        record.update(worlds=[w.record() for w in campaign.worlds], numpy_version=np.__version__)
    return record


def campaign_from_resolved(data, where):
    """Rebuild the Campaign recorded in a campaign.yaml."""
    from quad_ftc.campaign.spec import CAMPAIGN_FIELDS, parse_axis, WorldBase
    from quad_ftc.core.config.parse import parse_fields
    try:
        raw = data['campaign']
        values = parse_fields(raw, CAMPAIGN_FIELDS, f'{where}: campaign:')
        axes = {key: [parse_axis(path, spec, f'{where}: campaign: {key}', key == 'grid')
                      for path, spec in (values[key] or {}).items()]
                for key in ('grid', 'random')}
        return Campaign(data['source'], raw, values['name'], values['description'],
                        [Base(**b) for b in data['bases']],
                        [Controller(**c) for c in data['controllers']], values['seed'],
                        axes['grid'], values['samples'], axes['random'],
                        [WorldBase(**w) for w in data.get('worlds') or []], values['seeds'])
    except (KeyError, TypeError) as exc:
        raise ConfigError(f'{where}: not a campaign record ({exc})') from None


def default_out_dir(campaign):
    """campaigns/NAME (campaigns/ of the working directory): ``quad-ftc campaign run``'s.

    The name was checked when the file was read (spec.CAMPAIGN_FIELDS); checked again here,
    where it becomes a path, so no Campaign built any other way writes outside campaigns/.
    """
    return Path('campaigns') / safe_name(campaign.name, f'{campaign.source}: name')


def load_resolved(out_dir):
    """Return the Campaign recorded in ``out_dir``/campaign.yaml."""
    from quad_ftc.core.config.parse import load_yaml_mapping
    path = Path(out_dir) / 'campaign.yaml'
    if not path.is_file():
        raise CampaignError(f'{out_dir}: no campaign.yaml (not a campaign directory)')
    return campaign_from_resolved(load_yaml_mapping(path), path)


def _prepare(campaign, out_dir):
    """Create (or check) the campaign directory; return the rows still to compute."""
    out_dir.mkdir(parents=True, exist_ok=True)
    record = out_dir / 'campaign.yaml'
    if record.is_file():
        recorded = load_resolved(out_dir)
        if recorded.fingerprint() != campaign.fingerprint():
            raise CampaignError(f'{out_dir} holds another campaign ({recorded.name}, '
                                f'{len(recorded)} rows, fingerprint '
                                f'{recorded.fingerprint()}); choose another --out')
    elif any(p.name != 'parts' for p in out_dir.iterdir()):
        raise CampaignError(f'{out_dir} is not empty and holds no campaign.yaml; choose '
                            'another --out')
    else:
        text = yaml.safe_dump(resolved(campaign), sort_keys=False)
        tmp = record.with_name('.campaign.yaml.tmp')
        tmp.write_text(text)
        os.replace(tmp, record)
    (out_dir / 'parts').mkdir(exist_ok=True)
    done = done_rows(out_dir)
    return [row for row in range(len(campaign)) if row not in done]


def batches(campaign, rows, size=None, workers=1):
    """Group ``rows`` (sorted) into contiguous batches of ``size`` rows.

    Default: about BATCH_DRONE_S simulated seconds each, shrinking toward the end (each
    batch at most the rows left over BATCHES_PER_WORKER x ``workers``, guided
    self-scheduling, but no smaller than an eighth of a full one or of an even share):
    the workers finish within a small batch of each other (rotor_loss's 88 rows were 3
    batches for 2 workers, one of which flew two: 0.56 of two cores' floor; severity's last
    batch of 20 rows was 5 % of its run).
    """
    per_row = campaign.simulated_seconds() / max(len(campaign), 1)
    cap = size or max(1, int(BATCH_DRONE_S / max(per_row, 1e-3)))
    share = BATCHES_PER_WORKER * max(1, workers)
    least = max(1, min(cap // 8, -(-len(rows) // (4 * share))))
    out, current = [], []
    for i, row in enumerate(rows):
        left = len(rows) - i + len(current)   # the rows of this batch and after
        limit = cap if size else max(least, min(cap, -(-left // share)))
        if current and (row != current[-1] + 1 or len(current) >= limit):
            out.append(current)
            current = []
        current.append(row)
    if current:
        out.append(current)
    return out


# -- executors ---------------------------------------------------------------------------

class _InProcess:
    """One worker: this process (no pool, nothing pickled)."""

    def run(self, campaign, work):
        for rows in work:   # as a pool's worker runs them
            yield rows, warm_batch(campaign, rows)

    def close(self):
        pass


def _worker_init():
    # The runner handles Ctrl-C; a worker dies with its pool.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class _SpawnKeepingHandles:
    """The spawn start method, keeping a handle on every process it starts.

    A ProcessPoolExecutor starts its workers through its ``mp_context``'s ``Process``; this
    context is multiprocessing's own spawn context but for noting each one, so the pool's
    workers can be ended by handle (the executor has no public way to name them).
    """

    def __init__(self):
        self.context = multiprocessing.get_context('spawn')
        self.processes = []

    def Process(self, *args, **kwargs):   # noqa: N802 - multiprocessing's context API
        process = self.context.Process(*args, **kwargs)
        self.processes.append(process)
        return process

    def __getattr__(self, name):
        return getattr(self.context, name)


class LocalWorkers:
    """N local worker processes (spawned: a clean interpreter each, numba loaded once).

    ``run_campaign`` starts its own for a run; given one (``pool=``), it leaves it running
    at the end, so the next campaign's clock starts with workers whose interpreter,
    numba's kernels and pyarrow are loaded, as a Dask cluster's are (bench_campaign.py
    measures both). A context manager; ``close`` ends its processes, by handle.
    """

    def __init__(self, workers):
        self.workers = workers
        self.context = _SpawnKeepingHandles()
        self.pool = concurrent.futures.ProcessPoolExecutor(
            workers, mp_context=self.context, initializer=_worker_init)

    def run(self, campaign, work):
        """Yield (rows, results) as the workers finish batches (any order)."""
        from concurrent.futures.process import BrokenProcessPool
        futures = {}
        try:
            for rows in work:
                futures[self.pool.submit(warm_batch, campaign, rows)] = rows
            for future in concurrent.futures.as_completed(futures):
                yield futures[future], future.result()
        except BrokenProcessPool as exc:   # a worker killed (the OOM killer, by hand)
            raise CampaignError(f'a local worker process died ({cut(str(exc), 120)})') \
                from None
        finally:   # an interrupted run's batches not yet started are dropped
            for future in futures:
                future.cancel()

    def close(self):
        """End the workers (a batch in flight is dropped: nothing of it was written)."""
        processes = list(self.context.processes)
        self.pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:   # ours, by handle
            if process.pid is None:   # never started (a pool that broke while starting)
                continue
            if process.is_alive():
                process.terminate()
            process.join(5.0)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class _Dask:
    """A Dask distributed cluster: the scheduler at ``address``, its workers wherever."""

    def __init__(self, address, timeout_s=30.0):
        self.address = address
        try:
            from distributed import Client
            self.client = Client(address, timeout=timeout_s)
        except (OSError, TimeoutError) as exc:
            raise CampaignError(f'cannot reach the Dask scheduler at {address}: '
                                f'{" ".join(str(exc).split())[:160]}') from None
        if not self.client.scheduler_info().get('workers'):
            self.client.wait_for_workers(1, timeout=timeout_s)

    def threads(self):
        """Return how many batches the cluster runs at once now (its workers' threads)."""
        workers = self.client.scheduler_info().get('workers', {})
        return max(1, sum(int(w.get('nthreads', 1)) for w in workers.values()))

    def run(self, campaign, work):
        """Yield (rows, results) as the cluster finishes batches; CampaignError if it fails.

        The cluster failing (its scheduler gone, a batch whose workers died more often than
        Dask retries it, a connection closed) is one line, not Dask's traceback: what was
        written stays, and the same command resumes (``run_campaign`` says so).
        """
        from concurrent.futures import CancelledError
        from distributed import KilledWorker
        from distributed.comm import CommClosedError
        try:
            yield from self._run(campaign, work)
        except (CommClosedError, KilledWorker, CancelledError, OSError, TimeoutError) as exc:
            first = (str(exc).splitlines() or [''])[0]
            raise CampaignError(f'the Dask cluster at {self.address} failed: '
                                f'{type(exc).__name__}: {cut(first, 160)}') from None

    def _run(self, campaign, work):
        from distributed import as_completed
        # The campaign goes inside every task (a few kB pickled: severity 3.1 kB, realistic
        # 8.8 kB), not scattered: Dask's active memory manager trims scattered data to one
        # replica within seconds (broadcast or not), and data nobody can recompute dies
        # with that worker, failing every batch still to run (FutureCancelledError).
        futures = {self.client.submit(warm_batch, campaign, rows, pure=False, retries=3,
                                      key=f'quad_ftc-{campaign.fingerprint()}-{rows[0]}'):
                   rows for rows in work}
        for future in as_completed(futures):
            yield futures.pop(future), future.result()
            # Written (the runner resumed us): the cluster may forget the batch. A batch
            # still wanted when its worker dies is flown again on another, so holding
            # every finished batch until the end flew a dead worker's finished batches
            # twice (test/campaign/test_dask_hosts.py).
            future.release()

    def close(self):
        self.client.close()


def _interrupted(signum, _frame):
    raise KeyboardInterrupt(f'signal {signum}')


def run_campaign(campaign, out_dir, workers=None, scheduler=None, progress=None, log=None,
                 batch_rows=None, estimate=None, pool=None):
    """Compute every missing row of ``campaign`` into ``out_dir``; return the results table.

    ``workers``: local worker processes (default: every core); ``scheduler``: a Dask
    scheduler address (tcp://HOST:PORT), instead of local workers. ``progress``: an
    analysis.progress.Progress over the campaign's rows. ``log``: a function for one-line
    messages (default: none). ``batch_rows``: rows per batch (default: about BATCH_DRONE_S
    of flight). ``estimate``: a function called with (seconds, {label: seconds a row})
    once the first missing row of each controller has flown here (``calibrate``), before
    the others start. ``pool``: LocalWorkers to run on (``workers`` is then theirs), left
    running at the end. Raises CampaignError; KeyboardInterrupt after what was written is
    safe on disk.
    """
    out_dir = Path(out_dir)
    missing = _prepare(campaign, out_dir)
    say = log or (lambda text: None)
    start = time.monotonic()
    if not missing:
        say(f'nothing to do: all {len(campaign)} rows done in {out_dir}/')
    rest = missing
    if estimate is not None and missing and not scheduler:
        seconds, flown, jit_s = calibrate(campaign, out_dir, missing)
        done_here = {row for rows in flown.values() for row in rows}
        rest = [row for row in missing if row not in done_here]
        wanted = pool.workers if pool is not None else local_workers(workers)
        planned = min(wanted, len(batches(campaign, rest, batch_rows, wanted)) or 1)
        estimate(time.monotonic() - start
                 + calibrated_estimate_s(campaign, rest, seconds, planned, jit_s), seconds)
    if scheduler:
        executor = _Dask(scheduler)
        where = f'the Dask cluster at {scheduler}'
        work = batches(campaign, rest, batch_rows, executor.threads())
    elif pool is not None:   # the caller's: left running at the end
        executor = pool
        where = f'{pool.workers} local worker{"s" if pool.workers > 1 else ""} (started before)'
        work = batches(campaign, rest, batch_rows, pool.workers)
    else:
        work = batches(campaign, rest, batch_rows, local_workers(workers))
        workers = max(1, min(local_workers(workers), len(work) or 1))
        executor = _InProcess() if workers == 1 else LocalWorkers(workers)
        where = f'{workers} local worker{"s" if workers > 1 else ""}'
    done = len(campaign) - len(rest)
    if progress is not None:
        progress.update(done)
    # SIGTERM ends the run like Ctrl-C (signals reach the main thread only).
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _interrupted) if main_thread else None
    try:
        for rows, results in executor.run(campaign, work):
            name = f'rows-{rows[0]:07d}-{rows[-1]:07d}.parquet'
            _write_atomically(to_table(campaign, results), out_dir / 'parts' / name)
            done += len(rows)
            if progress is not None:
                progress.update(done)
    except CampaignError as exc:   # the cluster failed: nothing written is lost
        raise CampaignError(f'{exc}; {done} of {len(campaign)} flights are written in '
                            f'{out_dir}/: run the same command again to finish') from None
    finally:
        if executor is not pool:
            executor.close()
        if main_thread:
            signal.signal(signal.SIGTERM, previous)
    if progress is not None:
        progress.close()   # the bar's line ends before the next line is printed
    if missing:
        say(f'{len(missing)} flights in {time.monotonic() - start:.1f} s on {where}')
    table = _merge(campaign, out_dir)
    if table is None:
        raise CampaignError(f'{out_dir}: rows are missing after the run (run it again to '
                            'resume)')
    return table
