"""The fault detector and active_ftc in px4_sitl: every figure of issue 23's targets, printed.

Flies through the offline tick loop (core/sim/runner.ClosedLoop, the compiled kernel's
reference, to the bit: it reads the detector's state every tick, whose total-loss rotor the
log does not keep), ``--workers`` processes (default 2):

* fault-free and partial-fault flights: ``--hovers`` hovers (case 5 without its fault,
  30 s) and cases 1-4 (their partial faults) x ``--seeds``: a false alarm is an alarm on a
  rotor before its fault's onset or on a rotor never faulted; a switch is any total-loss
  isolation (the switch to the reduced-attitude law);
* the partial losses of cases 2-4 (50 %): the estimate's mean over the 2 s before the next
  event, against 0.5;
* total losses: each rotor 1-4 at each of ``--onsets`` in case 5's hover, ``--loss-seeds``
  seeds, flown until 1 s after the onset: detection and isolation delay (the first tick the
  detector names a rotor at or near total loss, minus the onset) and whether it is the
  lost one;
* cases 5 and 6 with active_ftc x ``--survival-seeds``: survived (the whole case without
  the flight ending), altitude drop (the height at the onset minus the lowest after it),
  and the time after the onset from which the vehicle stays within 0.3 m of the reference
  point (until the next waypoint, or the end).

The nominal law is config/active_ftc.yaml's, MASMC with masmc_robust's bounded adaptation;
``--alpha2-zero``: the same with switching_adaptation_alpha2 = [0, 0, 0] (what the detector
was first measured with, before the robust MASMC).

Usage: .venv/bin/python bench/detector_px4_sitl.py [--quick] [--workers 2]
"""

import argparse
import dataclasses
from multiprocessing import Pool
import os
import time

import numpy as np

TICK_S = 0.002


def _controller(alpha2_zero):
    from quad_ftc.core.sim.scenario import load_controller
    controller = load_controller('active_ftc')
    if not alpha2_zero:
        return controller
    active = controller.active_ftc
    smc = dataclasses.replace(active.smc, alpha2=(0.0, 0.0, 0.0))
    return dataclasses.replace(controller, active_ftc=dataclasses.replace(active, smc=smc))


