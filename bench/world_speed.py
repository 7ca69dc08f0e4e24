"""World-flight speed against the ideal world's, same law, case and process (issue 22: >= 0.7x).

Two figures, each flown alternately (ideal, world, ideal, world, ...) so that both see the
same minute's load, best of ``--repeat``:

- ``run_case`` of case 2 (30 s) with MASMC: the compiled kernel, the log and the world's
  set-up and noise; the world is px4_sitl with ``noise_scale: 0`` (the same code and draws;
  px4_sitl as it is makes the paper's laws lose attitude within seconds, and a flight cut
  short flatters its speed), and px4_sitl as it is, as flights a second;
- the px4_sitl_seeds campaign's rows (60 flights, cases 1-2) in one process
  (``campaign.run.run_batch``), ideal world against px4_sitl, alternated row by row, as
  flights a second; and,
  beside them, the kernel's time a tick over the rows that kept their attitude in both
  worlds (a flight that loses it costs more a tick in any world: the world alone);
- where a world tick goes (``--parts``): the same flight per tick in worlds made of
  px4_sitl's parts, one at a time, beside a world of none of them but a one-tick command
  delay (what the world path costs by itself: its sensing, rings, rotor-speed plant, log).

Each is timed by the wall clock and by the process's CPU time: on a machine shared with other
jobs (this one's load average is printed) the CPU time is the steadier of the two.

Run: .venv/bin/python bench/world_speed.py [--repeat 7] [--parts]
"""

import argparse
from dataclasses import replace
import os
from pathlib import Path
import sys
import time

import numpy as np
from quad_ftc.campaign.run import run_batch
from quad_ftc.campaign.spec import campaign_from_mapping
from quad_ftc.core.model.vehicle import load_vehicle
from quad_ftc.core.score.metrics import LOSS_OUTCOMES
from quad_ftc.core.sim.runner import run_case
from quad_ftc.core.sim.scenario import load_case, load_controller, load_flight
from quad_ftc.core.sim.world import load_world
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_offline import machine  # noqa: E402,I100

ROOT = Path(__file__).resolve().parents[1]


def _timed(function):
    """Return (wall s, CPU s) of ``function()``."""
    wall, cpu = time.perf_counter(), time.process_time()
    function()
    return time.perf_counter() - wall, time.process_time() - cpu


def _best(runs, repeat):
    """Fly ``runs`` (name -> function) alternately ``repeat`` times: name -> (wall, CPU) best."""
    for function in runs.values():
        function()   # warm-up: numba's cache, the campaign's case files
    best = {name: [float('inf'), float('inf')] for name in runs}
    for _ in range(repeat):
        for name, function in runs.items():
            wall, cpu = _timed(function)
            best[name] = [min(best[name][0], wall), min(best[name][1], cpu)]
    return best


def kernel_speed(repeat):
    """Case 2 MASMC through run_case: ideal, px4_sitl with noise_scale 0, px4_sitl."""
    case, controller = load_case('case2'), load_controller('masmc')
    flight, vehicle = load_flight(), load_vehicle()
    world = load_world('px4_sitl')
    worlds = {'ideal': None, 'px4_sitl noise_scale 0': replace(world, noise_scale=0.0),
              'px4_sitl': world}
    runs = {name: (lambda w=w: run_case(case, controller, flight, vehicle, world=w,
                                        entropy=(1,)))
            for name, w in worlds.items()}
    best = _best(runs, repeat)
    ideal_wall, ideal_cpu = best['ideal']
    print(f'run_case, case 2 MASMC (30 s), best of {repeat}: ideal '
          f'{case.duration_s / ideal_wall:.0f}x real time (wall), '
          f'{case.duration_s / ideal_cpu:.0f}x (CPU)')
    for name in ('px4_sitl noise_scale 0', 'px4_sitl'):
        wall, cpu = best[name]
        print(f'  {name}: {ideal_wall / wall:.2f} of ideal (wall), {ideal_cpu / cpu:.2f} (CPU)'
              f'{"; flights end early: per flight" if name == "px4_sitl" else ""}')


