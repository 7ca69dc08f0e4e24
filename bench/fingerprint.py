"""Fingerprint every number the project produces: proof that a change (a refactor) moved none.

One sha256 per artefact, as one JSON mapping name -> hash:

* ``offline/CASE/LAW/MODE/scorecard``: ``quad-ftc sim --case CASE --controller LAW --json``
  minus ``wall_time_s``, for config/cases/* x nasmc, masmc, active_ftc; MODE ``compiled``
  (the default: numba) and ``python`` (``QUAD_FTC_NO_JIT=1``, core/jit.py: the same source
  as plain Python). A combination the CLI refuses is recorded as ``.../rejected`` (the hash
  of its error line) and listed in ``_about.skipped``.
* ``offline/CASE/LAW/MODE/log/FIELD``: each array of the same flight's FlightLog (dtype,
  shape and bytes), and ``.../log/fields`` (which arrays, and regulates_xy).
* ``graph/CASE/LAW[/composed]/...``: flights through the node graph (``quad-ftc fly``,
  lockstep): the fly scorecard and ``quad-ftc score BAG --json`` (minus ``wall_time_s``
  and ``bag``), and the bag decoded here with the ``mcap`` library (not quad_ftc's reader,
  so that reader is checked too, through ``score``): per topic the message payloads and
  (log time, publish time, sequence), both simulated; the order of all messages; header,
  schemas, channels (with their QoS metadata), statistics, custom data, the rosbag2 record
  and metadata.yaml.
* ``report/FILE``: ``quad-ftc report`` of three of those bags: every PNG, scorecards.json,
  scorecards.txt and report.html.

Checked on every run (exit 1 if one fails): each graph flight's scorecard equals the offline
(compiled) one and its ``quad-ftc score`` one, and the offline runs flew with the jit as asked.

Left out, because it varies from run to run at one commit or names a place, not a number:

* ``wall_time_s`` and ``compile_s`` (the machine's wall clock; ``compile_s``, numba's
  compile and cache-load time, is in ``quad-ftc sim``'s cards only) and a card's ``bag``
  (the bag's own path).
* In bags, the absolute paths of the checkout and of the bag (in the provenance: case file,
  recorder ``out``) become ``<repo>`` and ``<tmp>``, and the value of
  ``quad_ftc/git_revision`` becomes ``<git_revision>`` (a commit, and what a refactor
  changes by definition); the same in report.html.
* How the provenance is split over ``quad_ftc_custom_data`` records, where they sit between
  chunks, and so ``Statistics.metadata_count``: the recorder writes the provenance known
  when the writer opens and each later arrival as a record of its own, so the split follows
  when DDS delivered it (8 records in one flight, 2 in a composed one, same data). The
  merged mapping is hashed. Byte offsets, the index and summary-offset records and the
  footer are left out for the same reason (they move with those records) and because they
  are derived from what is hashed.
* The node logs beside a bag (``BAG.logs/``): wall timings.

Nothing else differed between two flights of the same commit (checked on every topic's
payload bytes, case2 nasmc flown twice). Imports of quad_ftc's Python API (the offline
FlightLog) try the layout after the core refactor (``quad_ftc.core.sim.runner``, ...) and
the flat one before it, then any module under quad_ftc.core, so one script checks both.

Run: .venv/bin/python bench/fingerprint.py --out FILE       (record a baseline)
     .venv/bin/python bench/fingerprint.py --compare FILE   (recompute; every mismatch is
                                                             printed, exit 1 if any)
     --quick: offline cases, compiled only (after each edit); --domain-ids 75,76: the
     ROS_DOMAIN_IDs the graph flights use (default: the project claims free ones).
"""

import argparse
import contextlib
import hashlib
import io
import json
import os
from pathlib import Path
import queue
import shutil
import struct
import subprocess
import sys
import tempfile
import threading
import time

REPO = Path(__file__).resolve().parent.parent
QUAD_FTC = REPO / '.venv' / 'bin' / 'quad-ftc'
CASES = sorted(p.stem for p in (REPO / 'config' / 'cases').glob('*.yaml'))
CONTROLLERS = ('nasmc', 'masmc', 'active_ftc')
MODES = {'compiled': {}, 'python': {'QUAD_FTC_NO_JIT': '1'}}
# (case, law, composed): the graph flights; the first three are drawn into one report.
GRAPH_FLIGHTS = (('case5', 'active_ftc', False), ('case2', 'nasmc', False),
                 ('case2', 'masmc', False), ('case2', 'masmc', True))
