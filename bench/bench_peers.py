"""Peer simulators side by side: the same hover flight in crazyflow, RotorPy and quad-ftc.

    make bench-peers            # builds .venv-peers (crazyflow, rotorpy from PyPI), runs this
    .venv-peers/bin/python bench/bench_peers.py [--seconds 10] [--worlds 1,1024,8192] ...

The flight: hover at 1 m, at rest, no fault, no wind, no noise, ``--seconds`` long (RotorPy:
``--rotorpy-seconds``, it is slow). Each tool flies it its own way:

- crazyflow (JAX): ``crazyflow.sim.Sim`` with N worlds of one Crazyflie (cf21B_500, its
  first-principles dynamics), attitude control (its default) holding roll = pitch = yaw = 0
  and the collective thrust m g, the drone started at 1 m with its rotors at hover speed;
  its default integrator and rate (Euler at 500 Hz), then RK4 at 1 kHz (quad-ftc's plant
  rate and integrator). Stepped a simulated second a call (``Sim.step(freq)``, one XLA
  scan); float32, JAX's default;
- RotorPy: one Crazyflie (``Multirotor``, its default RK45 of scipy's ``solve_ivp`` over each
  100 Hz step) with its SE3 controller on a ``HoverTraj`` at 1 m, through
  ``Environment.run``;
- quad-ftc: the hover as a case (the paper's vehicle and MASMC, physics RK4 at 1 kHz,
  attitude 500 Hz, position 100 Hz); a campaign of ``--flights`` identical flights through
  ``run_campaign`` on ``--workers`` local workers (start-up, scorecards and the Parquet file
  included, as a user runs it), the same flights one after another in this process
  (``run_case``: the compiled flight kernel and its log), and one flight (best of 5); then
  at crazyflow's default, Euler at 500 Hz (the flight file's ``integrator`` and
  ``physics_rate_hz``): the campaign on warm workers (started and run once before the
  clock), the flights in this process, one flight.

Each row: simulated drone-seconds per wall second; integrator evaluations (calls of the
dynamics' derivative: RK4 4 a step, Euler 1, RotorPy's adaptive RK45 counted) per wall
second, over every world; the CPU seconds of this process and its finished children (JAX's
threads, the campaign's workers); the largest altitude error at the end (that each flew the
hover); the 1-minute load average before and after. JIT is warmed before timing: each
crazyflow Sim steps one simulated second first (XLA compiles the scan for that Sim), and
quad-ftc flies once (numba's cached kernels load). The campaign's workers each load numba's
cache themselves, inside the timing. crazyflow and RotorPy are imported only when their
rows run (the campaign's spawned workers import this file and need neither), and each tool
runs in a child interpreter of its own, which prints its rows for this one's table.
"""

import argparse
from importlib import metadata
import json
import math
import os
from pathlib import Path
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_offline import machine  # noqa: E402,I100

HOVER_ALTITUDE_M = 1.0


