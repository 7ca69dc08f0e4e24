"""A campaign on a Dask cluster across three hosts, one of which dies mid-run (root only).

Three network namespaces on one bridge stand for three hosts of a LAN: the scheduler and
the runner (``quad-ftc campaign run --scheduler``) in one, a worker in each of the other
two, started with the ``dask`` command line as a cluster user would. Once both workers
have finished batches, worker B's host dies: its processes killed, or its link cut first
and then its processes (a silent death, as at a power cut), then its namespace deleted.
The scheduler gives B's lost batches to worker A, and the table must be the one the same
campaign gives on one local worker, bit for bit (every column but ``wall_time_s``, which
measures the machine). A scheduler plugin (``--preload``) logs which worker ran each
batch: the results do not record it.

What this test found in campaign/run.py: the campaign was scattered once, and Dask's
active memory manager kept it on one worker only, so that worker's death failed every
batch still to run; and finished batches stayed wanted until the end, so a dead worker's
finished (and written) batches were flown again.
"""

import json
import os
from pathlib import Path
import secrets
import shutil
import signal
import subprocess
import sys
import time

import pyarrow.parquet as pq
import pytest
from quad_ftc.campaign.spec import load_campaign
import yaml

VENV_BIN = Path(sys.executable).parent
NEEDS_ROOT = pytest.mark.skipif(os.geteuid() != 0 or not shutil.which('ip'),
                                reason='network namespaces need root and iproute2 (CI: root)')

# The three "hosts", one /24 on a bridge in the scheduler's namespace. The addresses are
# from 198.18.0.0/15 (RFC 2544: benchmarking, never routed on real networks; the two-host
# graph test uses 198.18.0.0/30) and exist inside the namespaces only: no route leads out,
# and the host's own interfaces are never touched.
PREFIX_LEN = 24
ADDRESS = {'scheduler': '198.18.1.1', 'a': '198.18.1.2', 'b': '198.18.1.3'}
# Dask's default port: free inside a namespace of our own whatever the host runs.
SCHEDULER = f'tcp://{ADDRESS["scheduler"]}:8786'
# How long a veth end or the bridge may take to report its carrier (operstate UP): the
# kernel batches link events to one run a second (test/graph/test_hosts.py); slack.
LINK_UP_TIMEOUT_S = 10.0
# Batches of two flights: 24 tasks, so both workers have finished several when B dies and
# A still has most of the campaign ahead.
BATCH_FLIGHTS = 2
# Batches written before worker B's host dies (each worker must have finished one too).
BATCHES_BEFORE_KILL = 4

# The hover of test_campaign.py, 20 s long, flown by MASMC (the compiled kernel:
# milliseconds a flight) and the example's plain Python PD law (a law of one's own, tick by
# tick in Python: about 0.45 s of wall time a flight), so a batch (one of each) takes about
# half a second, B is in the middle of one when it dies, and worker A has most of the
# campaign still ahead. (Every built-in law now flies compiled: active_ftc's batches took
# 30 ms, and B died between two.)
HOVER = {'name': 'hover', 'duration_s': 20.0,
         'reference': {'kind': 'roll_profile', 'position_m': [0.0, 0.0, 1.0],
                       'roll_steps_deg': [[0.0, 0.0], [0.3, 3.0]]},
         'initial_state': {'position_m': [0.0, 0.0, 1.0]},
         'faults': [{'rotor': 2, 'loss': 0.3, 'onset_s': 0.8}]}

# Run by the scheduler (``dask scheduler --preload``): one JSON line per worker arriving or
# leaving and per transition of a campaign batch, with the worker it ran on or finished on.
RECORDER = """
import json
import time

from distributed.diagnostics.plugin import SchedulerPlugin


class Recorder(SchedulerPlugin):
    name = 'quad_ftc-test-recorder'

    def __init__(self, scheduler, path):
        self.scheduler = scheduler
        self.file = open(path, 'a', buffering=1)

    def _write(self, **fields):
        self.file.write(json.dumps({**fields, 'time': time.time()}) + '\\n')

    def add_worker(self, scheduler, worker):
        self._write(event='add_worker', worker=worker)

    def remove_worker(self, scheduler, worker, **kwargs):
        self._write(event='remove_worker', worker=worker)

    def transition(self, key, start, finish, *args, **kwargs):
        if not str(key).startswith('quad_ftc-'):
            return
        worker = kwargs.get('worker')
        task = self.scheduler.tasks.get(key)
        if finish == 'processing' and task is not None and task.processing_on is not None:
            worker = task.processing_on.address
        self._write(event='transition', key=str(key), start=start, finish=finish,
                    worker=worker)


def dask_setup(scheduler):
    scheduler.add_plugin(Recorder(scheduler, {path!r}))
"""