REPORT_FLIGHTS = (('case2', 'nasmc', False), ('case2', 'masmc', False),
                  ('case5', 'active_ftc', False))
# Scorecard keys that measure the machine or name a file, not the flight.
WALL_CLOCK_KEYS = ('wall_time_s', 'compile_s')   # compile_s: numba's, `quad-ftc sim` only
PATH_KEYS = ('bag',)
# Keys a graph card has that an offline one has not (the bag's message count).
GRAPH_ONLY_KEYS = ('bag_messages',)
JOBS = 2   # parallel subprocesses: the machine has 2 cores, shared
FLY_TIMEOUT_S = 1200
LEFT_OUT = (
    'scorecards: wall_time_s, compile_s (wall clock); graph cards: bag (its path)',
    'bags: absolute checkout and bag paths -> <repo>/<tmp>; quad_ftc/git_revision value -> '
    '<git_revision>',
    'bags: split of the provenance over quad_ftc_custom_data records, their place between '
    'chunks, Statistics.metadata_count, byte offsets, index/summary-offset records, footer '
    '(follow DDS delivery timing; merged custom data is hashed)',
    'bags: node logs in BAG.logs/ (wall timings)',
    'report.html: paths and git revision normalised as in bags',
)


def sha256(data):
    """Hex sha256 of bytes or text."""
    return hashlib.sha256(data.encode() if isinstance(data, str) else data).hexdigest()


def card_hash(card):
    """Hash a scorecard without its wall-clock and path fields, keys in the CLI's order."""
    return sha256(json.dumps(strip_card(card), allow_nan=False))


def strip_card(card, drop=()):
    """Return the card without WALL_CLOCK_KEYS, PATH_KEYS and ``drop``."""
    return {k: v for k, v in card.items() if k not in WALL_CLOCK_KEYS + PATH_KEYS + drop}


# -- the offline worker: runs in its own process, one per (case, mode) ------------------

def find_api(name, *modules):
    """Return quad_ftc's ``name`` from the first of ``modules`` that has it, else any module.

    ``modules``: the path after the core refactor first, then the flat one before it; the
    last resort walks quad_ftc.core for a module that defines ``name``.
    """
    import importlib
    import pkgutil
    for module in modules:
        try:
            return getattr(importlib.import_module(module), name)
        except (ImportError, AttributeError):
            continue
    import quad_ftc.core as core
    for info in pkgutil.walk_packages(core.__path__, 'quad_ftc.core.'):
        try:
            module = importlib.import_module(info.name)
        except ImportError:
            continue
        if hasattr(module, name):
            return getattr(module, name)
    raise ImportError(f'{name} not found in quad_ftc.core')


def log_fingerprints(prefix, log):
    """Hash each array of a FlightLog (dtype, shape, C-order bytes) and its field list."""
    import dataclasses
    import numpy as np
    names = (log.array_fields() if hasattr(log, 'array_fields') else
             [f.name for f in dataclasses.fields(log)
              if isinstance(getattr(log, f.name), np.ndarray)])
    out = {f'{prefix}/log/fields': sha256(json.dumps(
        {'arrays': names, 'regulates_xy': bool(log.regulates_xy)}))}
    for name in names:
        array = getattr(log, name)
        digest = hashlib.sha256(f'{array.dtype.str} {array.shape}\n'.encode())
        digest.update(np.ascontiguousarray(array).tobytes())
        out[f'{prefix}/log/{name}'] = digest.hexdigest()
    return out