def _cpu_s():
    """CPU seconds of this process (every thread) and of its children that have ended."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def _live_cpu_s(pids):
    """CPU seconds of running processes ``pids`` so far (/proc: user and system time)."""
    ticks = 0
    for pid in pids:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
        ticks += int(fields[11]) + int(fields[12])   # utime, stime: fields 14 and 15
    return ticks / os.sysconf('SC_CLK_TCK')


class Row:
    """One measurement of the table."""

    def __init__(self, tool, run, worlds, integrator, dt_s):
        self.tool, self.run, self.worlds = tool, run, worlds
        self.integrator, self.dt_s = integrator, dt_s
        self.drone_s = self.wall_s = self.cpu_s = self.evaluations = math.nan
        self.altitude_error_m = math.nan
        self.load_before = self.load_after = math.nan
        self.note = ''

    def __enter__(self):
        self.load_before = os.getloadavg()[0]
        self._cpu = _cpu_s()
        self._wall = time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.wall_s = time.perf_counter() - self._wall
        self.cpu_s = _cpu_s() - self._cpu
        self.load_after = os.getloadavg()[0]
        return False


def _number(value, digits=0):
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return '-'
    if abs(value) >= 100 or digits == 0:
        return f'{value:,.0f}'.replace(',', ' ')
    return f'{value:.{digits}f}'


def table(rows):
    """Return the markdown table of ``rows`` (docs/speed.md takes it as printed)."""
    lines = ['| tool | run | worlds or flights | integrator, dt | drone-s | wall s | drone-s/s '
             '| integrator evals/s | CPU s | drone-s per CPU s | max abs(z - 1 m) at end '
             '| load before, after |',
             '|---|---|---|---|---|---|---|---|---|---|---|---|']
    for r in rows:
        if r.note and math.isnan(r.wall_s):
            lines.append(f'| {r.tool} | {r.run} | {r.worlds} | {r.integrator} | '
                         f'{r.note} | | | | | | | |')
            continue
        error = '-' if math.isnan(r.altitude_error_m) else f'{r.altitude_error_m:.1e} m'
        lines.append(
            f'| {r.tool} | {r.run} | {r.worlds} | {r.integrator}, {r.dt_s * 1e3:g} ms '
            f'| {_number(r.drone_s)} | {r.wall_s:.3g} | {_number(r.drone_s / r.wall_s, 1)} '
            f'| {_number(r.evaluations / r.wall_s)} | {r.cpu_s:.3g} '
            f'| {_number(r.drone_s / r.cpu_s if r.cpu_s > 0 else math.nan, 1)} | {error} '
            f'| {r.load_before:.1f}, {r.load_after:.1f} |')
    return '\n'.join(lines)


def _say(row):
    if math.isnan(row.wall_s):
        print(f'  {row.tool} {row.run}: {row.note}', flush=True)
    else:
        print(f'  {row.tool} {row.run}, {row.worlds} worlds: {row.drone_s:.0f} drone-s in '
              f'{row.wall_s:.2f} s = {row.drone_s / row.wall_s:.1f} drone-s/s '
              f'(load {row.load_before:.1f} -> {row.load_after:.1f})', flush=True)


# --- crazyflow ---------------------------------------------------------------------------

def crazyflow_rows(seconds, worlds, integrator, freq_hz):
    """Fly the hover in crazyflow's Sim for each number of worlds; a Row each."""
    try:
        import jax
        from crazyflow.control.transform import motor_force2rotor_vel
        from crazyflow.sim import Sim
        from crazyflow.sim.sim import load_dynamics_params
    except ImportError as error:
        row = Row('crazyflow', f'{integrator} {freq_hz} Hz', '-', integrator, 1 / freq_hz)
        row.note = f'not installed ({error.name}): make bench-peers'
        return [row]
    import jax.numpy as jnp
    evaluations_per_step = {'euler': 1, 'rk4': 4}[integrator]
    steps_per_call = freq_hz   # a simulated second a call: one compiled scan of freq steps
    calls = max(1, round(seconds))
    rows = []
    for n in worlds:
        sim = Sim(n_worlds=n, integrator=integrator, freq=freq_hz)
        params = load_dynamics_params(sim.dynamics, sim.drone)
        mass_kg = float(np.asarray(sim.data.params.mass).ravel()[0])
        gravity_m_s2 = -float(np.asarray(params['gravity_vec'])[2])
        hover_thrust_n = mass_kg * gravity_m_s2
        # Rotors at hover speed from the start: from rest they would spin up for a few tenths
        # of a second while the drone falls (the same hover as the other tools').
        hover_rpm = float(motor_force2rotor_vel(np.asarray(hover_thrust_n / 4),
                                                params['rpm2thrust']))
        states = sim.data.states
        sim.data = sim.data.replace(states=states.replace(
            pos=states.pos.at[..., 2].set(HOVER_ALTITUDE_M),
            rotor_vel=jnp.full_like(states.rotor_vel, hover_rpm)))
        sim.build_default_data()   # reset() returns to this hover
        command = jnp.zeros((n, 1, 4)).at[..., 3].set(hover_thrust_n)   # roll, pitch, yaw, N

        sim.reset()
        sim.attitude_control(command)
        sim.step(steps_per_call)   # warm-up: XLA compiles this Sim's scan
        jax.block_until_ready(sim.data)
        sim.reset()
        sim.attitude_control(command)
        row = Row('crazyflow', f'{integrator} {freq_hz} Hz, attitude control', n, integrator,
                  1 / freq_hz)
        with row:
            for _ in range(calls):
                sim.step(steps_per_call)
            jax.block_until_ready(sim.data)
        steps = calls * steps_per_call
        row.drone_s = n * steps / freq_hz
        row.evaluations = n * steps * evaluations_per_step
        row.altitude_error_m = float(np.max(np.abs(
            np.asarray(sim.data.states.pos[..., 2]) - HOVER_ALTITUDE_M)))
        _say(row)
        rows.append(row)
        del sim
    return rows


# --- RotorPy -----------------------------------------------------------------------------

