"""Storage that fails well: compressed and split bags, the space check, a full disk.

A compressed, split flight must score as the offline run does, to the bit, and every tool
must read it. A flight the disk cannot hold is refused before it starts; a disk that fills
anyway (a small tmpfs this module mounts and removes itself) or a bag removed mid-flight
ends the flight with one line naming the cause, the bag and what was kept, in every mode.
"""

import os
from pathlib import Path
import re
import shutil
import subprocess
import threading
import time

from conftest import fly_composed_bags, offline_flight, short_case
import numpy as np
import pytest
from quad_ftc.analysis.bag_log import read_flight, score_bag
from quad_ftc.analysis.provenance import scenario_files
from quad_ftc.bag import BagWriter, open_bag, repair_bag, TopicSpec, validate_bag
from quad_ftc.cli import main
from quad_ftc.core.sim.scenario import load_flight
from quad_ftc.graph.replay import load_plan, ReplayOptions
from quad_ftc.launcher import default_flight_file
from quad_ftc.recording import (bag_bytes_per_s, CLOCK_EVERY_TICKS, COMPRESSED_FRACTION,
                                EVENT_RATES_HZ, message_rates_hz, PAYLOAD_BYTES, SPACE_MARGIN)
import yaml

CASE = short_case('store', duration_s=1.2, fault_onset_s=0.5, roll_step_s=0.2)
# Long enough that its bag (about 0.7 MB per simulated second) overflows a 2 MB disk.
BIG_CASE = short_case('big', duration_s=8.0, fault_onset_s=0.5, roll_step_s=0.2)
KEPT = re.compile(r'kept (\d+) messages, the first ([0-9.]+) s, in complete chunks: '
                  r'`quad-ftc bag repair (\S+)` recovers them')
SPLIT_S = 0.3


def _case_file(directory, case):
    path = directory / f'{case["name"]}.yaml'
    path.write_text(yaml.safe_dump(case))
    return path


@pytest.fixture(scope='module')
def split_bag(tmp_path_factory):
    """One flight (MASMC) recorded zstd-compressed, a new file every 0.3 simulated s."""
    out = tmp_path_factory.mktemp('split')
    recorder = ['-p', 'compression:=zstd', '-p', f'max_bag_duration_s:={SPLIT_S}']
    return fly_composed_bags(out, [('flight', _case_file(out, CASE), 'masmc')],
                             extra={'recorder': recorder})['flight']


def _card(bag):
    card = score_bag(bag)[2]
    for key in ('bag', 'wall_time_s'):
        card.pop(key)
    return card


def _rewrite(src, dst, **options):
    """Write ``src``'s messages into a new bag with other storage ``options``."""
    with open_bag(src) as reader, BagWriter(dst, [TopicSpec(t.name, t.msgtype, t.qos) for t in
                                                  reader.topics.values()],
                                            metadata=reader.custom_data, **options) as out:
        for topic, log_time, pub_time, _, data in reader.records():
            out.write_raw(topic, log_time, data, pub_time)
    return dst


def test_a_compressed_split_flight_scores_as_the_offline_run(split_bag, vehicle):
    summary = validate_bag(split_bag)
    files = sorted(split_bag.glob('*.mcap'))
    assert summary['files'] == [f'flight_{k}.mcap' for k in range(len(files))]
    assert len(files) == 4   # 1.2 s of flight in files of at most 0.3 s
    meta = yaml.safe_load((split_bag / 'metadata.yaml').read_text())
    entries = meta['rosbag2_bagfile_information']['files']
    assert [e['path'] for e in entries] == summary['files']
    assert sum(e['message_count'] for e in entries) == summary['messages']
    assert all(e['duration']['nanoseconds'] <= SPLIT_S * 1e9 for e in entries)
    with open_bag(split_bag) as bag:   # zstd chunks, no tick cut between two files
        ticks = [log for topic, log, _ in bag.messages('/quad/state')]
        assert len(ticks) == 600 and ticks == sorted(set(ticks))
    _, offline = offline_flight_of(CASE)
    card = _card(split_bag)
    for key, value in offline.items():
        if key not in ('wall_time_s', 'bag', 'case'):   # the offline card names the file
            assert card[key] == value, key


def offline_flight_of(case):
    """Return the offline run of a case mapping (written to a temporary file)."""
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        return offline_flight(str(_case_file(Path(tmp), case)), 'masmc')


@pytest.mark.parametrize('options', [{}, {'compression': 'lz4', 'chunk_size': 32_768,
                                          'max_file_bytes': 40_000},
                                     {'compression': 'zstd', 'max_file_bytes': 10**9}])
