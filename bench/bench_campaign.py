"""Campaign speed: one compiled flight, a campaign on every core, and its memory.

    .venv/bin/python bench/bench_campaign.py [--flights N]

Prints:
- ``quad-ftc sim`` of case 3 with MASMC (100 s): the compiled flight kernel plus the
  scorecard, best of 5, as a real-time factor and per tick, against the tick-by-tick
  ClosedLoop in the same process (the ratio is what a noisy machine cannot blur);
- where a tick goes: the kernel with NASMC (no network) against MASMC (21 exp a tick), the
  scorecard, and the per-row overhead of building the scenario;
- active_ftc on the rigid body (case 6, a rotor lost at 30 s) against MASMC on the paper's
  plant (case 3, the same waypoints), both compiled, in this process (issue 25: >= 0.5x);
- the severity campaign (504 flights of 30 s), the mismatch campaign (336), severity
  with four inertia draws per point (2016) and rotor_loss (88 flights of 20 s: MASMC and
  active_ftc on the rigid body) on 1 and on 2 local workers: simulated drone-seconds per
  wall second, beside the floor: the same flights' kernel calls alone, back to back on one
  core in this process (no building, scoring or writing; the best of a pass before the
  runs and one before each warm run), times the workers (issue 25:
  severity >= 0.8 of two cores' floor, rotor_loss >= 2000 drone-s/s on 2 workers);
- px4_sitl_seeds (60 flights of cases 1-2 in the px4_sitl world) against the same rows in
  the ideal world, in this process, row by row, each row's best of 3 in each world
  (bench/world_speed.py's ``campaign_speed``): flights per second and flown drone-seconds
  per second (a crashed flight ends early, so both are given);
- the runner's RSS before and after a campaign of ``--flights`` short flights (rows only,
  no flight logs kept).
"""

import argparse
import os
from pathlib import Path
import resource
import sys
import tempfile
import time

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from quad_ftc.campaign.run import (LocalWorkers, run_batch, run_campaign,  # noqa: E402
                                   warm_up)
from quad_ftc.campaign.spec import campaign_from_mapping, load_campaign  # noqa: E402
from quad_ftc.core.model.vehicle import load_vehicle  # noqa: E402
from quad_ftc.core.score.metrics import scorecard  # noqa: E402
from quad_ftc.core.sim.runner import run_case  # noqa: E402
from quad_ftc.core.sim.scenario import load_case, load_controller, load_flight  # noqa: E402
import yaml  # noqa: E402