def rotorpy_row(seconds):
    """Fly the hover in RotorPy: one Crazyflie, its SE3 controller, Environment.run."""
    try:
        from rotorpy.controllers.quadrotor_control import SE3Control
        from rotorpy.environments import Environment
        from rotorpy.trajectories.hover_traj import HoverTraj
        from rotorpy.vehicles.crazyflie_params import quad_params
        from rotorpy.vehicles.multirotor import Multirotor
    except ImportError as error:
        row = Row('RotorPy', 'SE3 control', 1, 'RK45 (adaptive)', 0.01)
        row.note = f'not installed ({error.name}): make bench-peers'
        return row
    sim_rate_hz = 100   # Environment's default
    position_m = np.array([0.0, 0.0, HOVER_ALTITUDE_M])

    def environment():
        initial_state = {'x': position_m.copy(), 'v': np.zeros(3),
                         'q': np.array([0.0, 0.0, 0.0, 1.0]), 'w': np.zeros(3),
                         'wind': np.zeros(3),
                         # The Multirotor's default initial rotor speed [rad/s] (about hover).
                         'rotor_speeds': np.full(4, 1788.53)}
        vehicle = Multirotor(quad_params, initial_state=initial_state)
        calls = {'derivative': 0, 'statedot': 0}
        derivative, statedot = vehicle._s_dot_fn, vehicle.statedot

        # Counted, not replaced: the same functions run. statedot (the IMU's accelerations,
        # one derivative a step) is not the integrator's, so its calls are subtracted.
        def counted_derivative(t, s, command):
            calls['derivative'] += 1
            return derivative(t, s, command)

        def counted_statedot(state, control, t_step):
            calls['statedot'] += 1
            return statedot(state, control, t_step)

        vehicle._s_dot_fn, vehicle.statedot = counted_derivative, counted_statedot
        env = Environment(vehicle=vehicle, controller=SE3Control(quad_params),
                          trajectory=HoverTraj(x0=position_m.copy()), sim_rate=sim_rate_hz)
        return env, calls

    env, _ = environment()
    env.run(t_final=0.1, terminate=False)   # warm-up: imports, scipy's first calls
    env, calls = environment()
    row = Row('RotorPy', 'SE3 control, Environment.run', 1, 'RK45 (adaptive)', 1 / sim_rate_hz)
    with row:
        result = env.run(t_final=seconds, terminate=False)
    row.drone_s = float(result['time'][-1])
    row.evaluations = calls['derivative'] - calls['statedot']
    row.altitude_error_m = abs(float(result['state']['x'][-1, 2]) - HOVER_ALTITUDE_M)
    _say(row)
    return row


# --- quad-ftc ----------------------------------------------------------------------------

def hover_case_mapping(seconds):
    """Return the hover as a quad-ftc case: 1 m, at rest, no roll steps, no fault."""
    return {'name': 'hover', 'description': 'hover at 1 m, no fault (bench_peers)',
            'duration_s': float(seconds),
            'reference': {'kind': 'roll_profile', 'position_m': [0.0, 0.0, HOVER_ALTITUDE_M],
                          'roll_steps_deg': [[0.0, 0.0]]},
            'initial_state': {'position_m': [0.0, 0.0, HOVER_ALTITUDE_M]},
            'faults': []}


# Derivative evaluations a plant step, by the flight file's integrator (core/model/integrate.py).
EVALUATIONS_PER_STEP = {'rk4': 4, 'euler': 1}


def _in_process_rows(case, controller, flight, vehicle, flights, law):
    """Fly ``flights`` hovers one after another here, then one (best of 5): two Rows."""
    from quad_ftc.core.model.dynamics import Z
    from quad_ftc.core.sim.runner import run_case

    rate = f'{flight.physics_rate_hz:g} Hz'
    integrator, dt_s = flight.integrator, 1 / flight.physics_rate_hz
    steps = round(case.duration_s * flight.physics_rate_hz)
    evaluations = steps * EVALUATIONS_PER_STEP[integrator]
    run_case(case, controller, flight, vehicle)   # warm-up: numba's cached kernels load
    row = Row('quad-ftc', f'{integrator} {rate}, the flights one after another in one process '
              f'(run_case, {law})', flights, integrator, dt_s)
    errors = []
    with row:
        for _ in range(flights):
            log, _ = run_case(case, controller, flight, vehicle)
            errors.append(abs(log.state[-1, Z] - HOVER_ALTITUDE_M))
    row.drone_s = flights * case.duration_s
    row.evaluations = flights * evaluations
    row.altitude_error_m = float(max(errors))
    _say(row)
    best = None
    for _ in range(5):
        one = Row('quad-ftc', f'{integrator} {rate}, one flight (run_case, {law}), best of 5', 1,
                  integrator, dt_s)
        with one:
            log, _ = run_case(case, controller, flight, vehicle)
        if best is None or one.wall_s < best.wall_s:
            best = one
    best.drone_s = case.duration_s
    best.evaluations = evaluations
    best.altitude_error_m = abs(float(log.state[-1, Z]) - HOVER_ALTITUDE_M)
    _say(best)
    return [row, best]


