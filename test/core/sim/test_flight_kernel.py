"""The compiled flight kernel flies exactly the flight ClosedLoop flies, to the bit."""

from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from quad_ftc.core.control.position import AttitudeSetpoint, extrapolate_compiled
from quad_ftc.core.jit import JIT_ENABLED
from quad_ftc.core.model.vehicle import load_vehicle
from quad_ftc.core.sim.runner import flown_by, run_case
from quad_ftc.core.sim.scenario import case_from_mapping, load_case, load_controller, load_flight
from quad_ftc.core.sim.world import load_world

pytestmark = pytest.mark.skipif(not JIT_ENABLED, reason='the kernel is the compiled path')


def _both(case, law, flight=None, world=None, entropy=None):
    vehicle, flight = load_vehicle(), flight or load_flight()
    controller = load_controller(law)
    ticked, _ = run_case(case, controller, flight, vehicle, compiled=False, world=world,
                         entropy=entropy)
    compiled, _ = run_case(case, controller, flight, vehicle, compiled=True, world=world,
                           entropy=entropy)
    return ticked, compiled


@pytest.mark.parametrize('case', ['case1', 'case2', 'case3', 'case4'])
@pytest.mark.parametrize('law', ['nasmc', 'masmc'])
def test_the_papers_cases_fly_bit_identically(case, law):
    ticked, compiled = _both(load_case(case), law)
    assert len(compiled) == len(ticked) == round(load_case(case).duration_s * 500)
    assert compiled.equals(ticked)


def test_a_crash_ends_on_the_same_tick():
    case = case_from_mapping({
        'name': 'crash', 'duration_s': 3.0,
        'reference': {'kind': 'roll_profile', 'position_m': [0.0, 0.0, 1.0],
                      'roll_steps_deg': [[0.0, 0.0]]},
        'initial_state': {'position_m': [0.0, 0.0, 1.0]},
        'faults': [{'rotor': 2, 'loss': 1.0, 'onset_s': 0.5}]}, '<crash>')
    ticked, compiled = _both(case, 'masmc')
    assert len(compiled) < 1500 and compiled.equals(ticked)


@pytest.mark.parametrize('law', ['masmc', 'active_ftc'])
def test_every_built_in_law_flies_compiled_on_either_plant(law):
    for case in ('case3', 'case6'):   # the paper's plant, the rigid body
        assert flown_by(load_case(case), load_controller(law), load_flight()) == \
            'compiled: flown in the flight kernel'


# The 100 s cases are for `make test` (the fast tier's minute); case 5 (30 s) is in both.
@pytest.mark.parametrize('case', [pytest.param('case3', marks=pytest.mark.slow), 'case5',
                                  pytest.param('case6', marks=pytest.mark.slow)])
def test_active_ftc_flies_bit_identically(case):
    # Case 3: MASMC throughout, the detector fitting every tick on eq. 1; cases 5-6 (the
    # rigid body): the total loss of a rotor, the switch and the reduced-attitude law.
    ticked, compiled = _both(load_case(case), 'active_ftc')
    assert len(compiled) == len(ticked) == round(load_case(case).duration_s * 500)
    assert compiled.equals(ticked)   # the detection columns included
    switched = np.flatnonzero(compiled.active_law)
    if case == 'case3':
        assert len(switched) == 0
    else:   # the switch within 0.1 s of the loss (the detector's persistence, the lag)
        onset_s = load_case(case).faults.faults[0].onset_s
        assert onset_s < compiled.t_s[switched[0]] < onset_s + 0.1
        assert np.all(compiled.active_law[switched[0]:] == 1)


@pytest.mark.slow   # the generated flights below fly worlds in the fast tier
@pytest.mark.parametrize('world_name, seed', [('px4_sitl', 1), ('harsh', 2)])
@pytest.mark.parametrize('case_name', ['case3', 'case6'])
def test_active_ftc_flies_a_world_bit_identically(world_name, seed, case_name):
    # Case 3 with an IMU: the gyro propagates the attitude over the odometry's delay. Each
    # flight ends 2 s after its first fault's onset.
    world = load_world(world_name)
    raw = load_case(case_name).raw
    first = raw['faults'][0]
    case = case_from_mapping({**raw, 'duration_s': first['onset_s'] + 2.0, 'faults': [first]},
                             '<test>')
    ticked, compiled = _both(case, 'active_ftc', world=world, entropy=(seed,))
    assert compiled.equals(ticked)   # world and detection columns included
    assert compiled.imu is not None and compiled.effectiveness_estimate is not None


