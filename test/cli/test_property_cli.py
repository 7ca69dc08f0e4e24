"""Property: whatever files a user writes, ``quad-ftc sim`` flies or refuses them in a line.

Whatever case, controller and flight files, it either flies them to an outcome or refuses
them with one short line; never a traceback, never more than a few seconds or a few hundred
MB.

Hypothesis writes the files: valid ones, near-valid ones (one value out of range, a wrong
type, a misspelled key) and hostile ones (bytes, deep nesting, aliases).
"""

import contextlib
import io
import json
from pathlib import Path
import tempfile
import time

from hypothesis import event, given, HealthCheck, settings, strategies as st
import pytest
from quad_ftc.cli import main
from quad_ftc.core.score.metrics import OUTCOMES
from quad_ftc.core.sim.runner import warm_up_kernels
import yaml

MAX_LINE = 300
MAX_SECONDS = 5.0

# Values a near-valid file puts where a good one belongs.
wrong = st.one_of(
    st.floats(-1e6, 1e6), st.integers(-5, 5),
    st.sampled_from([0.0, -0.0, 1e-320, 1e300, -1e300, 0.5, 1.0, -1.0, 2.0]),
    st.sampled_from(['1e3', 'fast', True, [], {}, [1.0], [1.0, 2.0, 3.0, 4.0]]))
unit = st.floats(0.0, 1.0)

fault = st.fixed_dictionaries({
    'rotor': st.integers(1, 4), 'loss': unit, 'onset_s': st.floats(0.0, 0.45),
}, optional={'ramp_s': st.floats(0.0, 0.5), 'end_s': st.floats(0.5, 1.0)})
rows2 = st.lists(st.tuples(st.floats(0.0, 0.5), st.floats(-20.0, 20.0)).map(list),
                 min_size=1, max_size=4).map(sorted)
rows4 = st.lists(st.tuples(st.floats(0.0, 0.5), st.floats(-3, 3), st.floats(-3, 3),
                           st.floats(0.0, 3.0)).map(list), min_size=1, max_size=4).map(sorted)
reference = st.one_of(
    st.fixed_dictionaries({'kind': st.just('roll_profile'),
                           'position_m': st.just([0.0, 0.0, 1.0]), 'roll_steps_deg': rows2}),
    st.fixed_dictionaries({'kind': st.just('waypoints'), 'waypoints': rows4}))
valid_case = st.fixed_dictionaries({
    'name': st.just('prop'), 'duration_s': st.floats(0.5, 1.0), 'reference': reference,
    'faults': st.lists(fault, max_size=3),
}, optional={
    'inertia_scale': st.floats(0.5, 2.0),
    'initial_state': st.fixed_dictionaries({}, optional={
        'position_m': st.tuples(st.floats(-1, 1), st.floats(-1, 1),
                                st.floats(0.0, 2.0)).map(list),
        'euler_rad': st.lists(st.floats(-0.3, 0.3), min_size=3, max_size=3),
        'euler_rate_rad_s': st.lists(st.floats(-50, 50), min_size=3, max_size=3)}),
})
floats3 = st.lists(st.floats(0.5, 100.0), min_size=3, max_size=3)
centres = st.integers(1, 9)
valid_controller = st.one_of(
    st.fixed_dictionaries({'controller': st.just('nasmc')},
                          optional={'surface_slope_c': floats3, 'reaching_gain_beta': floats3}),
    centres.flatmap(lambda k: st.fixed_dictionaries({
        'controller': st.just('masmc'),
        'rbf_centres': st.lists(st.floats(-2, 2), min_size=k, max_size=k),
        'rbf_widths': st.lists(st.floats(0.05, 3.0), min_size=k, max_size=k),
    }, optional={'network_adaptation_alpha1': floats3})))
valid_flight = st.sampled_from([(500.0, 250.0, 50.0), (1000.0, 500.0, 100.0),
                                (2000.0, 1000.0, 250.0), (4000.0, 1000.0, 100.0)]).map(
    lambda r: dict(zip(('physics_rate_hz', 'attitude_rate_hz', 'position_rate_hz'), r)))


def near(valid):
    """Replace one key's value of a valid mapping by a wrong one, or misspell the key."""
    def mutate(mapping):
        keys = sorted(mapping)
        return st.one_of(
            st.tuples(st.sampled_from(keys), wrong).map(
                lambda kv: {**mapping, kv[0]: kv[1]}),
            st.sampled_from(keys).map(
                lambda key: {**{k: v for k, v in mapping.items() if k != key},
                             key[:-1] + key[-1].upper(): mapping[key]}))
    return valid.flatmap(mutate)


