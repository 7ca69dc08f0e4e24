"""Offline runner speed: case 3 (100 simulated seconds), single-threaded, default rates.

Prints simulated seconds per wall second (best and median of several runs) for both
controllers, and the machine it ran on. Target (issue 2): at least 200x real time.
Run: make bench (or .venv/bin/python bench/bench_offline.py [--repeat N]).
"""

import argparse
import os
import platform
import statistics
import time

from quad_ftc.core.jit import JIT_ENABLED
from quad_ftc.core.model.vehicle import load_vehicle
from quad_ftc.core.sim.runner import run_case
from quad_ftc.core.sim.scenario import load_case, load_controller, load_flight


def machine():
    """Describe the CPU this ran on."""
    model = platform.processor() or 'unknown CPU'
    try:
        with open('/proc/cpuinfo') as cpuinfo:
            for line in cpuinfo:
                if line.startswith('model name'):
                    model = line.split(':', 1)[1].strip()
                    break
    except OSError:
        pass
    return f'{model}, {os.cpu_count()} cores, Python {platform.python_version()}'


def main():
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeat', type=int, default=5)
    parser.add_argument('--case', default='case3')
    args = parser.parse_args()
    vehicle, flight, case = load_vehicle(), load_flight(), load_case(args.case)
    print(f'machine: {machine()}; numba kernels: {"on" if JIT_ENABLED else "off"}')
    print(f'{case.name}: {case.duration_s:g} s simulated, physics {flight.physics_rate_hz:g} '
          f'Hz, attitude {flight.attitude_rate_hz:g} Hz, position {flight.position_rate_hz:g} Hz')
    for name in ('nasmc', 'masmc'):
        controller = load_controller(name)
        start = time.perf_counter()
        run_case(case, controller, flight, vehicle)   # warm-up: numba cache load or compile
        first_s = time.perf_counter() - start
        walls = [run_case(case, controller, flight, vehicle)[1] for _ in range(args.repeat)]
        factors = [case.duration_s / w for w in walls]
        print(f'{name}: {max(factors):7.1f}x real time best, {statistics.median(factors):7.1f}x '
              f'median of {args.repeat} (loop {min(walls) * 1e3:.0f} ms, '
              f'{min(walls) / (case.duration_s * flight.attitude_rate_hz) * 1e6:.2f} us/tick; '
              f'first run incl. set-up {first_s:.2f} s)')


if __name__ == '__main__':
    main()