fault = st.fixed_dictionaries({
    'rotor': st.integers(1, 4), 'loss': st.floats(0.0, 1.0), 'onset_s': st.floats(0.0, 0.9),
}, optional={'ramp_s': st.floats(0.0, 0.3), 'end_s': st.floats(0.9, 1.5)})
rows = st.lists(st.tuples(st.floats(0.0, 1.0), st.floats(-2, 2), st.floats(-2, 2),
                          st.floats(0.0, 2.0)).map(list), min_size=1, max_size=3).map(sorted)
references = st.one_of(
    st.fixed_dictionaries({'kind': st.just('roll_profile'),
                           'position_m': st.just([0.0, 0.0, 1.0]),
                           'roll_steps_deg': st.lists(st.tuples(st.floats(0.0, 1.0),
                                                                st.floats(-10, 10)).map(list),
                                                      min_size=1, max_size=3).map(sorted)}),
    st.fixed_dictionaries({'kind': st.just('waypoints'), 'waypoints': rows}))


@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
@given(faults=st.lists(fault, max_size=3), reference=references,
       law=st.sampled_from(['nasmc', 'masmc']), inertia_scale=st.floats(0.7, 1.5),
       rates=st.sampled_from([(1000.0, 500.0, 100.0), (2000.0, 1000.0, 250.0),
                              (500.0, 250.0, 50.0)]))
def test_generated_flights_fly_bit_identically(faults, reference, law, inertia_scale, rates):
    from quad_ftc.core.sim.scenario import flight_from_parameters
    case = case_from_mapping({'name': 'generated', 'duration_s': 1.5, 'reference': reference,
                              'inertia_scale': inertia_scale,
                              'initial_state': {'position_m': [0.0, 0.0, 1.0]},
                              'faults': faults}, '<generated>')
    flight = flight_from_parameters(dict(zip(('physics_rate_hz', 'attitude_rate_hz',
                                              'position_rate_hz'), rates)), '<flight>:')
    ticked, compiled = _both(case, law, flight)
    assert compiled.equals(ticked)


def _with_mode(pair):
    return {**pair[0], 'mode': pair[1]}


modes = st.sampled_from(['propeller', 'motor'])


@settings(max_examples=30, deadline=None, suppress_health_check=list(HealthCheck))
@given(faults=st.lists(st.tuples(fault, modes).map(_with_mode), max_size=2),
       reference=references, plant=st.sampled_from(['paper', 'rigid_body']),
       world=st.sampled_from([None, 'px4_sitl', 'harsh']), seed=st.integers(0, 2 ** 31))
def test_generated_active_ftc_flights_fly_bit_identically(faults, reference, plant, world,
                                                          seed):
    case = case_from_mapping({'name': 'generated', 'duration_s': 1.5, 'reference': reference,
                              'plant_model': plant,
                              'initial_state': {'position_m': [0.0, 0.0, 1.0]},
                              'faults': faults}, '<generated>')
    ticked, compiled = _both(case, 'active_ftc', world=world and load_world(world),
                             entropy=(seed,))
    assert compiled.equals(ticked)


@given(stamp=st.floats(0.0, 100.0), dt=st.floats(0.0, 0.02),
       values=st.lists(st.floats(-3.0, 3.0), min_size=9, max_size=9))
def test_setpoint_extrapolation_is_the_setpoints_own(stamp, dt, values):
    setpoint = AttitudeSetpoint(stamp, tuple(values[0:3]), tuple(values[3:6]),
                                tuple(values[6:9]), 6.0)
    angles, rates, _ = setpoint.at(stamp + dt)
    assert extrapolate_compiled(setpoint, stamp + dt)[:2] == (angles, rates)   # the kernels'

    # and on arrays, as the bag scorer calls it: the same floats
    array_setpoint = AttitudeSetpoint(np.array([stamp]), *(tuple(np.array([v]) for v in
                                                                 values[i:i + 3])
                                                           for i in (0, 3, 6)), 6.0)
    array_angles, _, _ = array_setpoint.at(np.array([stamp + dt]))
    assert tuple(float(a[0]) for a in array_angles) == angles
