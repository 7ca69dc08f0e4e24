"""Node-graph speed: a case flown through the real processes with the recorder on.

Prints the real-time factor, the mean wall time per lockstep tick and each node's CPU time.
Default: case 3 (100 simulated seconds), MASMC. Target (issue 3): at least 5x real time.
Run: .venv/bin/python bench/bench_graph.py [--case case3] [--controller masmc] [--composed]
"""

import argparse
import os
from pathlib import Path
import tempfile
import time

from quad_ftc.core.runner import tick_count
from quad_ftc.core.scenario import load_case, load_controller, load_flight
from quad_ftc.launcher import default_flight_file, FlightPlan, fly

CLOCK_TICKS = os.sysconf('SC_CLK_TCK')


def cpu_seconds(pid):
    """User + system CPU of a live process [s]."""
    with open(f'/proc/{pid}/stat') as stat:
        fields = stat.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS


def main():
    """Fly once and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--case', default='case3')
    parser.add_argument('--controller', default='masmc')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS_DOMAIN_ID (default: a free one, claimed)')
    parser.add_argument('--composed', action='store_true',
                        help='every node in this one process instead of one process each')
    args = parser.parse_args()
    case, controller = load_case(args.case), load_controller(args.controller)
    ticks = tick_count(case, load_flight())
    cpu = {}

    def sample_cpu(graph):
        def before_stop():
            for name, proc in graph.processes.items():
                try:
                    cpu[name] = cpu_seconds(proc.pid)
                except OSError:
                    pass
        graph.before_stop = before_stop

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / 'bag'
        plan = FlightPlan(Path(case.source).resolve(), Path(controller.source).resolve(),
                          default_flight_file(), out)
        start = time.monotonic()
        stats = {'latency': ''}
        if args.composed:
            from quad_ftc.ros.composed import fly_composed
            wall_s = fly_composed(plan, domain_id=args.domain_id, stats=stats)
        else:
            wall_s = fly(plan, domain_id=args.domain_id, on_start=sample_cpu)
        total_s = time.monotonic() - start
        plant_log = (Path(str(out) + '.logs') / 'plant_sim.log')
        if not args.composed and plant_log.exists():
            done = [line for line in plant_log.read_text().splitlines() if 'tick wall' in line]
            stats['latency'] = done[-1].split('; ', 1)[-1] if done else ''
    how = 'all nodes in one process' if args.composed else 'one process per node'
    print(f'{case.name} {controller.law}: {case.duration_s:g} s simulated, {ticks} ticks, '
          f'recorder on, {how}')
    print(f'flight: {wall_s:.2f} s wall (incl. start-up), {case.duration_s / wall_s:.2f}x real '
          f'time, {wall_s / ticks * 1e6:.0f} us per tick; with shutdown and bag close '
          f'{total_s:.2f} s')
    if stats['latency']:
        print(f'per step: {stats["latency"]}')
    if cpu:
        print('CPU per node: ' + ', '.join(f'{n} {s:.1f} s' for n, s in sorted(cpu.items())))


if __name__ == '__main__':
    main()