def offline_worker(case, mode):
    """Fly ``case`` with every law through the CLI's own entry point; print JSON results.

    ``quad_ftc.cli.main`` runs as ``quad-ftc sim`` would (its stdout is the scorecard); the
    FlightLog is the one the CLI's run_case returned, kept by a wrapper that passes it on
    untouched. If the CLI no longer calls its module's run_case, the flight is flown again
    through run_case itself (``log_source`` says which).
    """
    from quad_ftc import cli
    jit_enabled = find_api('JIT_ENABLED', 'quad_ftc.core.sim.jit', 'quad_ftc.core.jit')
    kept = []
    original = getattr(cli, 'run_case', None)
    if original is not None:
        def keep(*args, **kwargs):
            result = original(*args, **kwargs)
            kept.append(result[0])
            return result
        cli.run_case = keep
    result = {'jit_enabled': bool(jit_enabled), 'fingerprints': {}, 'cards': {},
              'rejected': {}, 'log_source': {}}
    for law in CONTROLLERS:
        prefix = f'offline/{case}/{law}/{mode}'
        kept.clear()
        stdout, stderr = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            status = cli.main(['sim', '--case', case, '--controller', law, '--json'])
        if status != 0:
            line = stderr.getvalue().strip().splitlines()[-1:] or [f'exit {status}']
            result['rejected'][law] = line[0]
            result['fingerprints'][f'{prefix}/rejected'] = sha256(
                line[0].replace(str(REPO), '<repo>'))
            continue
        card = json.loads(stdout.getvalue())
        result['cards'][law] = card
        result['fingerprints'][f'{prefix}/scorecard'] = card_hash(card)
        if len(kept) == 1:
            log, result['log_source'][law] = kept[0], 'cli'
        else:
            log, result['log_source'][law] = _fly_directly(case, law), 'run_case'
        result['fingerprints'].update(log_fingerprints(prefix, log))
    print(json.dumps(result))


def _fly_directly(case, law):
    """Fly through run_case and the loaders (the fallback of offline_worker)."""
    scenario = ('quad_ftc.core.config.scenario', 'quad_ftc.core.sim.scenario',
                'quad_ftc.core.scenario')
    run_case = find_api('run_case', 'quad_ftc.core.sim.runner', 'quad_ftc.core.runner')
    load_vehicle = find_api('load_vehicle', 'quad_ftc.core.model.vehicle',
                            'quad_ftc.core.vehicle')
    log, _ = run_case(find_api('load_case', *scenario)(case),
                      find_api('load_controller', *scenario)(law),
                      find_api('load_flight', *scenario)(), load_vehicle())
    return log


# -- bags, decoded with the mcap library ------------------------------------------------

class Normaliser:
    """Replace what names a place or a commit (not a number) in provenance text."""

    def __init__(self, work_dir, git_revision=None):
        self.pairs = [(str(work_dir), '<tmp>'), (str(REPO), '<repo>')]
        if git_revision:
            self.pairs.append((git_revision, '<git_revision>'))

    def text(self, value):
        for old, new in self.pairs:
            value = value.replace(old, new)
        return value

    def tree(self, value):
        """Return a YAML/JSON tree with every string (keys too) normalised."""
        if isinstance(value, dict):
            return {self.tree(k): self.tree(v) for k, v in value.items()}
        if isinstance(value, list):
            return [self.tree(v) for v in value]
        return self.text(value) if isinstance(value, str) else value