def _ip(*args, check=True):
    return subprocess.run(['ip', *args], check=check, capture_output=True, text=True)


def _wait_for(condition, timeout_s, what):
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f'timed out after {timeout_s:g} s waiting for {what}'
        time.sleep(0.05)


def _running(namespace, device):
    links = json.loads(_ip('-n', namespace, '-j', 'link', 'show').stdout)
    return any(link['ifname'] == device and link.get('operstate') == 'UP' for link in links)


def _kill_namespace(namespace):
    """SIGKILL every process in ``namespace`` (by PID) until none is left; return them.

    Again and again: a nanny killed after its worker may have started a new one.
    """
    killed = set()
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        pids = {int(p) for p in _ip('netns', 'pids', namespace, check=False).stdout.split()}
        if not pids:
            return killed
        for pid in pids:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        killed |= pids
        time.sleep(0.05)
    raise TimeoutError(f'processes left in {namespace}: {pids}')


@pytest.fixture
def three_hosts():
    """Make three network namespaces on one bridge: {host: (namespace, device)}.

    The bridge lives in the scheduler's namespace, with a veth to each worker's. Names
    unique to this run (the PID and a random byte); everything made here is removed
    whatever happens, after killing (by PID) any process still inside: only this test's
    are there.
    """
    tag = f'qd{os.getpid()}{secrets.token_hex(1)}'   # at most 15 characters with a suffix
    namespaces = {host: f'{tag}{host[0]}' for host in ADDRESS}
    scheduler_ns = namespaces['scheduler']
    bridge = f'{tag}br'
    hosts = {'scheduler': (scheduler_ns, bridge)}
    made = []
    try:
        for namespace in namespaces.values():
            _ip('netns', 'add', namespace)
            made.append(namespace)
            _ip('-n', namespace, 'link', 'set', 'lo', 'up')
        _ip('-n', scheduler_ns, 'link', 'add', bridge, 'type', 'bridge')
        for host in ('a', 'b'):
            port, device = f'{tag}s{host}', f'{tag}{host}'
            _ip('-n', scheduler_ns, 'link', 'add', port, 'type', 'veth', 'peer', 'name',
                device, 'netns', namespaces[host])
            _ip('-n', scheduler_ns, 'link', 'set', port, 'master', bridge, 'up')
            hosts[host] = (namespaces[host], device)
        for host, (namespace, device) in hosts.items():
            _ip('-n', namespace, 'addr', 'add', f'{ADDRESS[host]}/{PREFIX_LEN}', 'dev', device)
            _ip('-n', namespace, 'link', 'set', device, 'up')
        _wait_for(lambda: all(_running(*end) for end in hosts.values()), LINK_UP_TIMEOUT_S,
                  'the bridge and the veth ends to be RUNNING (operstate UP)')
        yield hosts
    finally:
        for namespace in made:
            _kill_namespace(namespace)
            _ip('netns', 'del', namespace, check=False)


PD_LAW = Path(__file__).resolve().parents[2] / 'examples' / 'pd_law'


def _campaign_file(tmp_path):
    case = tmp_path / 'hover.yaml'
    case.write_text(yaml.safe_dump(HOVER))
    # The example's parameter file, naming its law by file: every worker reads the same.
    pd = tmp_path / 'pd.yaml'
    pd.write_text((PD_LAW / 'pd.yaml').read_text().replace(
        'pd_law.laws:PdLaw', str(PD_LAW / 'pd_law' / 'laws.py') + ':PdLaw'))
    spec = {'name': 'hosts', 'base': {'case': str(case)}, 'controllers': ['masmc', str(pd)],
            'seed': 7,
            'grid': {'case.faults[0].rotor': {'values': [1, 2, 3, 4]},
                     'case.faults[0].loss': {'linspace': [0.0, 0.9, 6]}}}
    path = tmp_path / 'hosts.yaml'
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path


def _table(directory):
    """Read the results without wall_time_s (the one column that measures the machine)."""
    return pq.read_table(Path(directory) / 'results.parquet').drop_columns(['wall_time_s'])


def _records(path):
    """Return the scheduler plugin's lines so far (the last may be half-written: left out)."""
    out = []
    for line in path.read_text().splitlines() if path.is_file() else []:
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            break
    return out