def fly(job):
    """Fly one job; return its figures (a dict)."""
    kind, case_name, seed, extra, controller, world_name = job
    from quad_ftc.core.model.faults import fault_from_mapping, FaultSchedule
    from quad_ftc.core.model.vehicle import load_vehicle
    from quad_ftc.core.sim.build import tick_count
    from quad_ftc.core.sim.runner import ClosedLoop
    from quad_ftc.core.sim.scenario import load_case, load_flight
    from quad_ftc.core.sim.world import load_world
    case = load_case(case_name)
    if kind == 'hover':
        case = dataclasses.replace(case, faults=FaultSchedule(()))
    elif kind == 'loss':
        rotor, onset_s = extra
        case = dataclasses.replace(case, duration_s=onset_s + 1.0, faults=FaultSchedule(
            [fault_from_mapping({'rotor': rotor, 'loss': 1.0, 'onset_s': onset_s}, '<bench>')]))
    faults = [(f.rotor, f.loss, f.onset_s) for f in case.faults.faults]
    loop = ClosedLoop(case, controller, load_flight(), load_vehicle(),
                      load_world(world_name), (seed,))
    n = tick_count(case, loop.flight)
    estimate = np.ones((n, 4))
    alarm = np.zeros((n, 4), dtype=bool)
    total = np.zeros(n, dtype=int)
    position = np.zeros((n, 3))
    reference = np.zeros((n, 3))
    detector = loop.detector.fault_detector
    ended = n
    for k in range(n):
        end = loop.step(k)
        estimate[k] = detector.estimate
        alarm[k] = detector.alarm != 0.0
        total[k] = detector.total_loss_rotor
        position[k] = loop.plant.state[0:3]
        reference[k] = loop.reference.position_m
        if end:
            ended = k + 1
            break
    t = np.arange(ended) * TICK_S
    out = {'kind': kind, 'case': case_name, 'seed': seed, 'extra': extra,
           'survived': ended == n, 'end_s': ended * TICK_S,
           'threshold': detector.alarm_loss, 'noise_sigma': detector.noise_sigma}
    onset = {r: o for r, _, o in faults}
    false_alarm = 0
    for i in range(4):
        rises = np.flatnonzero(np.diff(alarm[:ended, i].astype(int), prepend=0) > 0)
        limit = onset.get(i + 1, np.inf)
        false_alarm += int(np.sum(t[rises] < limit))
    out['false_alarms'] = false_alarm
    switched = np.flatnonzero(total[:ended])
    out['switch_s'] = float(t[switched[0]]) if len(switched) else None
    out['switch_rotor'] = int(total[switched[0]]) if len(switched) else 0
    # Partial losses: the mean estimate over the 2 s before the next event (or the end).
    events = sorted({o for _, _, o in faults} | {10.0, 25.0, 60.0} if case.duration_s > 50
                    else {o for _, _, o in faults})
    partial = []
    for rotor, loss, onset_s in faults:
        if loss >= 1.0:
            continue
        after = [e for e in events if e > onset_s] + [case.duration_s]
        stop = min(after[0], ended * TICK_S)
        window = (t >= stop - 2.0) & (t < stop) & (t > onset_s + 1.0)
        if window.any():
            partial.append((rotor, loss, float(np.mean(estimate[window, rotor - 1]))))
    out['partial'] = partial
    total_faults = [(r, o) for r, loss, o in faults if loss >= 1.0]
    if total_faults:
        rotor, onset_s = total_faults[0]
        out['lost_rotor'] = rotor
        out['delay_s'] = None if out['switch_s'] is None else out['switch_s'] - onset_s
        after = t >= onset_s
        k0 = int(round(onset_s / TICK_S))
        out['drop_m'] = float(position[min(k0, ended - 1), 2] - position[:ended][after, 2].min()) \
            if after.any() else None
        # Settled: from when on the vehicle stays within 0.3 m of the reference point, up to
        # the next reference change (or the end of the flight).
        # (A reference change: 5 cm from where it was at the onset; the eq. 34 filter
        # moves the reference a little on every tick.)
        moved = np.flatnonzero(np.linalg.norm(reference[k0:ended] - reference[min(k0, ended - 1)],
                                              axis=1) > 0.05)
        stop = k0 + moved[0] if len(moved) else ended
        # The drop of the loss itself: up to the next reference change (case 6: 60 s).
        out['loss_drop_m'] = (float(position[k0, 2] - position[k0:stop, 2].min())
                              if stop > k0 else None)
        error = np.linalg.norm(position[k0:stop] - reference[k0:stop], axis=1)
        outside = np.flatnonzero(error >= 0.3)
        out['settle_s'] = (0.0 if len(outside) == 0 else
                           (None if outside[-1] == len(error) - 1 else
                            (outside[-1] + 1) * TICK_S))
    return out


def _jobs(args):
    jobs = []
    controller, world = _controller(args.alpha2_zero), args.world   # read once
    for seed in range(args.hovers):
        jobs.append(('hover', 'case5', 1000 + seed, None, controller, world))
    for case in ('case1', 'case2', 'case3', 'case4'):
        for seed in range(args.seeds if case in ('case1', 'case2') else args.long_seeds):
            jobs.append(('fault', case, 2000 + seed, None, controller, world))
    for rotor in (1, 2, 3, 4):
        for onset in args.onsets:
            for seed in range(args.loss_seeds):
                jobs.append(('loss', 'case5', 3000 + seed, (rotor, onset), controller, world))
    for case in ('case5', 'case6'):
        for seed in range(args.survival_seeds if case == 'case5' else args.case6_seeds):
            jobs.append(('survive', case, 4000 + seed, None, controller, world))
    return jobs


def _percentiles(values):
    v = np.asarray([x for x in values if x is not None], dtype=float)
    if len(v) == 0:
        return 'none'
    return (f'median {np.median(v):.4g}, p95 {np.percentile(v, 95):.4g}, '
            f'max {v.max():.4g} (n = {len(v)})')