def bag_fingerprints(prefix, bag_dir, work_dir):
    """Hash a bag's content record by record (see the module docstring for what and why)."""
    from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema, Statistics
    from mcap.stream_reader import StreamReader
    import yaml
    meta = yaml.safe_load((bag_dir / 'metadata.yaml').read_text())
    info = meta['rosbag2_bagfile_information']
    custom_yaml = info.get('custom_data') or {}
    norm = Normaliser(work_dir, custom_yaml.get('quad_ftc/git_revision'))
    out = {f'{prefix}/bag/metadata_yaml': sha256(json.dumps(norm.tree(meta)))}
    headers, schemas, channels, stats, attachments = [], {}, {}, [], []
    topics = {}   # topic -> [count, payload sha, times sha]
    order = hashlib.sha256()
    custom, records = {}, {}
    for name in info['relative_file_paths']:
        with open(bag_dir / name, 'rb') as stream:
            for record in StreamReader(stream, validate_crcs=True).records:
                if isinstance(record, Message):
                    topic = channels[record.channel_id][0]
                    entry = topics.setdefault(topic, [0, hashlib.sha256(), hashlib.sha256()])
                    entry[0] += 1
                    entry[1].update(struct.pack('<I', len(record.data)) + record.data)
                    entry[2].update(struct.pack('<QQI', record.log_time, record.publish_time,
                                                record.sequence))
                    order.update(topic.encode() + struct.pack('<Q', record.log_time))
                elif isinstance(record, Channel):   # the summary repeats them: same ids
                    channels[record.id] = (record.topic, record.message_encoding,
                                           record.schema_id, sorted(record.metadata.items()))
                elif isinstance(record, Schema):
                    schemas[record.id] = (record.name, record.encoding, record.data.hex())
                elif isinstance(record, Metadata):
                    if record.name == 'quad_ftc_custom_data':   # later records add keys
                        custom.update(record.metadata)
                    else:
                        records[record.name] = record.metadata
                elif isinstance(record, Header):
                    headers.append((record.profile, record.library))
                elif isinstance(record, Statistics):
                    stats.append({'message_count': record.message_count,
                                  'schema_count': record.schema_count,
                                  'channel_count': record.channel_count,
                                  'attachment_count': record.attachment_count,
                                  'chunk_count': record.chunk_count,
                                  'message_start_time': record.message_start_time,
                                  'message_end_time': record.message_end_time,
                                  'channel_message_counts': sorted(
                                      record.channel_message_counts.items())})
                elif isinstance(record, Attachment):
                    attachments.append((record.name, record.media_type, sha256(record.data)))
    for topic, (count, payloads, times) in sorted(topics.items()):
        out[f'{prefix}/bag/topic{topic}/payloads'] = sha256(f'{count}:{payloads.hexdigest()}')
        out[f'{prefix}/bag/topic{topic}/times'] = sha256(f'{count}:{times.hexdigest()}')
    out[f'{prefix}/bag/message_order'] = order.hexdigest()
    out[f'{prefix}/bag/header'] = sha256(json.dumps(headers))
    out[f'{prefix}/bag/schemas'] = sha256(json.dumps(sorted(schemas.items())))
    out[f'{prefix}/bag/channels'] = sha256(json.dumps(sorted(channels.items())))
    out[f'{prefix}/bag/statistics'] = sha256(json.dumps(stats))
    out[f'{prefix}/bag/attachments'] = sha256(json.dumps(attachments))
    for key, value in sorted(norm.tree(custom).items()):
        out[f'{prefix}/bag/custom_data/{key}'] = sha256(value)
    for name, mapping in sorted(records.items()):
        mapping = dict(mapping)
        if 'serialized_metadata' in mapping:   # rosbag2's own copy of metadata.yaml
            mapping['serialized_metadata'] = norm.tree(yaml.safe_load(
                mapping['serialized_metadata']))
        out[f'{prefix}/bag/record/{name}'] = sha256(json.dumps(norm.tree(mapping)))
    return out


# -- jobs: subprocesses, at most JOBS at once --------------------------------------------