def campaign_speed(repeat):
    """Fly the px4_sitl_seeds campaign's rows in one process, ideal world against px4_sitl.

    Row by row: each row flown in the ideal world and then in px4_sitl, ``repeat`` rounds,
    each row's best kept in each world. This machine's speed swings by up to 2x from one
    half-minute to the next; whole campaigns flown one after the other (the first version of
    this figure) let a slow spell fall on one world's runs and not the other's.
    """
    spec = yaml.safe_load((ROOT / 'config' / 'campaigns' / 'px4_sitl_seeds.yaml').read_text())
    campaigns = {name: campaign_from_mapping({**spec, 'world': name}, f'<{name}>')
                 for name in ('ideal', 'px4_sitl')}
    n = len(campaigns['ideal'])
    rate_hz = load_flight().attitude_rate_hz
    # world -> row -> [best wall s, best CPU s, outcome, best kernel s a tick]
    rows = {name: {} for name in campaigns}
    for campaign in campaigns.values():
        run_batch(campaign, [0])   # warm-up: numba's cache, the campaign's case files
    for _ in range(repeat):
        for k in range(n):
            for name, campaign in campaigns.items():
                wall, cpu = time.perf_counter(), time.process_time()
                [row] = run_batch(campaign, [k])
                wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
                s_a_tick = row['wall_time_s'] / (row['sim_time_s'] * rate_hz)
                best = rows[name].get(k, [wall, cpu, row['outcome'], s_a_tick, 0.0])
                rows[name][k] = [min(best[0], wall), min(best[1], cpu), row['outcome'],
                                 min(best[3], s_a_tick), row['sim_time_s']]
    total = {name: (sum(r[0] for r in rows[name].values()),
                    sum(r[1] for r in rows[name].values())) for name in rows}
    print(f'  px4_sitl_seeds rows (each row its best of {repeat}, worlds alternated row by row):')
    for name, (wall, cpu) in total.items():
        # A crashed flight ends early: flown drone-seconds a second beside flights a second.
        flown_s = sum(r[4] for r in rows[name].values())
        print(f'    {name}: {n / wall:.1f} flights/s (wall), {n / cpu:.1f} (CPU); '
              f'{flown_s / wall:.0f} flown drone-s per wall s ({flown_s:.0f} s flown)')
    print(f'  px4_sitl / ideal: {total["ideal"][0] / total["px4_sitl"][0]:.2f} (wall), '
          f'{total["ideal"][1] / total["px4_sitl"][1]:.2f} (CPU)')
    # A flight that loses attitude or crashes costs more a tick in any world (glibc's sincos
    # beyond 0.86 rad, exp where it is subnormal), and noise makes losses more frequent: the
    # rows' ratio counts that against the world. Beside it, the world alone: the kernel's time
    # a tick over the rows that kept their attitude to the end in both worlds.
    kept = [k for k in rows['ideal']
            if all(rows[name][k][2] not in LOSS_OUTCOMES for name in rows)]
    if kept:
        tick_ns = {name: 1e9 * float(np.median([rows[name][k][3] for k in kept]))
                   for name in rows}
        print(f'  the {len(kept)} rows kept in both worlds, median kernel time a tick (each '
              f'row its best of {repeat}): ideal {tick_ns["ideal"]:.0f} ns, px4_sitl '
              f'{tick_ns["px4_sitl"]:.0f} ns: {tick_ns["ideal"] / tick_ns["px4_sitl"]:.2f} '
              'of ideal')


def world_parts(repeat):
    """CPU ns a tick of case 2 MASMC in worlds of px4_sitl's parts (noise_scale 0), interleaved."""
    case, controller = load_case('case2'), load_controller('masmc')
    flight, vehicle = load_flight(), load_vehicle()
    full = replace(load_world('px4_sitl'), noise_scale=0.0)
    none = {'imu': None, 'wind': None, 'odometry': None, 'rotors': None}
    bare = replace(full, **none, command_delay_ticks=1)
    worlds = {'ideal': None,
              'the world path alone (a one-tick command delay)': bare,
              '+ rotor lag only': replace(full, **{**none, 'rotors': full.rotors}),
              '+ IMU only': replace(full, **{**none, 'imu': full.imu}),
              '+ wind and gusts only': replace(full, **{**none, 'wind': full.wind}),
              '+ odometry only (noise, delay)': replace(
                  full, **{**none, 'odometry': full.odometry}),
              'px4_sitl, noise_scale 0 (every part; the same draws)': full}
    best = {name: float('inf') for name in worlds}

    def per_tick(world):
        cpu = time.process_time()
        log, _ = run_case(case, controller, flight, vehicle, world=world, entropy=(1,))
        return (time.process_time() - cpu) / len(log)

    for world in worlds.values():
        per_tick(world)   # warm-up
    for _ in range(repeat):
        for name, world in worlds.items():
            best[name] = min(best[name], per_tick(world))
    ideal = best['ideal']
    print(f'where a world tick goes: case 2 MASMC, CPU per tick, best of {repeat}, interleaved')
    for name, seconds in best.items():
        print(f'  {name}: {seconds * 1e9:.0f} ns ({(seconds - ideal) * 1e9:+.0f}), '
              f'{ideal / seconds:.2f} of ideal')


def main():
    """Print both figures, with the machine and its load."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeat', type=int, default=7)
    parser.add_argument('--parts', action='store_true', help='also: where a world tick goes')
    args = parser.parse_args()
    print(f'machine: {machine()}; load average {os.getloadavg()[0]:.1f}')
    kernel_speed(args.repeat)
    campaign_speed(max(3, args.repeat // 2))
    if args.parts:
        world_parts(args.repeat)
    print(f'load average after: {os.getloadavg()[0]:.1f}')


if __name__ == '__main__':
    main()