hostile_text = st.one_of(
    st.binary(max_size=200).map(lambda b: b.decode('latin-1')),
    st.text(max_size=200),
    st.integers(1, 3000).map(lambda n: '[' * n + ']' * n),
    st.integers(1, 12).map(lambda n: 'a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1]\n' + ''.join(
        f'a{i}: &a{i} [{", ".join([f"*a{i - 1}"] * 8)}]\n' for i in range(1, n))),
)


def files(valid):
    """Mostly valid; near-valid or hostile otherwise."""
    # flatmap, not one_of: one_of flattens and dedupes its branches, losing the weights.
    return st.integers(0, 9).flatmap(
        lambda i: valid if i < 6 else near(valid) if i < 8 else hostile_text)


@pytest.fixture(scope='module', autouse=True)
def compiled_kernels():
    """Compile (or load) numba's kernels once, so no example pays the first call."""
    warm_up_kernels()


def _ros_file(params):
    return yaml.safe_dump({'/**': {'ros__parameters': params}})


def _text(mapping_or_text, ros=False):
    if isinstance(mapping_or_text, str):
        return mapping_or_text
    return _ros_file(mapping_or_text) if ros else yaml.safe_dump(mapping_or_text)


@settings(max_examples=200, deadline=None, suppress_health_check=list(HealthCheck))
@given(case=files(valid_case), controller=st.one_of(st.none(), files(valid_controller)),
       flight=st.one_of(st.none(), files(valid_flight)))
def test_sim_flies_or_refuses_in_one_line(case, controller, flight):
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        argv = ['sim', '--json', '--case', str(tmp / 'case.yaml')]
        (tmp / 'case.yaml').write_text(_text(case))
        if controller is not None:
            (tmp / 'controller.yaml').write_text(_text(controller, ros=True))
            argv += ['--controller', str(tmp / 'controller.yaml')]
        if flight is not None:
            (tmp / 'flight.yaml').write_text(_text(flight, ros=True))
            argv += ['--flight', str(tmp / 'flight.yaml')]
        out, err = io.StringIO(), io.StringIO()
        start = time.monotonic()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            status = main(argv)   # an exception here is a traceback: the test fails
        elapsed = time.monotonic() - start
    event('flew' if status == 0 else 'refused')
    if status == 0:
        card = json.loads(out.getvalue(), parse_constant=_refuse)
        # A long flight may take its time: at least 100x real time, plus start-up.
        assert elapsed < MAX_SECONDS + card['sim_time_s'] / 100.0, (elapsed, argv)
        assert card['outcome'] in OUTCOMES
        assert err.getvalue() == ''
    else:
        assert status == 2, status
        assert elapsed < MAX_SECONDS, (elapsed, argv)
        lines = err.getvalue().strip().splitlines()
        assert len(lines) == 1 and len(lines[0]) <= MAX_LINE, lines
        assert lines[0].startswith('quad-ftc: error: ')
        assert out.getvalue() == ''
        event(lines[0].split(': ')[-1][:40] if 'yaml:' not in lines[0] else
              lines[0].split('.yaml: ')[-1].split(':')[0][:40])


def _refuse(token):
    raise ValueError(f'non-standard JSON token {token}')


def _status_kib(field):
    """Return a field of /proc/self/status in KiB (VmRSS: resident now; VmHWM: its peak)."""
    for line in Path('/proc/self/status').read_text().splitlines():
        if line.startswith(field + ':'):
            return int(line.split()[1])
    raise KeyError(field)


@pytest.fixture(scope='module', autouse=True)
def resident_at_start_kib():
    """Reset this process's peak RSS (VmHWM) before the module; return the RSS then.

    The peak of the whole pytest session (ru_maxrss) counts every earlier test's flights.
    """
    Path('/proc/self/clear_refs').write_text('5')   # Linux: VmHWM := VmRSS
    return _status_kib('VmRSS')


def test_memory_stayed_bounded(resident_at_start_kib):
    # Runs after the property test in this module: no file it wrote made the process grow
    # by more than a few hundred MB at any moment (a run's length is capped before it flies).
    assert _status_kib('VmHWM') - resident_at_start_kib < 512 * 1024   # 512 MiB