class Scheduler:
    """Run jobs on JOBS threads, in list order, each once the jobs it needs are done."""

    def __init__(self, jobs):
        self.jobs = jobs   # [(name, function, [names needed])]
        self.done, self.started, self.errors = {}, set(), {}
        self.lock = threading.Condition()

    def _next(self):
        with self.lock:
            while True:
                pending = [j for j in self.jobs if j[0] not in self.started]
                if not pending:
                    return None
                for job in pending:
                    if all(n in self.done for n in job[2]):
                        self.started.add(job[0])
                        return job
                self.lock.wait()

    def _work(self):
        while (job := self._next()) is not None:
            name, function, needs = job
            start = time.perf_counter()
            try:
                failed = [n for n in needs if self.errors.get(n)]
                if failed:
                    raise RuntimeError(f'needs {", ".join(failed)}, which failed')
                value = function(*[self.done[n] for n in needs])
                error = None
            except Exception as exc:   # reported with the job's name, the run goes on
                value, error = None, f'{type(exc).__name__}: {exc}'
            print(f'  {name}: {"FAILED " + error if error else "done"} '
                  f'({time.perf_counter() - start:.1f} s)', flush=True)
            with self.lock:
                self.done[name], self.errors[name] = value, error
                self.lock.notify_all()

    def run(self):
        threads = [threading.Thread(target=self._work) for _ in range(JOBS)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        return self.done, {k: v for k, v in self.errors.items() if v}


def child_env(extra=None):
    """Return the environment of a child: on this host only, plus ``extra``."""
    env = dict(os.environ, **(extra or {}))
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return env


def run_offline(case, mode):
    """Run the offline worker for (case, mode) in its own process; return its results."""
    done = subprocess.run([sys.executable, __file__, '--offline-worker', case, mode],
                          capture_output=True, text=True, env=child_env(MODES[mode]),
                          cwd=REPO)
    if done.returncode:
        raise RuntimeError(f'worker exit {done.returncode}: {done.stderr.strip()[-2000:]}')
    result = json.loads(done.stdout)
    if result['jit_enabled'] != (mode == 'compiled'):
        raise RuntimeError(f'asked for {mode}, flew with jit_enabled={result["jit_enabled"]}')
    return result


def run_fly(case, law, composed, work_dir, domains):
    """Fly through the graph into work_dir; score the bag; hash cards and bag."""
    name = f'{case}_{law}' + ('_composed' if composed else '')
    prefix = f'graph/{case}/{law}' + ('/composed' if composed else '')
    bag = work_dir / name
    command = [str(QUAD_FTC), 'fly', '--case', case, '--controller', law, '--out', str(bag),
               '--json', '--timeout', str(FLY_TIMEOUT_S)] + (['--composed'] if composed else [])
    domain = domains.get() if domains else None
    env = child_env()
    if domain is None:
        env.pop('ROS_DOMAIN_ID', None)   # the project claims a free one per flight
    else:
        command += ['--domain-id', str(domain)]
        env['ROS_DOMAIN_ID'] = str(domain)
    try:
        done = subprocess.run(command, capture_output=True, text=True, env=env, cwd=REPO)
    finally:
        if domain is not None:
            domains.put(domain)
    if done.returncode:
        raise RuntimeError(f'fly exit {done.returncode}: {done.stderr.strip()[-2000:]}')
    fly_card = json.loads(done.stdout)
    scored = subprocess.run([str(QUAD_FTC), 'score', str(bag), '--json'], capture_output=True,
                            text=True, env=child_env(), cwd=REPO)
    if scored.returncode:
        raise RuntimeError(f'score exit {scored.returncode}: {scored.stderr.strip()[-2000:]}')
    score_card = json.loads(scored.stdout)
    (work_dir / f'{name}.cards.json').write_text(json.dumps(
        {'fly': fly_card, 'score': score_card}, indent=2))
    fingerprints = {f'{prefix}/fly_scorecard': card_hash(fly_card),
                    f'{prefix}/score_scorecard': card_hash(score_card)}
    fingerprints.update(bag_fingerprints(prefix, bag, work_dir))
    return {'fingerprints': fingerprints, 'fly': fly_card, 'score': score_card, 'bag': bag}


def run_report(work_dir, *flights):
    """``quad-ftc report`` of the REPORT_FLIGHTS bags; hash what it wrote."""
    out = work_dir / 'report'
    done = subprocess.run([str(QUAD_FTC), 'report', *[str(f['bag']) for f in flights],
                           '--out', str(out)], capture_output=True, text=True,
                          env=child_env(), cwd=REPO)
    if done.returncode:
        raise RuntimeError(f'report exit {done.returncode}: {done.stderr.strip()[-2000:]}')
    norm = Normaliser(work_dir, _git_revision_of(flights[0]['bag']))
    fingerprints = {}
    for path in sorted(out.iterdir()):
        if path.name == 'scorecards.json':
            cards = json.loads(path.read_text())
            data = json.dumps([strip_card(c) for c in cards], allow_nan=False)
        elif path.suffix == '.html':
            data = norm.text(path.read_text())
        else:
            data = path.read_bytes()
        fingerprints[f'report/{path.name}'] = sha256(data)
    return {'fingerprints': fingerprints}


def _git_revision_of(bag):
    import yaml
    meta = yaml.safe_load((Path(bag) / 'metadata.yaml').read_text())
    custom = meta['rosbag2_bagfile_information'].get('custom_data') or {}
    return custom.get('quad_ftc/git_revision')


# -- the run ------------------------------------------------------------------------------

def plan(quick, work_dir, domains):
    """List the jobs of a run: longest first, so two slots finish together."""
    jobs = []
    if not quick:
        for case, law, composed in GRAPH_FLIGHTS:
            jobs.append((_fly_name(case, law, composed),
                         lambda c=case, w=law, x=composed: run_fly(c, w, x, work_dir, domains),
                         []))
        jobs.append(('report', lambda *f: run_report(work_dir, *f),
                     [_fly_name(*f) for f in REPORT_FLIGHTS]))
    modes = ['compiled'] if quick else ['python', 'compiled']
    # 100-s cases first (case3, case4, case6), then the 30-s ones.
    long_first = sorted(CASES, key=lambda c: -_duration_s(c))
    for mode in modes:
        for case in long_first:
            jobs.append((f'offline {case} {mode}', lambda c=case, m=mode: run_offline(c, m), []))
    return jobs


def _fly_name(case, law, composed):
    return f'fly {case} {law}' + (' composed' if composed else '')


def _duration_s(case):
    import yaml
    return float(yaml.safe_load((REPO / 'config' / 'cases' / f'{case}.yaml').read_text())
                 .get('duration_s', 0.0))


def checks(done, quick):
    """Invariants of this run: {name: None if it holds, else why not}."""
    results = {}
    if quick:
        return results
    for case, law, composed in GRAPH_FLIGHTS:
        flight = done.get(_fly_name(case, law, composed))
        if not flight:
            continue
        label = f'{case} {law}' + (' composed' if composed else '')
        fly = strip_card(flight['fly'], GRAPH_ONLY_KEYS)
        results[f'graph == score: {label}'] = _card_difference(
            fly, strip_card(flight['score'], GRAPH_ONLY_KEYS))
        offline = done.get(f'offline {case} compiled') or {}
        sim = offline.get('cards', {}).get(law)
        results[f'graph == sim: {label}'] = ('no offline card' if sim is None else
                                             _card_difference(fly, strip_card(sim)))
    return results


def _card_difference(a, b):
    """None if two cards are equal, else the keys they differ in."""
    keys = [k for k in dict.fromkeys([*a, *b]) if a.get(k, b) != b.get(k, a)]
    return f'differ in {keys}' if keys else None


def compiled_equals_python(fingerprints):
    """Which offline flights the compiled and Python paths fly to the same bits (info)."""
    same = {}
    for name, value in fingerprints.items():
        if name.startswith('offline/') and '/compiled/' in name:
            other = fingerprints.get(name.replace('/compiled/', '/python/'))
            if other is not None:
                key = '/'.join(name.split('/')[1:3])
                same[key] = same.get(key, True) and other == value
    return same


def hold_domain_id(domain):
    """Lock ``domain`` as quad_ftc's claim_domain_id does; refuse one another run holds."""
    import fcntl
    try:
        from quad_ftc.graph.environment import DOMAIN_LOCK_DIR
    except ImportError:   # the flat layout
        from quad_ftc.ros.environment import DOMAIN_LOCK_DIR
    DOMAIN_LOCK_DIR.mkdir(exist_ok=True)
    lock = open(DOMAIN_LOCK_DIR / f'{domain}.lock', 'w')
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        lock.close()
        raise SystemExit(f'--domain-ids: ROS_DOMAIN_ID {domain} is held by another quad_ftc run')
    return lock


def compute(args):
    """Run every job; return (fingerprints, about)."""
    start = time.perf_counter()
    keep = Path(args.keep).resolve() if args.keep else None
    if keep:
        if keep.exists():
            raise SystemExit(f'--keep {keep}: exists (the bags need a new directory)')
        keep.mkdir(parents=True)
    work_dir = keep or Path(tempfile.mkdtemp(prefix='quad_ftc_fingerprint_')).resolve()
    domains, held = None, []
    if args.domain_ids:
        domains = queue.Queue()
        for domain in args.domain_ids.split(','):
            # Held for the run, as a claimed id is, so no test or flight claims it meanwhile
            # (two graphs in one domain hear each other).
            held.append(hold_domain_id(int(domain)))
            domains.put(int(domain))
    jobs = plan(args.quick, work_dir, domains)
    print(f'fingerprint: {len(jobs)} jobs, {JOBS} at a time, in {work_dir}', flush=True)
    try:
        done, errors = Scheduler(jobs).run()
    finally:
        if not keep:
            shutil.rmtree(work_dir, ignore_errors=True)
    fingerprints, skipped, log_sources = {}, [], set()
    for name, result in done.items():
        if result:
            fingerprints.update(result['fingerprints'])
            skipped += [f'{name.split()[1]} {law} {name.split()[2]}: {line}'
                        for law, line in result.get('rejected', {}).items()]
            log_sources.update(result.get('log_source', {}).values())
    if keep:
        (keep / 'offline_cards.json').write_text(json.dumps(
            {n: r.get('cards') for n, r in done.items() if n.startswith('offline') and r},
            indent=2))
    wall_s = time.perf_counter() - start
    about = {'commit': _head(), 'quick': args.quick, 'wall_time_s': round(wall_s, 1),
             'fingerprints': len(fingerprints), 'skipped': sorted(skipped),
             'left_out': list(LEFT_OUT), 'errors': errors,
             'checks': {k: v or 'ok' for k, v in checks(done, args.quick).items()},
             'offline_log_source': sorted(log_sources),
             'compiled_equals_python': compiled_equals_python(fingerprints)}
    return dict(sorted(fingerprints.items())), about


def _head():
    done = subprocess.run(['git', '-C', str(REPO), 'rev-parse', 'HEAD'], capture_output=True,
                          text=True)
    dirty = subprocess.run(['git', '-C', str(REPO), 'status', '--porcelain',
                            '--untracked-files=no'], capture_output=True, text=True).stdout
    return done.stdout.strip() + ('-dirty' if dirty.strip() else '')


def compare(baseline, fingerprints, quick):
    """Print every mismatch against ``baseline``; return how many."""
    expected = {k: v for k, v in baseline.items() if not k.startswith('_')}
    if quick:   # only what a quick run computes
        expected = {k: v for k, v in expected.items()
                    if k.startswith('offline/') and '/compiled/' in k}
    problems = 0
    matched = sum(1 for k, v in expected.items() if fingerprints.get(k) == v)
    for name in sorted(set(expected) | set(fingerprints)):
        old, new = expected.get(name), fingerprints.get(name)
        if old == new:
            continue
        problems += 1
        if old is None:
            print(f'NEW       {name}')
        elif new is None:
            print(f'MISSING   {name}')
        else:
            print(f'MISMATCH  {name}: {old[:12]} -> {new[:12]}')
    print(f'{matched} of {len(expected)} baseline fingerprints match; {problems} '
          'mismatch(es)')
    return problems


def main():
    """Record (--out) or check (--compare) the fingerprints."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--out', help='write the fingerprints (JSON) here')
    parser.add_argument('--compare', metavar='BASELINE', help='recompute and compare')
    parser.add_argument('--quick', action='store_true',
                        help='offline cases, compiled only (a subset of the baseline)')
    parser.add_argument('--domain-ids', metavar='A,B',
                        help='ROS_DOMAIN_IDs for the graph flights, one per parallel slot '
                             '(default: the project claims a free one per flight)')
    parser.add_argument('--keep', metavar='DIR', help='keep bags, reports and cards in DIR '
                                                      '(new) to diff against')
    parser.add_argument('--offline-worker', nargs=2, metavar=('CASE', 'MODE'),
                        help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.offline_worker:
        offline_worker(*args.offline_worker)
        return 0
    if not args.out and not args.compare:
        parser.error('give --out FILE, --compare BASELINE, or both')
    if args.domain_ids and len(args.domain_ids.split(',')) < JOBS:
        parser.error(f'--domain-ids: give {JOBS} (one per parallel flight)')
    baseline = json.loads(Path(args.compare).read_text()) if args.compare else None
    fingerprints, about = compute(args)
    status = 0
    for name, verdict in about['checks'].items():
        print(f'check {name}: {verdict}')
        status |= verdict != 'ok'
    for name, error in about['errors'].items():
        print(f'ERROR {name}: {error}')
        status = 1
    for line in about['skipped']:
        print(f'skipped (the CLI refuses it): {line}')
    if args.out:
        Path(args.out).write_text(json.dumps({'_about': about, **fingerprints}, indent=1) + '\n')
        print(f'wrote {len(fingerprints)} fingerprints to {args.out}')
    if baseline is not None:
        status |= compare(baseline, fingerprints, args.quick) > 0
    print(f'fingerprint: {len(fingerprints)} fingerprints in {about["wall_time_s"]:.1f} s wall '
          f'({"quick" if args.quick else "full"}); {"FAILED" if status else "ok"}')
    return status


if __name__ == '__main__':
    sys.exit(main())
