"""Bag storage: size and writing CPU per simulated second, and scoring time, per compression.

Takes the 100 s case-3 flight of bench_score.py (flown once, kept under bags/bench/), writes
its 230 100 messages again with chunk compression none, lz4 and zstd (and zstd split into
10 s files), as the recorder writes them (BagWriter.write_raw, 768 KiB chunks), and prints
for each: MB per simulated second, the writer's CPU time per simulated second (best of
--repeat), and ``quad-ftc score BAG`` wall time (best of --repeat, the bags taken in turn so
that each sees the same machine load). Run: .venv/bin/python bench/bench_storage.py
"""

import argparse
from pathlib import Path
import shutil
import subprocess
import sys
import time

from bench_offline import machine
from bench_score import BAG, make_bag
from quad_ftc.analysis.bag_log import read_flight
from quad_ftc.bag import BagWriter, open_bag, TopicSpec, validate_bag

LAYOUTS = {'none': {}, 'lz4': {'compression': 'lz4'}, 'zstd': {'compression': 'zstd'},
           'zstd, 10 s files': {'compression': 'zstd', 'max_file_duration_ns': 10 * 10**9}}


def write(records, specs, custom, out, options):
    """Write ``records`` into a new bag ``out``; return the CPU seconds it took."""
    shutil.rmtree(out, ignore_errors=True)
    start = time.process_time()
    with BagWriter(out, specs, metadata=custom, **options) as writer:
        for topic, log_time, pub_time, _, data in records:
            writer.write_raw(topic, log_time, data, pub_time)
    return time.process_time() - start


def main():
    """Write the bench bag in every layout and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeat', type=int, default=3)
    args = parser.parse_args()
    source = make_bag()
    with open_bag(source) as reader:
        records = list(reader.records())
        specs = [TopicSpec(t.name, t.msgtype, t.qos) for t in reader.topics.values()]
        custom, duration_s = dict(reader.custom_data), (reader.end_ns - reader.start_ns) / 1e9
    print(f'machine: {machine()}')
    print(f'bag: {source} ({len(records)} messages, {duration_s:.1f} s of flight)')
    bags, cpu = {}, {}
    for name, options in LAYOUTS.items():
        bags[name] = BAG.parent / f'storage_{name.split(",")[0]}{"_split" * ("," in name)}'
        cpu[name] = min(write(records, specs, custom, bags[name], options)
                        for _ in range(args.repeat))
        validate_bag(bags[name])
    del records
    installed = Path(sys.executable).with_name('quad-ftc')
    command = ([str(installed)] if installed.exists() else
               [sys.executable, '-m', 'quad_ftc.cli']) + ['score', '--json']
    score_s = {name: [] for name in LAYOUTS}
    read_s = {name: [] for name in LAYOUTS}
    for _ in range(args.repeat):   # in turn: every layout sees the same load
        for name, bag in bags.items():
            start = time.perf_counter()
            subprocess.run(command + [str(bag)], check=True, stdout=subprocess.DEVNULL)
            score_s[name].append(time.perf_counter() - start)
            start = time.perf_counter()
            read_flight(bag)
            read_s[name].append(time.perf_counter() - start)
    base = sum(p.stat().st_size for p in bags['none'].glob('*.mcap'))
    print(f'{"compression":<18} {"MB/sim s":>8} {"size":>6} {"write CPU/sim s":>15} '
          f'{"read_flight":>11} {"quad-ftc score":>14}')
    for name, bag in bags.items():
        size = sum(p.stat().st_size for p in bag.glob('*.mcap'))
        print(f'{name:<18} {size / duration_s / 1e6:>8.3f} {size / base:>6.2f} '
              f'{cpu[name] / duration_s * 1e3:>12.1f} ms {min(read_s[name]):>9.3f} s '
              f'{min(score_s[name]):>12.3f} s')


if __name__ == '__main__':
    main()
