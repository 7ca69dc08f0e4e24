"""The robust laws' figures (docs/results.md, "Robust laws"): hovers, cases 1-4, a fault's end.

Offline, through the compiled kernel (``quad-ftc sim``'s code). Three measurements:

- ``hover``: a fault-free hover at 1 m in px4_sitl (default 600 s, seeds 1..20) with
  nasmc_robust and masmc_robust: the outcome, Gamma_hat's largest value in each half of the
  flight (a plateau: the second half's is no larger than the first's by more than noise),
  the largest |W_ik| at the end and the largest |W^T V| in each half.
- ``cases``: cases 1-4 with the paper's laws and the robust ones, in the ideal world and in
  px4_sitl (seeds 1..N): the key metric (post-fault roll RMSE for 1-2, position RMSE for 3-4,
  plus post-fault roll RMSE for all), median [min, max], and MASMC/NASMC ratios per seed.
- ``fault_end``: case 2 with its fault ending at ``--end-s`` (default 24 s): the largest
  |roll - roll_d| [deg] over the 6 s after the fault's end, each law, ideal and px4_sitl.

Run: .venv/bin/python bench/robust_laws.py hover [--duration-s 600] [--seeds 20]
     .venv/bin/python bench/robust_laws.py cases [--seeds 5]
     .venv/bin/python bench/robust_laws.py fault_end [--seeds 5]
"""

import argparse
import os
import statistics
import time

from bench_offline import machine
import numpy as np
from quad_ftc.core.config.parse import load_yaml_mapping
from quad_ftc.core.model.dynamics import ROLL
from quad_ftc.core.model.vehicle import load_vehicle
from quad_ftc.core.score.metrics import scorecard
from quad_ftc.core.sim import flight_kernel
from quad_ftc.core.sim.runner import run_case
from quad_ftc.core.sim.scenario import (case_from_mapping, config_dir, load_case,
                                        load_controller, load_flight)
from quad_ftc.core.sim.world import load_world

PAPER = ('nasmc', 'masmc')
ROBUST = ('nasmc_robust', 'masmc_robust')
RATIO_METRICS = ('roll_rmse_post_fault_deg', 'pitch_rmse_post_fault_deg')
KEY_METRIC = {'case1': 'roll_rmse_post_fault_deg', 'case2': 'roll_rmse_post_fault_deg',
              'case3': 'position_rmse_m', 'case4': 'position_rmse_m'}


def hover_case(duration_s):
    """Build a fault-free hover at (0, 0, 1) m for ``duration_s``."""
    return case_from_mapping({
        'name': 'hover', 'duration_s': duration_s,
        'reference': {'kind': 'waypoints', 'waypoints': [[0.0, 0.0, 0.0, 1.0]]},
        'initial_state': {'position_m': [0.0, 0.0, 1.0]}, 'faults': []}, '<hover>')


def fault_end_case(end_s):
    """Build case 2 with its fault (rotor 2, 50 % from 14 s) removed at ``end_s``."""
    data = load_yaml_mapping(config_dir() / 'cases' / 'case2.yaml')
    data['name'] = 'case2_end'
    data['faults'][0]['end_s'] = end_s
    return case_from_mapping(data, '<case2_end>')


class Flown:
    """Fly through the compiled kernel, keeping the law the kernel built (its weights)."""

    def __init__(self):
        self.vehicle, self.flight = load_vehicle(), load_flight()
        self.controllers = {}
        self.last = None
        build = flight_kernel.make_attitude_controller

        def keep(*args, **kwargs):
            self.last = build(*args, **kwargs)
            return self.last
        flight_kernel.make_attitude_controller = keep

    def fly(self, case, law, world, seed):
        """Return (FlightLog, scorecard, the law's final weights)."""
        controller = self.controllers.setdefault(law, load_controller(law))
        log, wall_s = run_case(case, controller, self.flight, self.vehicle, compiled=True,
                               world=world, entropy=(seed,))
        card = scorecard(log, self.vehicle, case.name, law, wall_s,
                         has_network=controller.uses_network)
        return log, card, self.last.smc.weights.copy()