def _written(out):
    """Return the first rows of the batches the runner has written."""
    return {int(p.name.split('-')[1]) for p in (out / 'parts').glob('rows-*.parquet')}


def _finished_on(records):
    """{key: [worker, ...]}: where each batch finished (once, or again after a loss)."""
    out = {}
    for r in records:
        if r['event'] == 'transition' and r['finish'] == 'memory':
            out.setdefault(r['key'], []).append(r['worker'])
    return out


@pytest.fixture(scope='module')
def reference(tmp_path_factory):
    """Give the campaign file, its table on one local worker and how long it took [s].

    Run first: it also fills numba's cache, so the workers load the kernels instead of
    both compiling them at once.
    """
    tmp = tmp_path_factory.mktemp('reference')
    path = _campaign_file(tmp)
    start = time.monotonic()
    subprocess.run([str(VENV_BIN / 'quad-ftc'), 'campaign', 'run', str(path), '--out',
                    str(tmp / 'local'), '--workers', '1'], check=True, capture_output=True,
                   timeout=300)
    return path, _table(tmp / 'local'), time.monotonic() - start


# How worker B's host dies. ``killed``: its processes first (SIGKILL: the kernel closes
# their connections, so the scheduler hears at once), then the namespace. ``silent``: its
# link first, as at a power cut or a pulled cable (nothing it sends arrives any more), then
# its processes and namespace: the scheduler notices only when its TCP keepalive and user
# timeout give up (distributed.comm.timeouts.tcp, 30 s by default).
# The silent death waits out Dask's TCP timeout (30-50 s): `make test-hosts` flies it,
# `make test` the killed one only (its time budget).
DEATHS = ('killed', pytest.param('silent', marks=pytest.mark.hosts_only))
# How long the scheduler may take to notice B's death [s]: at once when killed (measured
# 0.1 s); for the silent death, the 30 s TCP timeout, which Linux checks only when it
# retransmits (backing off exponentially) or probes: measured 31, 39 and 50 s on the
# project's 2-core machine at load 2-5; the rest is slack for a loaded machine.
NOTICED_WITHIN_S = {'killed': 5.0, 'silent': 120.0}