def _euler_flight_file(folder):
    """Write config/flight.yaml at crazyflow's default (Euler, 500 Hz) into ``folder``."""
    from quad_ftc.core.config.paths import config_dir

    parameters = yaml.safe_load((config_dir() / 'flight.yaml').read_text())
    section = parameters['/**']['ros__parameters']
    section['integrator'] = 'euler'
    section['physics_rate_hz'] = section['attitude_rate_hz']
    path = Path(folder) / 'flight_euler.yaml'
    path.write_text(yaml.safe_dump(parameters))
    return path


def quad_ftc_rows(seconds, flights, workers, law):
    """Fly the hover in quad-ftc: a campaign on workers, the same here, one flight.

    At the flight file's defaults (RK4 at 1 kHz), then at crazyflow's default (Euler at
    500 Hz: the flight file's ``integrator``, ``physics_rate_hz``): in-process, and as a
    campaign on warm workers (started and run once before the clock, as crazyflow's scan
    is compiled before its).
    """
    from dataclasses import replace

    from quad_ftc.campaign.run import LocalWorkers, run_campaign
    from quad_ftc.campaign.spec import campaign_from_mapping
    from quad_ftc.core.model.vehicle import load_vehicle
    from quad_ftc.core.sim.runner import run_case
    from quad_ftc.core.sim.scenario import case_from_mapping, load_controller, load_flight

    vehicle, flight = load_vehicle(), load_flight()
    case = case_from_mapping(hover_case_mapping(seconds), '<hover>')
    controller = load_controller(law)
    integrator, dt_s = flight.integrator, 1 / flight.physics_rate_hz
    steps = round(seconds * flight.physics_rate_hz)
    run_case(case, controller, flight, vehicle)   # warm-up: numba's cached kernels load
    rows = []

    with tempfile.TemporaryDirectory() as tmp:
        case_file = Path(tmp) / 'hover.yaml'
        case_file.write_text(yaml.safe_dump(hover_case_mapping(seconds)))

        def campaign(flight_file=''):
            # ``flights`` identical rows: a grid over the start's x, which the hover case does
            # not regulate (x, y free, as in cases 1-2), held at 0 m.
            return campaign_from_mapping({
                'name': 'peers_hover', 'base': {'case': str(case_file), 'flight': flight_file},
                'controllers': [law],
                'grid': {'case.initial_state.position_m[0]': {'values': [0.0] * flights}}},
                '<peers hover>')

        hover = campaign()
        row = Row('quad-ftc', f'{integrator} {flight.physics_rate_hz:g} Hz, campaign '
                  f'(run_campaign, {workers} workers, {law})', flights, integrator, dt_s)
        with row:
            run_campaign(hover, Path(tmp) / 'out', workers=workers)
        row.drone_s = float(hover.simulated_seconds())
        row.evaluations = flights * steps * EVALUATIONS_PER_STEP[integrator]
        _say(row)
        rows.append(row)

        euler_hover = campaign(str(_euler_flight_file(tmp)))
        euler_steps = round(seconds * flight.attitude_rate_hz)
        with LocalWorkers(workers) as pool:
            run_campaign(euler_hover, Path(tmp) / 'warm', pool=pool)   # before the clock
            row = Row('quad-ftc', f'euler {flight.attitude_rate_hz:g} Hz, campaign '
                      f'(run_campaign, {workers} warm workers, {law})', flights, 'euler',
                      1 / flight.attitude_rate_hz)
            pids = [process.pid for process in pool.context.processes]
            workers_cpu_s = _live_cpu_s(pids)
            with row:
                run_campaign(euler_hover, Path(tmp) / 'euler', pool=pool)
            row.cpu_s += _live_cpu_s(pids) - workers_cpu_s   # they have not ended: theirs
        row.drone_s = float(euler_hover.simulated_seconds())
        row.evaluations = flights * euler_steps * EVALUATIONS_PER_STEP['euler']
        _say(row)
        euler_row = row

    rows += _in_process_rows(case, controller, flight, vehicle, flights, law)
    euler = replace(flight, integrator='euler', physics_rate_hz=flight.attitude_rate_hz)
    rows += [euler_row] + _in_process_rows(case, controller, euler, vehicle, flights, law)
    return rows