def _stats(values, digits=3):
    values = [v for v in values if v is not None]
    if not values:
        return 'n/a'
    return (f'{statistics.median(values):.{digits}g} [{min(values):.{digits}g}, '
            f'{max(values):.{digits}g}]')


def hover(args, flown, world):
    """Print the fault-free hover table."""
    case = hover_case(args.duration_s)
    print(f'fault-free hover, {args.duration_s:g} s, {world.name}, seeds 1..{args.seeds}')
    print('| law | outcome | Gamma_hat max, 1st half | 2nd half | 2nd / 1st | max |W_ik| '
          'end | max |W^T V|, 1st half | 2nd half | rotor cmd std, 2nd half [N] | '
          'ticks at a clamp [%] |')
    print('|---|---|---|---|---|---|---|---|---|---|')
    thrust_max_n = flown.vehicle.rotor_thrust_max_n
    for law in ROBUST:
        rows = {'first': [], 'second': [], 'ratio': [], 'w': [], 'est1': [], 'est2': [],
                'spread': [], 'clamp': []}
        outcomes = []
        for seed in range(1, args.seeds + 1):
            log, card, weights = flown.fly(case, law, world, seed)
            outcomes.append(card['outcome'])
            n = len(log.t_s)
            gamma = log.switching_gain
            first, second = gamma[:n // 2].max(), gamma[n // 2:].max()
            rows['first'].append(float(first))
            rows['second'].append(float(second))
            rows['ratio'].append(float(second / first) if first > 0 else None)
            rows['w'].append(float(np.abs(weights).max()) if weights.size else 0.0)
            estimate = np.abs(log.fault_estimate)
            rows['est1'].append(float(estimate[:n // 2].max()))
            rows['est2'].append(float(estimate[n // 2:].max()))
            # Chattering: the spread of each rotor's command about its mean, and the share
            # of rotor-ticks at 0 or F_max.
            forces = log.rotor_force_cmd_n
            rows['spread'].append(float(forces[n // 2:].std(axis=0).max()))
            rows['clamp'].append(100.0 * float(np.mean((forces <= 0.0)
                                                       | (forces >= thrust_max_n))))
            if args.verbose:
                print(f'  {law} seed {seed}: {card["outcome"]} t {log.t_s[-1]:.1f} s, Gamma '
                      f'{first:.3g} / {second:.3g}, |W| {rows["w"][-1]:.3g}', flush=True)
        counts = ', '.join(f'{outcomes.count(o)} {o}' for o in sorted(set(outcomes)))
        print(f'| {law} | {counts} | {_stats(rows["first"])} | {_stats(rows["second"])} | '
              f'{_stats(rows["ratio"])} | {_stats(rows["w"])} | {_stats(rows["est1"])} | '
              f'{_stats(rows["est2"])} | {_stats(rows["spread"])} | '
              f'{_stats(rows["clamp"])} |', flush=True)


def cases(args, flown, world):
    """Print cases 1-4: the paper's laws and the robust ones, ideal and px4_sitl."""
    print(f'cases 1-4, ideal and {world.name} (seeds 1..{args.seeds}): '
          'median [min, max] (outcomes)')
    print('| case | law | ideal: key | ideal: roll RMSE post-fault [deg] | '
          f'{world.name}: key | {world.name}: roll RMSE post-fault [deg] | outcomes |')
    print('|---|---|---|---|---|---|---|')
    ratios = {}
    for name in ('case1', 'case2', 'case3', 'case4'):
        case = load_case(name)
        key = KEY_METRIC[name]
        per_seed = {}
        for law in PAPER + ROBUST:
            _, ideal, _ = flown.fly(case, law, None, 0)
            cards = [flown.fly(case, law, world, seed)[1] for seed in range(1, args.seeds + 1)]
            per_seed[law] = cards
            outcomes = [c['outcome'] for c in cards]
            counts = ', '.join(f'{outcomes.count(o)} {o}' for o in sorted(set(outcomes)))
            print(f'| {name} | {law} | {ideal.get(key) or float("nan"):.4g} | '
                  f'{ideal.get("roll_rmse_post_fault_deg") or float("nan"):.4g} | '
                  f'{_stats([c.get(key) for c in cards], 4)} | '
                  f'{_stats([c.get("roll_rmse_post_fault_deg") for c in cards], 4)} | '
                  f'{counts} |', flush=True)
        for pair in (PAPER, ROBUST):
            for metric in RATIO_METRICS + (key,) * (key not in RATIO_METRICS):
                values = []
                for n_card, m_card in zip(per_seed[pair[0]], per_seed[pair[1]]):
                    n_v, m_v = n_card.get(metric), m_card.get(metric)
                    values.append(m_v / n_v if n_v and m_v is not None else None)
                ratios[(name, pair[1], metric)] = values
    print()
    print(f'MASMC / NASMC in {world.name}, per seed: median [min, max] (seeds where MASMC '
          'is better; n/a: a crash, no post-fault metric)')
    for (name, law, metric), values in ratios.items():
        flying = [v for v in values if v is not None]
        better = sum(v < 1.0 for v in flying)
        print(f'  {name} {law:>12} / {law.replace("masmc", "nasmc"):<12} {metric:<26}: '
              f'{_stats(flying)} ({better} of {len(values)})')


def fault_end(args, flown, world):
    """Print the roll peak after a fault's end, each law.

    Two kinds of peak: the error a law still held when the fault ended (NASMC carries a 50 %
    loss as a steady error), and the overshoot the other way as a learned estimate unlearns
    (MASMC's W^T V of the fault is wrong the instant the rotor is whole again).
    """
    case = fault_end_case(args.end_s)
    window_s = 6.0
    print(f'case 2, fault removed at {args.end_s:g} s: roll - roll_d [deg] over '
          f'[{args.end_s:g}, {args.end_s + window_s:g}] s: the largest |error|; the error '
          f'held over the 1 s before; the overshoot (largest error of the other sign)')
    print(f'| law | ideal: peak | held | overshoot | {world.name}, seeds 1..{args.seeds}: peak '
          '| held | overshoot |')
    print('|---|---|---|---|---|---|---|')

    def peaks(log):
        t = log.t_s
        error = np.degrees(log.state[:, ROLL] - log.attitude_ref_rad[:, 0])
        after = (t >= args.end_s) & (t <= args.end_s + window_s)
        before = (t >= args.end_s - 1.0) & (t < args.end_s)
        if not after.any():
            return None, None, None
        held = float(error[before].mean())
        overshoot = float(np.max(-np.sign(held) * error[after]))
        return float(np.abs(error[after]).max()), held, max(overshoot, 0.0)
    for law in PAPER + ROBUST:
        ideal = peaks(flown.fly(case, law, None, 0)[0])
        seeds = [peaks(flown.fly(case, law, world, seed)[0])
                 for seed in range(1, args.seeds + 1)]
        columns = [_stats([s[i] for s in seeds], 3) for i in range(3)]
        print(f'| {law} | {ideal[0]:.3g} | {ideal[1]:.3g} | {ideal[2]:.3g} | '
              f'{" | ".join(columns)} |', flush=True)


def main():
    """Run one measurement and print its table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('what', choices=('hover', 'cases', 'fault_end'))
    parser.add_argument('--world', default='px4_sitl')
    parser.add_argument('--seeds', type=int, default=None)
    parser.add_argument('--duration-s', type=float, default=600.0)
    parser.add_argument('--end-s', type=float, default=24.0)
    parser.add_argument('--verbose', action='store_true')
    args = parser.parse_args()
    if args.seeds is None:
        args.seeds = 20 if args.what == 'hover' else 5
    print(f'machine: {machine()}; load average {os.getloadavg()[0]:.2f}')
    start = time.perf_counter()
    {'hover': hover, 'cases': cases, 'fault_end': fault_end}[args.what](
        args, Flown(), load_world(args.world))
    print(f'{time.perf_counter() - start:.0f} s wall')


if __name__ == '__main__':
    main()