@pytest.mark.slow
@pytest.mark.two_hosts
@NEEDS_ROOT
@pytest.mark.parametrize('death', DEATHS)
def test_a_campaign_across_three_hosts_survives_a_dead_worker_host(
        tmp_path, three_hosts, reference, death):
    path, local_table, local_s = reference
    campaign = load_campaign(path)
    batches = -(-len(campaign) // BATCH_FLIGHTS)
    # Dask's scratch space (lock files, a killed worker's leftovers) in this test's folder,
    # not the machine's /tmp/dask-scratch-space, which other clusters purge and share.
    env = {**os.environ, 'PYTHONUNBUFFERED': '1',
           'DASK_TEMPORARY_DIRECTORY': str(tmp_path / 'dask')}
    record = tmp_path / 'scheduler.jsonl'
    plugin = tmp_path / 'recorder.py'
    plugin.write_text(RECORDER.replace('{path!r}', repr(str(record))))
    processes = {}

    def start_in(host, name, args):
        log = open(tmp_path / f'{name}.log', 'w')
        processes[name] = subprocess.Popen(
            ['ip', 'netns', 'exec', three_hosts[host][0], *args], stdout=log,
            stderr=subprocess.STDOUT, env=env, start_new_session=True)
        log.close()   # the child holds its own copy
        return processes[name]

    def log_of(name):
        return (tmp_path / f'{name}.log').read_text()[-3000:]

    def hosts_of(workers):
        return {worker.split(':')[1].lstrip('/') for worker in workers}

    dask = str(VENV_BIN / 'dask')
    out = tmp_path / 'cluster'
    try:
        start_in('scheduler', 'scheduler',
                 [dask, 'scheduler', '--host', ADDRESS['scheduler'], '--port', '8786',
                  '--no-dashboard', '--preload', str(plugin)])
        _wait_for(lambda: record.is_file() or processes['scheduler'].poll() is not None,
                  60.0, 'the Dask scheduler to load its plugin')
        assert processes['scheduler'].poll() is None, log_of('scheduler')
        for host in ('a', 'b'):
            start_in(host, f'worker_{host}',
                     [dask, 'worker', SCHEDULER, '--nworkers', '1', '--nthreads', '1',
                      '--host', ADDRESS[host], '--no-dashboard', '--name', host])
        _wait_for(lambda: hosts_of(r['worker'] for r in _records(record)
                                   if r['event'] == 'add_worker') == {ADDRESS['a'], ADDRESS['b']},
                  90.0, 'both workers to join the scheduler')

        start = time.monotonic()
        runner = start_in('scheduler', 'runner',
                          [str(VENV_BIN / 'quad-ftc'), 'campaign', 'run', str(path), '--out',
                           str(out), '--scheduler', SCHEDULER,
                           '--batch-flights', str(BATCH_FLIGHTS)])

        def both_have_finished():
            assert runner.poll() is None, log_of('runner')
            finished = _finished_on(_records(record)).values()
            return (len(_written(out)) >= BATCHES_BEFORE_KILL and hosts_of(
                w for workers in finished for w in workers) == {ADDRESS['a'], ADDRESS['b']})
        _wait_for(both_have_finished, 120.0, 'batches finished on both workers')

        # Worker B's host dies: every process in it (the nanny and its worker) and the
        # namespace, and with it its veth; for the silent death, the veth first.
        b_namespace, b_device = three_hosts['b']
        assert len(_finished_on(_records(record))) < batches   # mid-run
        written = _written(out)
        died = time.time()
        died_s = time.monotonic() - start
        if death == 'silent':
            _ip('-n', b_namespace, 'link', 'del', b_device)   # both ends of the veth
        killed = _kill_namespace(b_namespace)
        _ip('netns', 'del', b_namespace)
        assert b_namespace not in _ip('netns', 'list').stdout
        assert processes['worker_b'].wait(10) == -signal.SIGKILL
        assert processes['worker_b'].pid in killed and len(killed) >= 2   # nanny, worker

        assert runner.wait(240) == 0, log_of('runner')
        cluster_s = time.monotonic() - start
    finally:
        for process in processes.values():   # by PID; the fixture ends anything left
            if process.poll() is None:
                process.kill()
                process.wait(10)

    # Nothing the cluster cannot recompute was lost with B (the campaign rides in every
    # task: once scattered, it was on one worker only, and its death failed the run).
    assert "can't be recovered" not in log_of('scheduler')

    # The table of one local worker, bit for bit, every row once.
    table = _table(out)
    assert table.column('row').to_pylist() == list(range(len(campaign))) == list(range(48))
    assert table.equals(local_table)
    assert not list((out / 'parts').glob('*'))

    # Both workers ran batches before B died; the scheduler saw B go, and every batch
    # finished after that finished on A, B's lost batches among them.
    records = _records(record)
    b_worker, = {r['worker'] for r in records
                 if r['event'] == 'add_worker' and ADDRESS['b'] in r['worker']}
    gone = records.index(next(r for r in records if r['event'] == 'remove_worker'
                              and r['worker'] == b_worker))
    noticed_s = records[gone]['time'] - died
    assert 0 < noticed_s < NOTICED_WITHIN_S[death]
    before, after = records[:gone], records[gone:]
    done_before = _finished_on(before)
    on_b = {key for key, workers in done_before.items() if b_worker in workers}
    assert on_b and set(done_before) - on_b
    finished_after = [r for r in after if r['event'] == 'transition' and r['finish'] == 'memory']
    assert finished_after and hosts_of(r['worker'] for r in finished_after) == {ADDRESS['a']}
    # B's lost batches: given to B, never finished there (the scheduler's reassignment of
    # them comes before its remove_worker call).
    finished = _finished_on(records)
    lost = {r['key'] for r in records if r['event'] == 'transition'
            and r['finish'] == 'processing' and r['worker'] == b_worker} - {
        key for key, workers in finished.items() if b_worker in workers}
    assert len(finished) == batches == 24
    assert lost and hosts_of(finished[key][-1] for key in lost) == {ADDRESS['a']}
    # Batches B had finished and the runner had written are not flown again (they were,
    # on A, while the runner held every finished batch until the end).
    again = sorted(int(key.rsplit('-', 1)[1]) for key, workers in finished.items()
                   if len(workers) > 1)
    print(f'{death}: local {local_s:.1f} s; cluster {cluster_s:.1f} s, B died at '
          f'{died_s:.1f} s ({len(written)} batches written; {len(on_b)} of '
          f'{len(done_before)} finished on B), noticed {noticed_s:.1f} s later; '
          f'{len(lost)} lost with B; finished twice: batches from rows {again}')
    assert not set(again) & written