def _best(function, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return min(times), sorted(times)[len(times) // 2]


def single_flight():
    vehicle, flight, case = load_vehicle(), load_flight(), load_case('case3')
    ticks = round(case.duration_s * flight.attitude_rate_hz)
    print(f'case 3, 100 s, {ticks} ticks, default rates; best / median of 5')
    laws = ('nasmc', 'masmc')
    controllers = {law: load_controller(law) for law in laws}
    for controller in controllers.values():
        run_case(case, controller, flight, vehicle)   # compile or load the kernels
    # The kernels interleaved, law after law: both see the same minutes (measured one law
    # after the other, the first read 50 % slower at the start of a run, once).
    kernel = {law: float('inf') for law in laws}
    for _ in range(5):
        for law, controller in controllers.items():
            _, wall_s = run_case(case, controller, flight, vehicle)
            kernel[law] = min(kernel[law], wall_s)
    for law, controller in controllers.items():
        log = run_case(case, controller, flight, vehicle)[0]

        def flown(compiled=True):
            log, _ = run_case(case, controller, flight, vehicle, compiled=compiled)
            scorecard(log, vehicle, case.name, law)

        best, median = _best(flown, 5)
        card, _ = _best(lambda: scorecard(log, vehicle, case.name, law), 5)
        ticked, _ = _best(lambda: flown(False), 1)
        print(f'  {law}: sim {case.duration_s / best:.0f}x / {case.duration_s / median:.0f}x '
              f'real time ({best * 1e3:.1f} ms); kernel {kernel[law] / ticks * 1e6:.3f} us a '
              f'tick, scorecard {card / ticks * 1e6:.3f} us a tick; tick by tick (ClosedLoop) '
              f'{ticked * 1e3:.0f} ms: the kernel is {ticked / best:.0f}x faster')
    print(f'  the RBF network (MASMC - NASMC): '
          f'{(kernel["masmc"] - kernel["nasmc"]) / ticks * 1e6:.3f} us a tick')


def law_speed():
    """active_ftc on the rigid body against MASMC on the paper's plant, per tick."""
    vehicle, flight = load_vehicle(), load_flight()
    flights = {'masmc, paper plant (case 3)': (load_case('case3'), load_controller('masmc')),
               'active_ftc, rigid body (case 6)': (load_case('case6'),
                                                   load_controller('active_ftc'))}
    best = {}
    for label, (case, controller) in flights.items():
        run_case(case, controller, flight, vehicle)   # compile or load the kernels
    for _ in range(5):   # interleaved: both see the same minutes
        for label, (case, controller) in flights.items():
            _, wall_s = run_case(case, controller, flight, vehicle)
            best[label] = min(best.get(label, wall_s), wall_s)
    ticks = round(100.0 * flight.attitude_rate_hz)
    for label, wall_s in best.items():
        print(f'  {label}: {wall_s * 1e3:.0f} ms a 100 s flight, {wall_s / ticks * 1e6:.2f} us '
              f'a tick, {100.0 / wall_s:.0f}x real time')
    paper, rigid = best.values()
    print(f'  active_ftc on the rigid body at {paper / rigid:.2f}x the speed of MASMC on the '
          "paper's plant (best of 5, interleaved)")


def kernel_floor(campaign, repeats=2):
    """Drone-s per second of ``campaign``'s flights, their kernel calls alone, on one core.

    Every row is built first (out of the clock); each flight is then flown by ``run_case``
    (the compiled kernel), whose own wall time excludes numba's loads: the fused loop's
    floor, with nothing of a campaign around it (no scoring, no table, no process).
    """
    built = [campaign.build(row) for row in range(len(campaign))]
    best = float('inf')
    flown = 0.0
    for _ in range(repeats):
        total = flown = 0.0
        for scenario, case, controller, flight, vehicle, world in built:
            log, wall_s = run_case(case, controller, flight, vehicle, world=world,
                                   entropy=None if world is None else scenario.entropy)
            total += wall_s
            flown += len(log) / flight.attitude_rate_hz
        best = min(best, total)
    return flown / best, flown


def campaign_speed():
    campaign = load_campaign('severity')
    seconds = campaign.simulated_seconds()
    rows = list(range(0, len(campaign), 4))
    run_batch(campaign, rows[:2])
    start = time.perf_counter()
    run_batch(campaign, rows)
    in_process = time.perf_counter() - start
    print(f'severity: in this process, {len(rows)} rows: '
          f'{seconds * len(rows) / len(campaign) / in_process:.0f} drone-s per wall s')
    # A larger campaign amortises the workers' start-up (each loads numba's cached kernels):
    # severity with four draws of the plant's inertia per grid point.
    spec = yaml.safe_load((ROOT / 'config' / 'campaigns' / 'severity.yaml').read_text())
    spec.update(name='severity_x4', samples=4,
                random={'case.inertia_scale': {'uniform': [0.95, 1.05]}})
    for campaign in (load_campaign('severity'), load_campaign('mismatch'),
                     campaign_from_mapping(spec, '<severity x4>'), load_campaign('rotor_loss')):
        seconds = campaign.simulated_seconds()
        warm_up(campaign)
        # The floor is flown again before each warm run and its best taken, as the runs'
        # best is: this machine's speed drifts by 20 % within minutes, and a floor measured
        # once, minutes from the runs, made their share 0.7 or 1.1 (the same code).
        floors = []
        floor, flown = kernel_floor(campaign)
        floors.append(floor)
        results = []
        with LocalWorkers(2) as pool:
            for workers, how in ((1, 'this process'), (2, 'started for the run'),
                                 (2, 'warm: started and run once before the clock, best '
                                     'of 3, each after a floor pass')):
                with tempfile.TemporaryDirectory() as tmp:
                    warm = how.startswith('warm')
                    if warm:
                        run_campaign(campaign, Path(tmp) / 'first', pool=pool)
                    wall = float('inf')
                    for repeat in range(3 if warm else 1):
                        if warm:
                            floors.append(kernel_floor(campaign, repeats=1)[0])
                        start = time.perf_counter()
                        table = run_campaign(campaign, Path(tmp) / f'out{repeat}',
                                             workers=workers, pool=pool if warm else None)
                        wall = min(wall, time.perf_counter() - start)
                # A row's own wall time (numba's loads left out): the slowest against the
                # median says what a worker's first flight still pays (issue 25: <= 3x).
                rows_s = table.column('wall_time_s').to_numpy()
                results.append((workers, how, wall, rows_s.max() / np.median(rows_s)))
        floor = max(floors)
        print(f'{campaign.name}: {len(campaign)} flights, {seconds:.0f} drone-s ({flown:.0f} '
              f'flown: a crash ends a flight); floor {floor:.0f} flown drone-s per s a core '
              f'(best of {len(floors)} passes, {min(floors):.0f} the slowest), '
              f'{2 * floor:.0f} on two')
        for workers, how, wall, slowest in results:
            print(f'  {workers} worker{"s" if workers > 1 else ""} ({how}): {wall:.1f} s, '
                  f'{seconds / wall:.0f} drone-s per wall s, {flown / wall:.0f} flown: '
                  f'{flown / wall / (workers * floor):.2f} of {workers} '
                  f'core{"s" if workers > 1 else ""}\' floor; slowest row {slowest:.1f}x '
                  'the median')


def world_speed():
    """px4_sitl_seeds in px4_sitl against the ideal world: world_speed.py's figure, its way."""
    sys.path.insert(0, str(ROOT / 'bench'))
    from world_speed import campaign_speed
    campaign_speed(3)


def memory(flights):
    case = {'name': 'short', 'duration_s': 1.0,
            'reference': {'kind': 'roll_profile', 'position_m': [0.0, 0.0, 1.0],
                          'roll_steps_deg': [[0.0, 0.0]]},
            'initial_state': {'position_m': [0.0, 0.0, 1.0]},
            'faults': [{'rotor': 2, 'loss': 0.3, 'onset_s': 0.5}]}
    with tempfile.TemporaryDirectory() as tmp:
        case_file = Path(tmp) / 'short.yaml'
        case_file.write_text(yaml.safe_dump(case))
        campaign = campaign_from_mapping({
            'name': 'memory', 'base': {'case': str(case_file)}, 'controllers': ['masmc'],
            'samples': flights, 'random': {'case.faults[0].loss': {'uniform': [0.0, 0.6]}}},
            '<memory>')
        run_batch(campaign, [0])
        before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        start = time.perf_counter()
        run_campaign(campaign, Path(tmp) / 'out', workers=1)
        wall = time.perf_counter() - start
        after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(f'memory: {flights} flights in {wall:.1f} s; peak RSS {before / 1024:.0f} MiB before, '
          f'{after / 1024:.0f} MiB after')


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--flights', type=int, default=5000,
                        help='flights of the memory run (default 5000)')
    args = parser.parse_args()
    print(f'machine: {os.cpu_count()} cores; load average {os.getloadavg()[0]:.2f}')
    single_flight()
    print('laws side by side, 100 s flights, best of 5')
    law_speed()
    campaign_speed()
    world_speed()
    memory(args.flights)


if __name__ == '__main__':
    main()