def test_every_layout_holds_the_same_messages_and_score(split_bag, tmp_path, options):
    from rosbags.rosbag2 import Reader
    other = _rewrite(split_bag, tmp_path / 'other', **options)
    validate_bag(other)
    with open_bag(split_bag) as a, open_bag(other) as b:
        assert list(a.messages()) == list(b.messages())
    assert _card(other) == _card(split_bag)
    np.testing.assert_array_equal(read_flight(other).log.t_s, read_flight(split_bag).log.t_s)
    if options.get('max_file_bytes') == 40_000:
        assert len(list(other.glob('*.mcap'))) >= 3
    # rosbags reads every file and every compression, message for message.
    with Reader(other) as reader:
        theirs = [(c.topic, t, bytes(d)) for c, t, d in reader.messages()]
    assert sorted(theirs) == sorted(open_bag(other).messages())


def test_compare_replay_rerun_report_and_repair_read_split_bags(split_bag, tmp_path, capfd):
    plain = _rewrite(split_bag, tmp_path / 'plain')
    assert main(['compare', str(plain), str(split_bag), '--json']) == 0
    assert '"b_minus_a"' in capfd.readouterr().out
    plans = [load_plan(ReplayOptions(bag=str(b), start_s=0.5)) for b in (plain, split_bag)]
    assert plans[0].events == plans[1].events and plans[0].counts == plans[1].counts
    with open_bag(split_bag) as bag:
        files = scenario_files(dict(bag.custom_data), split_bag, tmp_path)
    assert yaml.safe_load(Path(files[0]).read_text())['name'] == 'store'
    # The report reads bags only through load_flights (its figures are test_report's).
    from quad_ftc.analysis.report import load_flights
    (split,), (single,) = load_flights([split_bag]), load_flights([plain])
    assert {k: v for k, v in split.card.items() if k != 'bag'} == \
        {k: v for k, v in single.card.items() if k != 'bag'}
    np.testing.assert_array_equal(split.flight.log.state, single.flight.log.state)
    # The last file cut in two (its writer killed): repair keeps every complete chunk.
    cut = tmp_path / 'cut'
    shutil.copytree(split_bag, cut)
    last = sorted(cut.glob('*.mcap'))[-1]
    last.write_bytes(last.read_bytes()[:last.stat().st_size // 2])
    (cut / 'metadata.yaml').unlink()
    kept = open_bag(cut, allow_truncated=True).message_count
    assert repair_bag(cut, tmp_path / 'fixed') == kept
    assert validate_bag(tmp_path / 'fixed')['messages'] == kept
    assert kept > validate_bag(split_bag)['messages'] * 3 // 4
    # What was kept is scored, and the card says it is not the whole flight.
    card = score_bag(tmp_path / 'fixed')[2]
    recorded = f'{card["sim_time_s"]:g} of {CASE["duration_s"]:g} s recorded'
    assert 0.6 < card['sim_time_s'] < CASE['duration_s']
    assert card['incomplete'].startswith(f'{recorded} (a repaired bag: {kept} messages '
                                         'recovered from ')
    assert card['outcome_reason'].startswith(f'incomplete flight, {recorded} (a repaired bag')
    assert 'incomplete' not in single.card and 'incomplete' not in split.card


@pytest.fixture(scope='module')
def active_ftc_bag(tmp_path_factory):
    """Fly the same flight with active_ftc (its detector's topics recorded too), uncompressed."""
    out = tmp_path_factory.mktemp('active')
    return fly_composed_bags(out, [('flight', _case_file(out, CASE), 'active_ftc')])['flight']


@pytest.mark.parametrize('law', ['masmc', 'active_ftc'])
def test_the_size_estimate_is_the_recorded_size(split_bag, active_ftc_bag, tmp_path, law):
    from quad_ftc.nodes.plant_sim import FIELDS
    assert FIELDS['clock_every_ticks'].default == CLOCK_EVERY_TICKS
    flight = load_flight(default_flight_file())
    rates = message_rates_hz(flight, law)
    plain = _rewrite(split_bag, tmp_path / 'plain') if law == 'masmc' else active_ftc_bag
    sizes = {}
    with open_bag(plain) as bag:
        duration_s = (bag.end_ns - bag.start_ns) / 1e9 + 1 / flight.attitude_rate_hz
        for topic, _, data in bag.messages():
            sizes.setdefault(topic, []).append(len(data))
        assert set(bag.topics) == set(rates)
        for topic, info in bag.topics.items():   # each topic at its rate, events at most
            if topic in EVENT_RATES_HZ:
                assert info.count <= rates[topic] * duration_s + 2, topic
            else:
                assert abs(info.count - rates[topic] * duration_s) <= 1 + 0.01 * info.count
    for topic, found in sizes.items():   # statuses vary with their text: the table bounds them
        if topic in EVENT_RATES_HZ:
            assert max(found) <= PAYLOAD_BYTES[topic], topic
        else:
            assert min(found) == max(found) == PAYLOAD_BYTES[topic], topic
    estimate = bag_bytes_per_s(flight, '', law) * duration_s
    actual = sum(p.stat().st_size for p in plain.glob('*.mcap'))
    assert 0.95 < actual / estimate < 1.05, (actual, estimate)
    for compression in ('zstd', 'lz4'):   # the check's margin covers this flight's ratio
        packed = _rewrite(plain, tmp_path / compression, compression=compression)
        size = sum(p.stat().st_size for p in packed.glob('*.mcap'))
        assert size < SPACE_MARGIN * estimate * COMPRESSED_FRACTION[compression], compression


# -- a small disk ------------------------------------------------------------------------------

@pytest.fixture
def small_disk(tmp_path):
    """Mount a 2 MB tmpfs for the test (root only); unmount it whatever happens."""
    if os.geteuid() != 0:
        pytest.skip('mounting a tmpfs needs root')
    mount = tmp_path / 'disk'
    mount.mkdir()
    subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=2m', 'tmpfs', str(mount)], check=True)
    try:
        yield mount
    finally:
        if subprocess.run(['umount', str(mount)]).returncode:
            subprocess.run(['umount', '-l', str(mount)], check=True)


def _fly(capfd, *argv):
    rc = main(['fly', '--controller', 'masmc', *argv])
    return rc, capfd.readouterr().err


def _the_line(err):
    """Return the CLI's one error line (a composed flight logs its nodes' lines too)."""
    assert 'Traceback' not in err, err
    lines = [line for line in err.splitlines() if line.startswith('quad-ftc: error: ')]
    assert len(lines) == 1, err
    return lines[0]


def test_a_flight_the_disk_cannot_hold_is_refused_before_it_starts(small_disk, capfd,
                                                                   domain_id):
    rc, err = _fly(capfd, '--case', 'case3', '--out', str(small_disk / 'c3'), '--domain-id',
                   str(domain_id))
    assert rc == 2 and err.strip() == _the_line(err)
    assert 'needs about 71 MB' in err and '--no-space-check' in err
    assert '--compression zstd: about 16.3 MB' in err
    assert list(small_disk.iterdir()) == []   # nothing started, nothing written


@pytest.mark.parametrize('mode', ['--composed', 'one process per node'])
def test_a_full_disk_ends_the_flight_with_one_line(small_disk, tmp_path, capfd, domain_id,
                                                   mode):
    out = small_disk / 'big'
    rc, err = _fly(capfd, '--case', str(_case_file(tmp_path, BIG_CASE)), '--out', str(out),
                   '--domain-id', str(domain_id), '--no-space-check',
                   *([mode] if mode.startswith('--') else []))
    line = _the_line(err)
    assert rc == 2, err
    assert line.startswith(f'quad-ftc: error: recording failed: cannot write {out}/big_0.mcap'
                           ' (a message): No space left on device; kept '), line
    kept, span_s, where = KEPT.search(line).groups()
    assert where == str(out) and 0 < float(span_s) < BIG_CASE['duration_s']
    # What the line says was kept is what repair recovers: messages and simulated time.
    assert repair_bag(out, tmp_path / 'fixed') == int(kept)
    with open_bag(tmp_path / 'fixed') as bag:
        assert (bag.end_ns - bag.start_ns) / 1e9 == pytest.approx(float(span_s), abs=1e-3)
    if not mode.startswith('--'):   # the recorder said it, the other nodes stopped cleanly
        logs = Path(f'{out}.logs')
        assert line[len('quad-ftc: error: '):] in (logs / 'recorder.log').read_text()
        for log in logs.glob('*.log'):
            assert 'Traceback' not in log.read_text(), log.name


def test_a_bag_removed_mid_flight_ends_it_with_one_line(tmp_path, capfd, domain_id):
    out = tmp_path / 'gone'

    def remove_once_a_chunk_is_written():
        first = out / 'gone_0.mcap'
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            if first.exists() and first.stat().st_size > 800_000:   # one 768 KiB chunk
                shutil.rmtree(out)
                return
            time.sleep(0.01)
    watcher = threading.Thread(target=remove_once_a_chunk_is_written, daemon=True)
    watcher.start()
    rc, err = _fly(capfd, '--case', str(_case_file(tmp_path, BIG_CASE)), '--out', str(out),
                   '--domain-id', str(domain_id), '--composed')
    watcher.join(timeout=1)
    assert rc == 2
    assert _the_line(err) == (f'quad-ftc: error: recording failed: cannot write '
                              f'{out}/gone_0.mcap (a message): the bag file was removed while '
                              'recording; nothing was kept')


def test_a_disk_full_before_the_start_ends_the_flight_with_one_line(
        small_disk, tmp_path, capfd, domain_id):
    with open(small_disk / 'filler', 'wb', buffering=0) as filler:   # to the last byte
        with pytest.raises(OSError, match='No space left'):
            while True:
                filler.write(b'\0' * 4096)
    out = small_disk / 'late'
    rc, err = _fly(capfd, '--case', str(_case_file(tmp_path, CASE)), '--out', str(out),
                   '--domain-id', str(domain_id), '--no-space-check', '--composed')
    assert rc == 2
    assert _the_line(err).startswith(f'quad-ftc: error: recording failed: cannot write {out}/'
                                     'late_0.mcap (start): No space left on device; nothing '
                                     'was kept')
    assert not out.exists()   # no empty bag left behind to trip the next run