def report(results):
    """Print the figures against the targets."""
    clean = [r for r in results if r['kind'] in ('hover', 'fault')]
    print(f'alarm threshold {clean[0]["threshold"]:.4f} (noise sigma '
          f'{clean[0]["noise_sigma"]:.4f})' if clean else '')
    if clean:
        alarms = sum(r['false_alarms'] for r in clean)
        flagged = sum(1 for r in clean if r['false_alarms'])
        switches = sum(1 for r in clean if r['switch_s'] is not None)
        crashed = sum(1 for r in clean if not r['survived'])
        print(f'fault-free/partial flights: {len(clean)}; false alarms {alarms} in {flagged} '
              f'flights; switches {switches}; flights ended early {crashed}')
        for r in clean:
            if r['false_alarms'] or r['switch_s'] is not None or not r['survived']:
                print(f'  {r["case"]} seed {r["seed"]}: {r["false_alarms"]} false alarms, '
                      f'switch {r["switch_s"]}, ended {r["end_s"]:.3f} s')
        partial = [(r['case'], p) for r in clean for p in r['partial']]
        if partial:
            errors = [abs((1.0 - loss) - e) for _, (_, loss, e) in partial]
            print(f'partial losses: {len(partial)} estimates, |error| {_percentiles(errors)}; '
                  f'within 0.05: {sum(e <= 0.05 for e in errors)}/{len(errors)}')
            for case in sorted({c for c, _ in partial}):
                rows = [p for c, p in partial if c == case]
                for rotor in sorted({p[0] for p in rows}):
                    es = [p[2] for p in rows if p[0] == rotor]
                    print(f'  {case} rotor {rotor}: estimate mean {np.mean(es):.4f} '
                          f'[{min(es):.4f}, {max(es):.4f}] (true {1 - rows[0][1]:.2f})')
    losses = [r for r in results if r['kind'] == 'loss']
    if losses:
        right = sum(1 for r in losses if r['switch_rotor'] == r['lost_rotor'])
        missed = sum(1 for r in losses if r['switch_s'] is None)
        early = sum(1 for r in losses if r['delay_s'] is not None and r['delay_s'] < 0)
        print(f'total losses: {len(losses)}; detection+isolation delay [s] '
              f'{_percentiles([r["delay_s"] for r in losses])}; right rotor {right}/'
              f'{len(losses)}; missed {missed}; before the onset {early}')
    for case in ('case5', 'case6'):
        rows = [r for r in results if r['kind'] == 'survive' and r['case'] == case]
        if not rows:
            continue
        alive = sum(r['survived'] for r in rows)
        settled = [r['settle_s'] for r in rows if r['survived']]
        within = sum(1 for s in settled if s is not None and s <= 10.0)
        print(f'{case} active_ftc: survived {alive}/{len(rows)}; altitude drop after the loss '
              f'[m] {_percentiles([r["loss_drop_m"] for r in rows])}; over the rest of the '
              f'flight {_percentiles([r["drop_m"] for r in rows])}; detection delay [s] '
              f'{_percentiles([r["delay_s"] for r in rows])}; right rotor '
              f'{sum(r["switch_rotor"] == r["lost_rotor"] for r in rows)}/{len(rows)}; '
              f'within 0.3 m in <= 10 s {within}/{len(rows)} (settle [s] '
              f'{_percentiles(settled)})')
        for r in rows:
            if not r['survived']:
                print(f'  lost: {r["case"]} seed {r["seed"]} at {r["end_s"]:.3f} s')


def main():
    """Fly the jobs and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--world', default='px4_sitl')
    parser.add_argument('--workers', type=int, default=2)
    parser.add_argument('--hovers', type=int, default=100)
    parser.add_argument('--seeds', type=int, default=30, help='of each of cases 1-2')
    parser.add_argument('--long-seeds', type=int, default=20, help='of each of cases 3-4')
    parser.add_argument('--onsets', type=float, nargs='+', default=(5.0, 6.37, 8.111))
    parser.add_argument('--loss-seeds', type=int, default=10)
    parser.add_argument('--survival-seeds', type=int, default=100, help='of case 5')
    parser.add_argument('--case6-seeds', type=int, default=40)
    parser.add_argument('--alpha2-zero', action='store_true')
    parser.add_argument('--only', choices=('clean', 'loss', 'survive'), default=None)
    parser.add_argument('--quick', action='store_true', help='a few of each (a smoke run)')
    args = parser.parse_args()
    if args.quick:
        args.hovers, args.seeds, args.long_seeds = 2, 1, 1
        args.loss_seeds, args.survival_seeds, args.case6_seeds = 1, 2, 2
    jobs = _jobs(args)
    if args.only:
        kinds = {'clean': ('hover', 'fault'), 'loss': ('loss',), 'survive': ('survive',)}
        jobs = [j for j in jobs if j[0] in kinds[args.only]]
    start = time.perf_counter()
    with Pool(args.workers) as pool:
        results = pool.map(fly, jobs, chunksize=1)
    wall = time.perf_counter() - start
    nominal = ('MASMC, alpha2 = 0' if args.alpha2_zero
               else 'robust MASMC (config/active_ftc.yaml)')
    print(f'{len(jobs)} flights in {wall:.0f} s wall, {args.workers} workers, '
          f'load average {os.getloadavg()[0]:.1f}, world {args.world}, nominal {nominal}')
    report(results)


if __name__ == '__main__':
    main()
