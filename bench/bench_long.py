"""Long flights in bounded memory: an hour of simulated flight, recorder on, split bags.

Flies case 3's scenario held for ``--duration`` simulated seconds (default 3600: its faults at
30 and 50 s, then the last waypoint held) through the graph, one process per node (or
``--composed``), lockstep (or ``--free-running``), the bag split every ``--max-bag-duration``
simulated seconds and compressed as asked. Every node's resident memory (RSS) is sampled as
the flight goes. Prints, per process: RSS once 5 % of the flight is flown (imports, compiled
kernels and DDS buffers settled), at the end and its peak; then the bag (files, size) and the
node logs' size.
Run: .venv/bin/python bench/bench_long.py [--duration 3600] [--composed] [--free-running]
     [--compression zstd] [--max-bag-duration 60] [--keep]
"""

import argparse
import os
from pathlib import Path
import shutil
import tempfile
import threading

from bench_offline import machine
import psutil
from quad_ftc.bag import validate_bag
from quad_ftc.core.config.paths import config_dir
from quad_ftc.launcher import claim_domain_id, default_flight_file, FlightPlan, fly
import yaml

BAGS = Path(__file__).resolve().parent.parent / 'bags' / 'bench'
SETTLED = 0.05   # the fraction of the flight after which the start RSS is taken


class Samples:
    """RSS of each process [bytes] against the flight's fraction, sampled every period."""

    def __init__(self, period_s=2.0):
        self.period_s, self.fraction, self.rows = period_s, 0.0, []
        self.enabled = True   # the launcher's progress protocol: update(fraction)
        self.processes = {}
        self._stop = threading.Event()

    def update(self, fraction):
        self.fraction = fraction

    def watch(self, processes):
        self.processes = {name: psutil.Process(pid) for name, pid in processes.items()}
        threading.Thread(target=self._run, daemon=True).start()

    def _run(self):
        while not self._stop.wait(self.period_s):
            self.sample()

    def sample(self):
        for name, proc in self.processes.items():
            try:
                self.rows.append((self.fraction, name, proc.memory_info().rss))
            except psutil.Error:
                pass

    def stop(self):
        self._stop.set()
        self.sample()

    def table(self):
        lines = [f'{"process":<22} {"RSS at 5 %":>11} {"at the end":>11} {"peak":>8} '
                 f'{"end - start":>11}']
        for name in self.processes:
            rows = [(f, rss) for f, n, rss in self.rows if n == name]
            settled = [rss for f, rss in rows if f >= SETTLED]
            if not settled:
                continue
            start, end, peak = settled[0], rows[-1][1], max(rss for _, rss in rows)
            lines.append(f'{name:<22} {start / 2**20:>8.1f} MiB {end / 2**20:>7.1f} MiB '
                         f'{peak / 2**20:>4.0f} MiB {(end - start) / 2**20:>+7.1f} MiB')
        return lines


def main():
    """Fly once and print the memory figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=3600.0, help='simulated seconds')
    parser.add_argument('--composed', action='store_true')
    parser.add_argument('--free-running', action='store_true')
    parser.add_argument('--real-time-factor', type=float, default=1.0)
    parser.add_argument('--compression', default='zstd', choices=('', 'zstd', 'lz4'))
    parser.add_argument('--max-bag-duration', type=float, default=60.0)
    parser.add_argument('--keep', action='store_true', help='keep the bag under bags/bench/')
    args = parser.parse_args()
    case = yaml.safe_load((config_dir() / 'cases' / 'case3.yaml').read_text())
    case.update(name='case3_long', duration_s=args.duration)
    out = BAGS / f'long_{int(args.duration)}s_{"composed" if args.composed else "nodes"}'
    shutil.rmtree(out, ignore_errors=True)
    shutil.rmtree(f'{out}.logs', ignore_errors=True)
    BAGS.mkdir(parents=True, exist_ok=True)
    samples = Samples()
    with tempfile.TemporaryDirectory() as tmp:
        case_file = Path(tmp) / 'case3_long.yaml'
        case_file.write_text(yaml.safe_dump(case))
        recorder = ['-p', f'max_bag_duration_s:={args.max_bag_duration}']
        if args.compression:
            recorder += ['-p', f'compression:={args.compression}']
        plan = FlightPlan(case_file, config_dir() / 'masmc.yaml', default_flight_file(), out,
                          lockstep=not args.free_running,
                          real_time_factor=args.real_time_factor, extra={'recorder': recorder})
        domain, lock = claim_domain_id(20, 89)
        print(f'machine: {machine()}')
        mode = 'composed' if args.composed else 'one process per node'
        clock = 'free-running' if args.free_running else 'lockstep'
        print(f'flying {args.duration:g} s ({mode}, {clock}, {args.compression or "uncompressed"}'
              f', a file every {args.max_bag_duration:g} s) to {out} ...', flush=True)
        try:
            if args.composed:
                from quad_ftc.ros.composed import fly_composed
                samples.watch({'composed (every node)': os.getpid()})
                wall_s = fly_composed(plan, domain_id=domain, discovery_range='OFF',
                                      progress=samples)
            else:
                def on_start(graph):
                    samples.watch({name: p.pid for name, p in graph.processes.items()})
                    graph.before_stop = samples.stop
                wall_s = fly(plan, domain_id=domain, on_start=on_start, progress=samples)
        finally:
            samples.stop()
            lock.close()
    info = validate_bag(out)
    size = sum(p.stat().st_size for p in out.glob('*.mcap'))
    logs = Path(f'{out}.logs')
    log_bytes = sum(p.stat().st_size for p in logs.glob('*.log')) if logs.exists() else 0
    print(f'flown in {wall_s:.0f} s wall ({args.duration / wall_s:.2f}x real time)')
    print('\n'.join(samples.table()))
    print(f'bag: {info["messages"]} messages in {len(info["files"])} files, {size / 1e6:.0f} MB '
          f'({size / args.duration / 1e6:.3f} MB per simulated second); node logs: '
          f'{log_bytes / 1e3:.0f} kB')
    if not args.keep:
        shutil.rmtree(out, ignore_errors=True)


if __name__ == '__main__':
    main()
