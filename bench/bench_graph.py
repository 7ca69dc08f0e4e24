"""Node-graph speed: a case flown through the real processes with the recorder on.

Prints the real-time factor, the mean wall time per lockstep tick and each node's CPU time.
Default: case 3 (100 simulated seconds), MASMC. Target (issue 3): at least 5x real time.
Run: .venv/bin/python bench/bench_graph.py [--case case3] [--controller masmc] [--composed]
     [--world px4_sitl [--seed 1]]   (a world flight: its sensors, rotors, wind and topics)
"""

import argparse
import os
from pathlib import Path
import tempfile
import threading
import time

from quad_ftc.core.sim.build import tick_count
from quad_ftc.core.sim.scenario import load_case, load_controller, load_flight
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
    parser.add_argument('--world', default=None,
                        help='fly in this world (config/worlds/ name or path; default ideal)')
    parser.add_argument('--seed', type=int, default=None,
                        help="seed of the world's noise (default: the case's)")
    args = parser.parse_args()
    case, controller = load_case(args.case), load_controller(args.controller)
    ticks = tick_count(case, load_flight())
    cpu = {}        # node -> CPU [s] from tick 0 to the end (start-up excluded)
    at_start = {}   # node -> CPU [s] when tick 0 went out

    def sample_cpu(graph):
        # Sampled every 20 ms: plant_sim exits at the end, so its last sample stands for it.
        stop = threading.Event()
        log = graph.log_dir / 'plant_sim.log'

        def sample():
            while not stop.is_set():
                started = bool(at_start) or (log.exists() and 'starting the flight'
                                             in log.read_text(errors='replace'))
                for name, proc in list(graph.processes.items()):
                    try:
                        now_s = cpu_seconds(proc.pid)
                    except OSError:
                        continue
                    if started:
                        at_start.setdefault(name, now_s)
                        cpu[name] = now_s - at_start[name]
                stop.wait(0.02)

        thread = threading.Thread(target=sample, daemon=True)
        thread.start()

        def before_stop():
            stop.set()
            thread.join()
        graph.before_stop = before_stop

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / 'bag'
        plan = FlightPlan(Path(case.source).resolve(), Path(controller.source).resolve(),
                          default_flight_file(), out, world=args.world,
                          entropy=None if args.seed is None else (args.seed,))
        start = time.monotonic()
        stats = {'latency': ''}
        if args.composed:
            from quad_ftc.ros.composed import fly_composed
            wall_s = fly_composed(plan, domain_id=args.domain_id, stats=stats,
                                  progress=_CpuAtFirstTick(cpu))
        else:
            wall_s = fly(plan, domain_id=args.domain_id, on_start=sample_cpu)
        total_s = time.monotonic() - start
        plant_log = (Path(str(out) + '.logs') / 'plant_sim.log')
        if not args.composed and plant_log.exists():
            done = [line for line in plant_log.read_text().splitlines() if 'tick wall' in line]
            stats['latency'] = done[-1].split('; ', 1)[-1] if done else ''
    how = 'all nodes in one process' if args.composed else 'one process per node'
    world = f', world {args.world}' if args.world else ''
    print(f'{case.name} {controller.law}{world}: {case.duration_s:g} s simulated, {ticks} '
          f'ticks, recorder on, {how}')
    print(f'flight: {wall_s:.2f} s wall (incl. start-up), {case.duration_s / wall_s:.2f}x real '
          f'time, {wall_s / ticks * 1e6:.0f} us per tick; with shutdown and bag close '
          f'{total_s:.2f} s')
    if stats['latency']:
        print(f'per step: {stats["latency"]}')
    if cpu:
        print('CPU from tick 0 on: ' + ', '.join(f'{n} {s:.1f} s' for n, s in sorted(cpu.items()))
              + f'; total {sum(cpu.values()) / ticks * 1e6:.0f} us per tick')


class _CpuAtFirstTick:
    """A composed flight's progress hook: this process's CPU from tick 0 on, into ``cpu``."""

    enabled = True

    def __init__(self, cpu):
        self.cpu = cpu
        self.start_s = None

    def update(self, fraction):
        now_s = time.process_time()
        if self.start_s is None and fraction > 0:
            self.start_s = now_s
        if self.start_s is not None:
            self.cpu['composed'] = now_s - self.start_s


if __name__ == '__main__':
    main()