def _counts(text):
    return [int(n) for n in text.split(',') if n.strip()]


TOOLS = ('quad-ftc', 'rotorpy', 'crazyflow')
ROWS_MARK = 'bench_peers rows: '


def run_tool(tool, args):
    """Measure ``tool`` in this process; print its rows as one JSON line for the parent."""
    if tool == 'quad-ftc':
        rows = quad_ftc_rows(args.seconds, args.flights, args.workers, args.controller)
    elif tool == 'rotorpy':
        rows = [rotorpy_row(args.rotorpy_seconds)]
    else:
        rows = (crazyflow_rows(args.seconds, args.worlds, 'euler', 500)
                + crazyflow_rows(args.seconds, args.rk4_worlds, 'rk4', 1000))
    print(ROWS_MARK + json.dumps([vars(r) for r in rows]), flush=True)


def tool_rows(tool, argv):
    """Run ``tool`` in a child interpreter (its imports, threads and memory its own); its rows.

    Each tool in its own process: crazyflow refuses to load after SciPy was imported without
    SCIPY_ARRAY_API=1 (RotorPy imports SciPy), JAX's thread pool would outlive its rows, and
    the campaign's workers are spawned from a process that holds neither.
    """
    rows = []
    # In a scratch directory: MuJoCo (crazyflow's scene) writes MUJOCO_LOG.TXT where it runs.
    with tempfile.TemporaryDirectory() as scratch:
        child = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), '--tool', tool]
                                 + argv, stdout=subprocess.PIPE, text=True, cwd=scratch)
        for line in child.stdout:
            if line.startswith(ROWS_MARK):
                for fields in json.loads(line[len(ROWS_MARK):]):
                    row = Row(*(fields[k] for k in ('tool', 'run', 'worlds', 'integrator',
                                                    'dt_s')))
                    vars(row).update(fields)
                    rows.append(row)
            else:
                print(line, end='', flush=True)
        child.wait()
    if child.returncode != 0:
        row = Row(tool, '-', '-', '-', math.nan)
        row.note = f'failed (exit {child.returncode}, see above)'
        rows.append(row)
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=10.0,
                        help='simulated seconds of each hover (crazyflow, quad-ftc; default 10)')
    parser.add_argument('--worlds', type=_counts, default=[1, 1024, 8192],
                        help="crazyflow's worlds with its default Euler at 500 Hz "
                             '(default 1,1024,8192)')
    parser.add_argument('--rk4-worlds', type=_counts, default=[1, 1024],
                        help="crazyflow's worlds with RK4 at 1 kHz (default 1,1024)")
    parser.add_argument('--rotorpy-seconds', type=float, default=3.0,
                        help="RotorPy's hover, simulated seconds (default 3: about 1 drone-s/s)")
    parser.add_argument('--flights', type=int, default=1024,
                        help="quad-ftc's campaign flights (default 1024)")
    parser.add_argument('--workers', type=int, default=2, help="the campaign's workers")
    parser.add_argument('--controller', default='masmc', help="quad-ftc's law (default masmc)")
    parser.add_argument('--only', choices=TOOLS, action='append',
                        help='run only these tools (repeatable)')
    parser.add_argument('--tool', choices=TOOLS, help=argparse.SUPPRESS)   # a child's
    args = parser.parse_args()
    if args.tool:
        run_tool(args.tool, args)
        return
    argv = sys.argv[1:]
    start = time.perf_counter()
    print(f'machine: {machine()}; load average {os.getloadavg()[0]:.2f}', flush=True)
    versions = []
    for package in ('crazyflow', 'jax', 'rotorpy', 'scipy', 'numba', 'numpy'):
        try:
            versions.append(f'{package} {metadata.version(package)}')
        except metadata.PackageNotFoundError:
            versions.append(f'{package} not installed')
    print('versions: ' + ', '.join(versions), flush=True)
    print(f'hover at {HOVER_ALTITUDE_M} m, no fault; JIT warmed before each timing '
          f'(crazyflow: one simulated second per Sim; quad-ftc: one flight); '
          f'each tool in a process of its own', flush=True)
    rows = []
    # quad-ftc first, then the slowest (RotorPy), then crazyflow's largest batches.
    for tool in TOOLS:
        if tool in (args.only or TOOLS):
            rows += tool_rows(tool, argv)
    print()
    print(table(rows))
    print(f'\nwhole run {time.perf_counter() - start:.0f} s; load average now '
          f'{os.getloadavg()[0]:.2f}')


if __name__ == '__main__':
    main()
