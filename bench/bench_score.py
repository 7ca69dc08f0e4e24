"""Bag scoring speed: a real 100 s case-3 bag (MASMC) read and scored, in-process and as a command.

Flies case 3 once through the composed graph (every node in this process, discovery off, a
ROS_DOMAIN_ID of its own) and keeps the bag under bags/bench/ for later runs. Then times
(a) read_flight + scorecard in this process and (b) the whole ``quad-ftc score BAG`` command
(Python start-up included), best of several runs each, and the bare interpreter start-up.
Target (issue: scoring speed): the command scores this bag in at most 1 s.
Run: make bench (or .venv/bin/python bench/bench_score.py [--repeat N] [--refly]).
"""

import argparse
from pathlib import Path
import shutil
import subprocess
import sys
import time

from bench_offline import machine
from quad_ftc.analysis.bag_log import NEEDED, OPTIONAL, read_flight
from quad_ftc.bag import BagError, validate_bag
from quad_ftc.core.config.paths import config_dir
from quad_ftc.core.model.vehicle import load_vehicle
from quad_ftc.core.score.metrics import scorecard
from quad_ftc.core.sim.scenario import load_case

BAG = Path(__file__).resolve().parent.parent / 'bags' / 'bench' / 'case3_masmc'


def make_bag(refly=False):
    """Return the cached case-3 bag, flying it first when it is missing or invalid."""
    if BAG.exists() and not refly:
        try:
            validate_bag(BAG)
            return BAG
        except BagError as exc:
            print(f'cached bag unusable ({exc}): flying it again')
    shutil.rmtree(BAG, ignore_errors=True)
    shutil.rmtree(Path(str(BAG) + '.logs'), ignore_errors=True)
    BAG.parent.mkdir(parents=True, exist_ok=True)
    # Imported here: rclpy is only needed to make the bag, not to score it.
    from quad_ftc.launcher import claim_domain_id, default_flight_file, FlightPlan
    from quad_ftc.ros.composed import fly_composed
    case = load_case('case3')
    plan = FlightPlan(Path(case.source).resolve(), config_dir() / 'masmc.yaml',
                      default_flight_file(), BAG)
    domain, lock = claim_domain_id(20, 89)
    try:
        print(f'flying {case.name} ({case.duration_s:g} s) to {BAG} ...', flush=True)
        wall_s = fly_composed(plan, domain_id=domain, timeout_s=1800, discovery_range='OFF')
    finally:
        lock.close()
    print(f'flown in {wall_s:.1f} s')
    validate_bag(BAG)
    return BAG


def best_of(repeat, run):
    """Smallest wall time [s] of ``repeat`` calls of ``run``."""
    walls = []
    for _ in range(repeat):
        start = time.perf_counter()
        run()
        walls.append(time.perf_counter() - start)
    return min(walls)


def main():
    """Make or reuse the bag, time the scorer and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeat', type=int, default=5)
    parser.add_argument('--refly', action='store_true', help='fly the bag again')
    args = parser.parse_args()
    bag = make_bag(args.refly)
    info = validate_bag(bag)
    size_mb = sum(p.stat().st_size for p in bag.glob('*.mcap')) / 1e6
    read = sum(n for t, n in info['topics'].items() if t in NEEDED + OPTIONAL)
    vehicle = load_vehicle()
    print(f'machine: {machine()}')
    print(f'bag: {bag} ({info["messages"]} messages, {size_mb:.1f} MB, {info["chunks"]} '
          f'chunks; {read} messages on the {len(NEEDED + OPTIONAL)} topics scored)')

    ticks = []

    def in_process():
        flight = read_flight(bag)
        scorecard(flight.log, vehicle, flight.case_name, flight.controller_name,
                  has_network=flight.has_network)
        ticks[:] = [len(flight.log)]

    in_process()   # warm the page cache
    wall_s = best_of(args.repeat, in_process)
    print(f'read_flight + scorecard: {wall_s:.3f} s best of {args.repeat} '
          f'({read / wall_s:,.0f} messages/s, {size_mb / wall_s:.0f} MB/s, {ticks[0]} ticks)')

    command = Path(sys.executable).with_name('quad-ftc')
    argv = ([str(command)] if command.exists() else
            [sys.executable, '-m', 'quad_ftc.cli']) + ['score', str(bag), '--json']

    def run(cmd):
        return lambda: subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)

    cmd_s = best_of(args.repeat, run(argv))
    bare_s = best_of(args.repeat, run([sys.executable, '-c', 'pass']))
    # What the command imports before it reads the bag (the scorer's modules included).
    import_s = best_of(args.repeat, run([sys.executable, '-c', 'import quad_ftc.cli, '
                                         'quad_ftc.analysis.bag_log']))
    print(f'quad-ftc score (command, wall): {cmd_s:.3f} s best of {args.repeat} '
          f'({read / cmd_s:,.0f} messages/s); interpreter start {bare_s:.3f} s, imports '
          f'{import_s - bare_s:.3f} s, reading and scoring {cmd_s - import_s:.3f} s; '
          f'target 1 s: {"met" if cmd_s <= 1.0 else "NOT met"}')


if __name__ == '__main__':
    main()
