"""The plant's tick schedule, without ROS: which tick is integrated when, and with which inputs.

plant_sim (quad_ftc/nodes/plant_sim.py) turns messages into arrays and hands them here, asks
for the next tick to integrate, integrates it with the core and publishes what this says.
Time comes in as arguments (monotonic ns), so every decision is a function of numbers.

Lockstep (``Lockstep``, PX4's SITL lockstep over topics): tick k is integrated once its rotor
command and its effectiveness, both stamped t_k, are in (and, ``wait_for_recorder``, the
recorder is at most RECORDER_WINDOW_TICKS behind). An input waited for longer than
``input_timeout_s`` gets the tick republished; an input without a publisher, or no progress
in ``stall_timeout_s``, ends the flight with an error.

Free-running (``FreeRun``): tick k is integrated once the monotonic clock reaches
t0 + (k + 1) T / rtf (t0: tick 0's state went out, T the tick period), with the newest inputs
received; one stamped otherwise is *late*, counted in runs (``LateTicks``). A plant behind the
wall clock integrates the ticks it owes back to back and publishes only the newest state.

Both end the flight after the last tick (``n_ticks``) or at a tick the core says ends it
(``end``: a crash, a divergence), and say which stamp the final status carries.
"""

import bisect
import collections
import itertools
from typing import NamedTuple

from quad_ftc.core.timing import NS_PER_S, stamp_to_s
from quad_ftc.graph.topics import (POSITION_TICK_STATE, RECORDER_WINDOW_TICKS, topic,
                                   world_topics)
from quad_ftc.node_list import flight_nodes, NODES

INPUTS = ('/quad/rotor_cmd', '/quad/rotor_effectiveness')
LONG_LATE_RUN_S = 0.1   # a run of late ticks this long (simulated) gets its own log line


class LateTicks:
    """Count free-running ticks integrated without their own input, as runs of ticks."""

    def __init__(self):
        self.count = 0               # late ticks so far
        self.runs = 0                # runs of consecutive late ticks so far
        self.longest = (0, -1)       # (first tick, last tick) of the longest run
        self.first = None            # first tick of the run under way
        self.last = None             # last tick of the run under way
        self.ended = []              # (first, last) of the runs ended since the last take()

    def tick(self, k, late):
        """Account for tick ``k``; return the run that ``k`` ends, if any: (first, last)."""
        if late:
            self.count += 1
            if self.first is None:
                self.first = k
                self.runs += 1
            self.last = k
            return None
        return self.close()

    def close(self):
        """End the run under way (at the end of the flight); return it, or None."""
        if self.first is None:
            return None
        run = (self.first, self.last)
        self.ended.append(run)
        if run[1] - run[0] > self.longest[1] - self.longest[0]:
            self.longest = run
        self.first = self.last = None
        return run

    def take(self):
        """Return the runs ended since the last call, and forget them."""
        ended, self.ended = self.ended, []
        return ended


def format_runs(runs):
    """Tick ranges as text: '12-15 40-40' (inclusive)."""
    return ' '.join(f'{first}-{last}' for first, last in runs)


def parse_runs(text):
    """Invert format_runs: [(first, last)]."""
    return [tuple(int(v) for v in run.split('-')) for run in text.split()]


def missing_peers(peers, controller, wait_for_recorder, recorder_ready, world=False):
    """Nodes the topic table says must be on the graph before tick 0, that are not.

    ``peers(name, kind)``: the node names publishing (``'pub'``) or reading (``'sub'``)
    topic ``name`` now; ``recorder_ready``: the recorder has said it sees every publisher;
    ``world``: a world flight, whose own topics' readers (the recorder) must be there too.
    """
    missing = []
    for name in INPUTS:
        if topic(name).publisher not in peers(name, 'pub'):
            missing.append(f'{topic(name).publisher} (publisher of {name})')
    if wait_for_recorder and not recorder_ready:
        missing.append('recorder (ready: sees every publisher)')
    flying = flight_nodes(controller)
    states = ('/quad/state', POSITION_TICK_STATE)
    if world:
        states += tuple(t.name for t in world_topics())
    for name in states:   # tick 0 must reach every reader
        readers = peers(name, 'sub')
        for node in topic(name).subscribers:
            if node in NODES and node not in flying:
                continue   # a node this controller flies without (fault_detector)
            if node == 'recorder' and not wait_for_recorder:
                continue
            if node not in readers:
                missing.append(f'{node} (reader of {name})')
    return missing


def gone_inputs(peers):
    """Name the inputs no node publishes any more, by the node that should (``peers``)."""
    return [f'{topic(name).publisher} (no publisher left on {name})' for name in INPUTS
            if not peers(name, 'pub')]


class Tick(NamedTuple):
    """A tick to integrate now: [t_k, t_k+1) with these rotor commands and effectiveness."""

    k: int
    forces_n: tuple
    effectiveness: tuple


