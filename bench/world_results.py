"""The results table in a realistic world: cases 1-6, every law, the ideal world and seeds.

Flies every case with every law in the ideal world once (it has no noise) and in a world
(default px4_sitl) with seeds 1..N, offline (`quad-ftc sim`'s code: the compiled kernel for
NASMC and MASMC, the tick loop for active_ftc), and prints the README's table: per case and
law, the case's key metric in the ideal world and its median [min, max] over the seeds in
the world, with the outcome counts; then the README's compact table (a row per law, a
column per case: the ideal world's metric, the world's median and how many seeds kept
control). Also the sim speed of the world against the ideal one,
measured in the same process (the figure issue 22 asks for: at least 0.7x).

Run: .venv/bin/python bench/world_results.py [--world px4_sitl] [--seeds 10] [--json FILE]
"""

import argparse
from collections import Counter
from dataclasses import replace
import json
import statistics
import time

from bench_offline import machine
from quad_ftc.core.model.vehicle import load_vehicle
from quad_ftc.core.score.metrics import LOSS_OUTCOMES, scorecard
from quad_ftc.core.sim.runner import run_case
from quad_ftc.core.sim.scenario import load_case, load_controller, load_flight
from quad_ftc.core.sim.world import load_world

CASES = ('case1', 'case2', 'case3', 'case4', 'case5', 'case6')
LAWS = ('nasmc', 'masmc', 'nasmc_robust', 'masmc_robust', 'active_ftc')
# The metric a case is about: the roll profile's error (cases 1-2), the position (3-6).
KEY_METRIC = {'case1': 'roll_rmse_post_fault_deg', 'case2': 'roll_rmse_post_fault_deg',
              'case3': 'position_rmse_m', 'case4': 'position_rmse_m',
              'case5': 'position_rmse_m', 'case6': 'position_rmse_m'}
UNIT = {'roll_rmse_post_fault_deg': '°', 'position_rmse_m': ' m'}
SHORT = {'recovered': 'rec', 'degraded': 'deg', 'lost_altitude': 'alt', 'lost_attitude': 'att',
         'crashed': 'crash', 'diverged': 'div', 'no_fault': 'ok'}


def _card(case, law, world, seed):
    vehicle, flight = load_vehicle(), load_flight()
    controller = load_controller(law)
    log, wall_s = run_case(case, controller, flight, vehicle, world=world, entropy=(seed,))
    card = scorecard(log, vehicle, case.name, law, wall_s, has_network=controller.uses_network)
    return card


def _format(value, unit):
    if value is None:
        return 'n/a'
    return f'{value:.3g}{unit}'


def _cell(cards, key):
    values = [c[key] for c in cards if c.get(key) is not None]
    counts = Counter(SHORT[c['outcome']] for c in cards)
    outcomes = ' '.join(f'{n} {name}' for name, n in counts.most_common())
    if not values:
        return f'n/a ({outcomes})'
    unit = UNIT[key]
    return (f'{_format(statistics.median(values), unit)} [{_format(min(values), unit)}, '
            f'{_format(max(values), unit)}] ({outcomes})')


def _kept(cards):
    return sum(c['outcome'] not in LOSS_OUTCOMES for c in cards)


def _readme_cell(ideal, cards, key):
    """Give the ideal world's metric · the world's median, and the seeds kept."""
    unit = UNIT[key]
    values = [c[key] for c in cards if c.get(key) is not None]
    world = _format(statistics.median(values), unit) if values else 'n/a'
    ideal_text = (_format(ideal.get(key), unit) if ideal['outcome'] not in LOSS_OUTCOMES
                  else SHORT[ideal['outcome']])
    return f'{ideal_text} · {world}, {_kept(cards)}/{len(cards)}'


def _speed(world, repeat=5):
    """Measure simulated s flown per wall s, ideal vs the world, best of ``repeat`` (MASMC).

    Case 2 (30 s). The paper's laws crash in px4_sitl (a flight cut short flatters its
    speed: the noise of the whole duration is drawn before the first tick), so the
    per-tick figure is taken in the world with ``noise_scale: 0``, which runs the same code
    and draws the same normals (scaled by 0) and flies the case to its end.
    """
    case = load_case('case2')
    silent = replace(world, noise_scale=0.0)
    figures = {}
    for name, w in (('ideal', None), ('world', silent), ('world_as_is', world)):
        _card(case, 'masmc', w, 1)   # warm-up: numba's cache
        cards = [_card(case, 'masmc', w, seed) for seed in range(1, repeat + 1)]
        figures[name] = max(c['sim_time_s'] / c['wall_time_s'] for c in cards)
        figures[name + '_flights_s'] = max(1.0 / c['wall_time_s'] for c in cards)
        figures[name + '_outcomes'] = dict(Counter(c['outcome'] for c in cards))
    return figures


def _print_speed(world):
    f = _speed(world)
    print('sim speed, case 2 MASMC, best of 5, run_case wall (kernel, log, world set-up):')
    print(f'  ideal: {f["ideal"]:.0f}x real time ({f["ideal_outcomes"]})')
    print(f'  {world.name}, noise_scale 0: {f["world"]:.0f}x ({f["world_outcomes"]}): '
          f'{f["world"] / f["ideal"]:.2f} of ideal')
    print(f'  {world.name}: {f["world_as_is_flights_s"]:.0f} flights/s against ideal\'s '
          f'{f["ideal_flights_s"]:.0f} ({f["world_as_is_outcomes"]}): '
          f'{f["world_as_is_flights_s"] / f["ideal_flights_s"]:.2f} of ideal')


def main():
    """Fly the table, print it and the speed figure."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--world', default='px4_sitl')
    parser.add_argument('--seeds', type=int, default=10)
    parser.add_argument('--json', help='write every scorecard here')
    parser.add_argument('--speed-only', action='store_true')
    args = parser.parse_args()
    world = load_world(args.world)
    print(f'machine: {machine()}')
    if args.speed_only:
        return _print_speed(world)
    start = time.perf_counter()
    rows, everything, compact = [], [], {}
    for case_name in CASES:
        case = load_case(case_name)
        key = KEY_METRIC[case_name]
        for law in LAWS:
            ideal = _card(case, law, None, 0)
            world_cards = [_card(case, law, world, seed) for seed in range(1, args.seeds + 1)]
            everything += [ideal] + world_cards
            compact[law, case_name] = _readme_cell(ideal, world_cards, key)
            rows.append(f'| {case_name} | {law} | {_format(ideal.get(key), UNIT[key])} '
                        f'({SHORT[ideal["outcome"]]}) | {_cell(world_cards, key)} |')
    print(f'{len(everything)} flights in {time.perf_counter() - start:.0f} s wall')
    print()
    print(f'| case | law | ideal | {world.name}, {args.seeds} seeds: median [min, max] '
          '(outcomes) |')
    print('|---|---|---|---|')
    print('\n'.join(rows))
    print()
    print(f'README: ideal · {world.name} median, seeds that kept control')
    print('| law | ' + ' | '.join(CASES) + ' |')
    print('|---|' + '---|' * len(CASES))
    for law in LAWS:
        print(f'| {law} | ' + ' | '.join(compact[law, c] for c in CASES) + ' |')
    print()
    _print_speed(world)
    if args.json:
        with open(args.json, 'w') as out:
            json.dump(everything, out, indent=1)


if __name__ == '__main__':
    main()