class Stepped(NamedTuple):
    """What follows a tick's integration (``stepped``); k is the next tick now."""

    complete: bool      # that was the last tick: the flight is over
    publish: bool       # publish tick k's state (free-running: the newest of a catch-up)
    clock_since: int    # free-running: the first tick of the catch-up (None: k alone)
    status: bool        # publish the status at t_k (free-running: a late run ended this second)
    late_run: tuple     # the run of late ticks that ended, (first, last), or None


class Stall(NamedTuple):
    """The lockstep watchdog's verdict on a tick that has waited ``input_timeout_s``."""

    fatal: bool         # end the flight with an error (else: republish the tick)
    text: str           # fatal: why; else what the tick waits for
    waited_s: float     # wall seconds since the last progress


class TickSchedule:
    """What both modes share: the tick counter, the recorder's progress, the end of the flight.

    ``k`` is the tick whose state is out and whose inputs are awaited (the next to integrate).
    """

    mode = None

    def __init__(self, n_ticks, period_ns, position_every, wait_for_recorder=False):
        self.n_ticks = n_ticks
        self.period_ns = period_ns
        self.position_every = position_every      # ticks per position tick
        self.wait_for_recorder = wait_for_recorder
        self.k = 0
        self.started = False
        self.done = False
        self.recorded_ns = None      # the recorder's progress (None: not ready yet)

    @property
    def t_ns(self):
        """Stamp of tick k [ns]."""
        return self.k * self.period_ns

    def recorder_progress(self, t_ns):
        """Take the recorder's progress (stamp recorded up to); return True: try to advance."""
        self.recorded_ns = t_ns
        return True

    def recorder_behind(self):
        """Tell whether the recorder is more than RECORDER_WINDOW_TICKS behind tick k."""
        return self.wait_for_recorder and (
            self.t_ns - (self.recorded_ns or 0) > RECORDER_WINDOW_TICKS * self.period_ns)

    def outputs(self, clock_every_ticks, since=None, republish=False):
        """Return (/clock, state on POSITION_TICK_STATE): whether tick k publishes each.

        /clock goes out on every ``clock_every_ticks``-th tick and the decimated state on a
        position tick, or if one fell anywhere in ticks ``since``..k (a free-running catch-up
        whose states were not published); the decimated state also on a ``republish``.
        """
        first = self.k if since is None else since

        def passed(every):   # a multiple of ``every`` among ticks first..k
            return self.k // every > (first - 1) // every
        return passed(clock_every_ticks), republish or passed(self.position_every)

    def at_a_tenth(self):
        """Tell whether tick k starts a tenth of the flight (the progress log line)."""
        return self.k % max(1, self.n_ticks // 10) == 0 and self.k < self.n_ticks

    def retime(self, now_ns, real_time_factor):
        """Take a new real-time factor (lockstep: none); return True to re-time the timer."""
        return False

    def stall(self, now_ns, input_timeout_s, stall_timeout_s, gone):
        """Judge a tick that waits too long (lockstep only: free-running waits for nobody)."""
        return None

    def _advanced(self):
        """Count tick k integrated; return True if that was the last one."""
        self.k += 1
        if self.k >= self.n_ticks:
            self.done = True
        return self.done

    def end(self):
        """End the flight at tick k, not integrated (the core's end of flight).

        Returns the run of late ticks this closes, or None.
        """
        self.done = True
        return None

    @property
    def last_ns(self):
        """Stamp of the last state published once the flight is over: the final status's."""
        return (self.k - 1) * self.period_ns if self.k >= self.n_ticks else self.t_ns

    def latency_summary(self):
        """Wall time per tick: measured in lockstep only."""
        return 'no ticks'

    def status(self):
        """Return the status of the ticks so far: (warn, text, [(key, value)])."""
        return (False, 'lockstep: every tick waits for its inputs',
                [('mode', self.mode), ('ticks', self.k), ('late_ticks', 0)])


class Lockstep(TickSchedule):
    """Tick k is integrated once its own inputs are in, never before (module docstring)."""

    mode = 'lockstep'

    def __init__(self, n_ticks, period_ns, position_every, wait_for_recorder=False):
        super().__init__(n_ticks, period_ns, position_every, wait_for_recorder)
        self.forces = None           # rotor command for tick k
        self.effectiveness = {}      # stamp -> effectiveness, for ticks >= k
        self.last_progress_ns = None   # monotonic: the last step or republish
        self.last_step_ns = None       # monotonic: the last step
        # Wall time of each lockstep tick [us] -> how many ticks took it, for the benchmark:
        # bounded by the spread of tick times, not by the flight's length (a list of every
        # tick grew by 60 MB in an hour of flight).
        self.tick_wall_us = collections.Counter()

    def start(self, now_ns):
        """Tick 0's state goes out at monotonic ``now_ns``."""
        self.started = True
        self.last_progress_ns = self.last_step_ns = now_ns

    def rotor_cmd(self, t_ns, forces_n):
        """Take a rotor command; return True if it is tick k's (try to advance)."""
        if t_ns != self.t_ns:
            return False
        self.forces = forces_n
        return True

    def rotor_effectiveness(self, t_ns, effectiveness):
        """Take an effectiveness (sent ahead, one per tick); return True if for tick k or later."""
        if t_ns < self.t_ns:
            return False
        self.effectiveness[t_ns] = effectiveness
        return True

    def next_tick(self):
        """Return the Tick to integrate now, or None: its inputs (or the recorder) are awaited."""
        if not self.started or self.done:
            return None
        if self.forces is None or self.t_ns not in self.effectiveness or self.recorder_behind():
            return None
        return Tick(self.k, self.forces, self.effectiveness[self.t_ns])

    def stepped(self, now_ns):
        """Tick k (``next_tick``) is integrated at monotonic ``now_ns``: go to tick k + 1."""
        del self.effectiveness[self.t_ns]
        self.forces = None
        complete = self._advanced()
        if self.k > 1:   # the first tick waits for the graph to start
            self.tick_wall_us[(now_ns - self.last_step_ns + 500) // 1000] += 1
        self.last_progress_ns = self.last_step_ns = now_ns
        return Stepped(complete, not complete, None, False, None)

    def latency_summary(self):
        """Wall time per tick (publish of tick k to publish of tick k+1)."""
        if not self.tick_wall_us:
            return 'no ticks'
        values = sorted(self.tick_wall_us)
        ends = list(itertools.accumulate(self.tick_wall_us[v] for v in values))

        def pct(q):   # the value of tick number int(q * n) in sorted order
            return values[bisect.bisect_right(ends, min(ends[-1] - 1, int(q * ends[-1])))]

        return (f'tick wall time median {pct(0.5)} us, p90 {pct(0.9)} us, '
                f'p99 {pct(0.99)} us, max {values[-1]} us')

    def waiting_for(self):
        """Name what tick k waits for (text)."""
        missing = []
        if self.forces is None:
            missing.append('/quad/rotor_cmd')
        if self.t_ns not in self.effectiveness:
            missing.append('/quad/rotor_effectiveness')
        if self.recorder_behind():
            missing.append(f'the recorder (recorded up to t = '
                           f'{stamp_to_s(self.recorded_ns or 0):g} s)')
        return ', '.join(missing) or 'nothing (?)'

    def stall(self, now_ns, input_timeout_s, stall_timeout_s, gone):
        """Return None while tick k has waited under ``input_timeout_s``, else a Stall.

        ``gone()`` names the inputs left without a publisher (asked only once the timeout
        passed: it queries the graph). A republished tick counts as progress.
        """
        waited_s = (now_ns - self.last_progress_ns) / NS_PER_S
        if not self.started or self.done or waited_s < input_timeout_s:
            return None
        gone_now = gone()
        stalled_s = (now_ns - self.last_step_ns) / NS_PER_S
        if gone_now or stalled_s > stall_timeout_s:
            reason = ', '.join(gone_now) or f'no progress in {stalled_s:.0f} s, ' \
                f'waiting for {self.waiting_for()}'
            self.done = True
            return Stall(True, reason, waited_s)
        self.last_progress_ns = now_ns
        return Stall(False, self.waiting_for(), waited_s)


class FreeRun(TickSchedule):
    """Simulated time follows the wall clock at a real-time factor (module docstring)."""

    mode = 'free-running'

    def __init__(self, n_ticks, period_ns, position_every, hover_thrust_n, real_time_factor,
                 wait_for_recorder=False, healthy=(1.0,) * 4):
        super().__init__(n_ticks, period_ns, position_every, wait_for_recorder)
        self.healthy = healthy   # the effectiveness before the first one (all 1)
        self.real_time_factor = real_time_factor   # simulated seconds per wall second
        self.hover_thrust_n = hover_thrust_n   # each rotor's command before the first one
        self.forces, self.forces_ns = None, -1   # the newest command received, its stamp
        self.effectiveness = {}      # stamp -> effectiveness, for ticks >= k
        self.held, self.held_ns = None, -1   # the effectiveness in force, its stamp
        self.late = LateTicks()
        self.late_effectiveness = 0
        self.behind_max = 0          # most ticks the plant itself was behind the wall clock
        self.unpublished = 0         # states not published: ticks passed while catching up
        self.anchor = None           # (monotonic ns, tick) the ticks are counted from
        self.start_ns = None         # monotonic: tick 0's state went out
        self.due = 0                 # ticks the wall clock says are integrated by now
        self.since = None            # the first tick of the catch-up under way

    def start(self, now_ns):
        """Tick 0's state goes out at monotonic ``now_ns``: count ticks from there."""
        self.started = True
        self.start_ns = now_ns
        self.anchor = (now_ns, self.k)

    def retime(self, now_ns, real_time_factor):
        """Take a new real-time factor; once started, count ticks from tick k at ``now_ns``.

        Returns True if the tick period in wall time changed under way (re-time the timer).
        """
        if real_time_factor == self.real_time_factor:
            return False
        self.real_time_factor = real_time_factor
        if not self.started:
            return False
        self.anchor = (now_ns, self.k)
        return True

    def rotor_cmd(self, t_ns, forces_n):
        """Keep the newest command (an older one changes nothing); return False (timer-driven)."""
        if t_ns > self.forces_ns:
            self.forces, self.forces_ns = forces_n, t_ns
        return False

    def rotor_effectiveness(self, t_ns, effectiveness):
        """Keep an effectiveness newer than the one in force, from its own tick on (sent ahead)."""
        if t_ns > self.held_ns:
            self.effectiveness[t_ns] = effectiveness
        return False

    def recorder_progress(self, t_ns):
        """Take the recorder's progress; return False (timer-driven: nothing to advance)."""
        super().recorder_progress(t_ns)
        return False

    def pace(self, now_ns):
        """Let the ticks due by monotonic ``now_ns`` be integrated; return how many ticks behind.

        Tick k is due once (k + 1 - k0) periods of 1 / rtf have passed since the anchor.
        """
        wall_ns, k0 = self.anchor
        self.due = min(self.n_ticks, k0 + int((now_ns - wall_ns) * self.real_time_factor)
                       // self.period_ns)
        behind = self.due - self.k - 1
        self.behind_max = max(self.behind_max, behind)
        self.since = self.k + 1
        return behind

    def _newest_effectiveness(self):
        """(stamp, effectiveness) of the newest one stamped by t_k, else the one held."""
        arrived = [s for s in self.effectiveness if s <= self.t_ns]
        if not arrived:
            return self.held_ns, self.held
        newest = max(arrived)
        return newest, self.effectiveness[newest]

    def next_tick(self):
        """Return the Tick to integrate now (due by the last ``pace``), or None."""
        if not self.started or self.done or self.k >= self.due:
            return None
        forces = self.forces if self.forces is not None else (self.hover_thrust_n,) * 4
        return Tick(self.k, forces, self._newest_effectiveness()[1] or self.healthy)

    def stepped(self, _now_ns=None):
        """Tick k (``next_tick``) is integrated: account for late inputs, go to tick k + 1."""
        t_ns = self.t_ns
        run = self.late.tick(self.k, self.forces_ns != t_ns)
        self.held_ns, self.held = self._newest_effectiveness()
        for s in [s for s in self.effectiveness if s <= t_ns]:
            del self.effectiveness[s]
        if self.held_ns != t_ns:
            self.late_effectiveness += 1
        if self._advanced():
            return Stepped(True, False, self.since, False, run or self.late.close())
        status = self.k % (NS_PER_S // self.period_ns) == 0 and bool(self.late.ended)
        publish = self.k == self.due
        if not publish:
            self.unpublished += 1
        return Stepped(False, publish, self.since, status, run)

    def end(self):
        """End the flight at tick k, not integrated; return the late run this closes, or None."""
        self.done = True
        return self.late.close()

    def late_summary(self):
        """One line: the late ticks of a free-running flight."""
        first, last = self.late.longest
        longest = f', longest {last - first + 1} from tick {first}' if last >= first else ''
        return (f'free-running at {self.real_time_factor:g}x: {self.late.count} of '
                f'{self.k} ticks late (rotor command held) in {self.late.runs} runs{longest}; '
                f'effectiveness late on {self.late_effectiveness}; the plant at most '
                f'{self.behind_max} ticks behind the wall clock ({self.unpublished} states '
                f'passed over catching up)')

    def status(self):
        """Return the status of the ticks so far (the runs ended since the last one).

        (warn, text, [(key, value)]).
        """
        first, last = self.late.longest
        values = [('mode', self.mode), ('ticks', self.k), ('late_ticks', self.late.count),
                  ('real_time_factor', repr(self.real_time_factor)),
                  ('late_runs', self.late.runs),
                  ('longest_late_run', f'{first}-{last}' if last >= first else ''),
                  ('late_effectiveness_ticks', self.late_effectiveness),
                  ('behind_max_ticks', self.behind_max),
                  ('unpublished_ticks', self.unpublished),
                  ('late_runs_ended', format_runs(self.late.take()))]
        return (self.late.count > 0, f'free-running: {self.late.count} of {self.k} ticks late',
                values)
