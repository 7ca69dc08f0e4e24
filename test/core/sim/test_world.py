"""World files and a world flight's tick: validation, seeds, delays, wind, one loop for all."""

import math

import numpy as np
import pytest
from quad_ftc.core.config.parse import ConfigError
from quad_ftc.core.model.vehicle import load_vehicle
from quad_ftc.core.sim import streams
from quad_ftc.core.sim.flight_kernel import fly
from quad_ftc.core.sim.runner import ClosedLoop, run_case
from quad_ftc.core.sim.scenario import case_from_mapping, load_case, load_controller, load_flight
from quad_ftc.core.sim.world import load_world, world_field_paths, world_from_mapping
from quad_ftc.core.sim.world_tick import flight_world, IDEAL, world_actuate, world_arrays


def _world(**fields):
    return world_from_mapping({'name': 'test', **fields}, '<test>')


def _hover_case(duration_s=4.0, **extra):
    data = {'name': 'hover', 'duration_s': duration_s,
            'reference': {'kind': 'roll_profile', 'position_m': [0.0, 0.0, 1.0],
                          'roll_steps_deg': [[0.0, 0.0]]},
            'initial_state': {'position_m': [0.0, 0.0, 1.0]}, 'faults': [], **extra}
    return case_from_mapping(data, '<test>')


def _fly(case, world, entropy=(1,), law='masmc', compiled=None):
    return run_case(case, load_controller(law), load_flight(), load_vehicle(),
                    compiled=compiled, world=world, entropy=entropy)[0]


# -- world files -----------------------------------------------------------------------

def test_the_shipped_worlds_load_and_only_ideal_is_ideal():
    assert load_world().ideal and load_world('ideal').ideal
    for name in ('px4_sitl', 'harsh'):
        world = load_world(name)
        assert not world.ideal and world.rotor_dynamics == 'first_order_speed'
        world.check_rates(500.0)
        assert world.text.startswith('#')   # the file itself, comments and all: provenance
    assert load_world('px4_sitl').measurement_delay_ticks(500.0) == 5
    assert load_world('harsh').measurement_delay_ticks(500.0) == 10
    assert load_world('harsh').command_delay_ticks == 1


@pytest.mark.parametrize('fields, message', [
    ({'imu': {'gyro_noise_densty_rad_s_rthz': 1.0}},
     '<test>: imu.gyro_noise_densty_rad_s_rthz: unknown key (did you mean '
     "'gyro_noise_density_rad_s_rthz'?)"),
    ({'rotors': {'dynamics': 'first_order_speed'}},
     "<test>: rotors: missing required key 'time_constant_up_s' (dynamics first_order_speed)"),
    ({'rotors': {'dynamics': 'first_order_speed', 'time_constant_up_s': 0.0,
                 'time_constant_down_s': 0.1}}, '<test>: rotors.time_constant_up_s: '),
    ({'imu': {'gyro_noise_density_rad_s_rthz': -1.0}}, 'imu.gyro_noise_density_rad_s_rthz'),
    ({'wind': {'steady_m_s': [0.0, 1.0]}}, 'wind.steady_m_s'),
    ({'name': '../up'}, '<test>: name: '),
    ({'command_delay_ticks': 1.5}, 'command_delay_ticks'),
])
def test_a_bad_world_file_gets_one_line_naming_the_field(fields, message):
    with pytest.raises(ConfigError) as error:
        _world(**fields)
    assert str(error.value).startswith(message) or message in str(error.value)
    assert '\n' not in str(error.value)


def test_delays_and_pose_rates_must_fit_the_attitude_ticks():
    with pytest.raises(ConfigError, match=r'odometry.delay_s: 0.003 s is not a whole number '
                                          r'of attitude ticks \(2 ms each\)'):
        _world(odometry={'delay_s': 0.003}).check_rates(500.0)
    with pytest.raises(ConfigError, match=r'odometry.pose_rate_hz: 300 Hz must divide'):
        _world(odometry={'pose_rate_hz': 300.0}).check_rates(500.0)
    _world(odometry={'pose_rate_hz': 100.0, 'delay_s': 0.004}).check_rates(500.0)


def test_an_unknown_world_names_the_known_ones():
    with pytest.raises(ConfigError, match=r"unknown world 'mars' \(known: harsh, ideal, "
                                          r'px4_sitl; or give a path'):
        load_world('mars')


def test_every_world_field_has_a_path_for_campaign_axes():
    paths = world_field_paths()
    assert 'noise_scale' in paths and 'wind.dryden_sigma_m_s' in paths
    assert 'rotors.time_constant_up_s' in paths and 'odometry.delay_s' in paths


def test_a_world_with_every_part_off_flies_the_ideal_loop():
    case = load_case('case2')
    assert flight_world(None, case, load_flight()) is None
    assert flight_world(_world(rotors={'dynamics': 'none'}), case, load_flight()) is None
    motor = case_from_mapping({**case.raw, 'faults': [
        {'rotor': 2, 'loss': 0.5, 'onset_s': 1.0, 'mode': 'motor'}]}, '<test>')
    assert flight_world(None, motor, load_flight()) is IDEAL   # the rotor speeds are needed


# -- noise streams -----------------------------------------------------------------------

def test_stream_blocks_are_keyed_not_sequential():
    whole = streams.tick_normals((7,), 0, 9000, 5)
    # Any window is the same rows of the whole: the order rows are drawn in is free.
    assert np.array_equal(streams.tick_normals((7,), 4000, 8500, 5), whole[4000:8500])
    noise = streams.TickNoise((7,), 5)
    assert np.array_equal(np.array([noise.row(k) for k in (8999, 3, 4096, 4095)]),
                          whole[[8999, 3, 4096, 4095]])
    # Pose rows only on pose ticks, each pose sample its own row of the pose stream.
    pose = slice(streams.POSE_AT, streams.POSE_AT + 9)
    assert np.all(whole[1::5, pose] == 0.0) and np.all(whole[::5, pose] != 0.0)
    assert np.array_equal(whole[::5, pose], streams.stream_rows((7,), 6, 0, 1800))
    # The pose rate moves only the pose columns: every other stream keeps its numbers.
    other = streams.tick_normals((7,), 0, 9000, 1)
    assert np.array_equal(np.delete(other, pose, axis=1), np.delete(whole, pose, axis=1))
    assert not np.array_equal(streams.tick_normals((8,), 0, 10, 5), whole[:10])


def test_a_block_drawn_short_is_its_first_rows_and_out_refills_to_the_bit():
    # A flight's last block is drawn only as far as it flies: the same numbers.
    for stream in streams.STREAMS:
        block = streams.stream_block((7, 2), stream, 3)
        assert np.array_equal(streams.stream_block((7, 2), stream, 3, 1000), block[:1000])
    whole = streams.tick_normals((7,), 0, 9000, 5)
    # The flight kernel refills one array flight after flight (another seed, fewer ticks).
    out = np.zeros((9000, streams.TICK_NORMALS))
    streams.tick_normals((8,), 0, 9000, 5, out=out)
    assert np.array_equal(streams.tick_normals((7,), 0, 5000, 5, out=out[:5000]), whole[:5000])
    assert np.array_equal(streams.tick_normals((7,), 0, 9000, 5, out=out), whole)


def test_world_flights_in_turn_reuse_the_noise_array_to_the_bit():
    # Two worlds of other layouts (streams, pose rates) and lengths, in turn, against
    # the tick loop, which draws its own.
    px4 = load_world('px4_sitl')   # IMU, pose every fifth tick, gusts
    gusts = _world(wind={'steady_m_s': [1.0, 0.0, 0.0], 'dryden_sigma_m_s': [1.0, 1.0, 1.0],
                         'dryden_altitude_m': 2.0, 'dryden_airspeed_m_s': 1.0})
    for world, duration_s, seed in ((px4, 3.0, 1), (gusts, 2.0, 2), (px4, 1.0, 3)):
        case = _hover_case(duration_s)
        compiled = _fly(case, world, (seed,), compiled=True)
        loop = _fly(case, world, (seed,), compiled=False)
        assert compiled.equals(loop)


def test_the_streams_are_standard_normal():
    x = streams.stream_rows((2019,), 1, 0, 200_000).ravel()   # 6e5 draws
    n = x.size
    assert abs(x.mean()) < 5 / math.sqrt(n)                     # 5 sigma of the mean
    assert abs(x.var() - 1.0) < 5 * math.sqrt(2.0 / n)          # and of the variance


# -- the tick -----------------------------------------------------------------------------

def test_a_command_acts_exactly_d_ticks_later():
    vehicle, flight = load_vehicle(), load_flight()
    initial = (1.0, 2.0, 3.0, 4.0)
    for delay in (0, 1, 3):
        arrays = world_arrays(_world(command_delay_ticks=delay), (0,), flight, vehicle,
                              initial, 12)
        applied = [world_actuate(k, (10.0 + k, 0.0, 0.0, -float(k)), arrays.command_ring,
                                 arrays.initial_forces_n)
                   for k in range(8)]
        for k, forces in enumerate(applied):
            expected = initial if k < delay else (10.0 + k - delay, 0.0, 0.0,
                                                  -float(k - delay))
            assert forces == expected


def test_the_controllers_read_the_state_exactly_n_ticks_late():
    # A delay-only world on a manoeuvre (case 2's roll steps): what the controllers read at
    # tick k is the truth of tick k - N (tick 0 before N), not of k - N +- 1.
    case = load_case('case2')
    world = _world(odometry={'delay_s': 0.01})
    log = _fly(case, world)
    n = 5
    assert np.array_equal(log.measured_state[:n + 1], np.repeat(log.state[:1], n + 1, axis=0))
    assert np.array_equal(log.measured_state[n:], log.state[:-n])
    assert not np.allclose(log.measured_state[n + 2600:n + 2700],
                           log.state[2601:2701], rtol=0.0, atol=1e-9)   # roll step at 5 s


def test_a_delay_changes_the_flight_and_no_delay_does_not():
    case = load_case('case2')
    ideal = _fly(case, None)
    still = _fly(case, _world(odometry={'delay_s': 0.0}))
    assert still.state == pytest.approx(ideal.state, rel=0.0, abs=1e-9)
    late = _fly(case, _world(odometry={'delay_s': 0.02}))
    assert np.abs(late.state - ideal.state).max() > 1e-4


def test_an_all_zero_world_is_the_ideal_world_to_rounding():
    # Every part on, every value 0: the world path's arithmetic (b (sqrt(F / b))^2, v - 0)
    # moves the flight by rounding only. (A pose rate below the attitude rate would not be
    # "0": the pose is then held between samples, test below.)
    world = _world(rotors={'dynamics': 'none'}, imu={}, odometry={}, wind={})
    for name in ('case2',):
        case = load_case(name)
        ideal = _fly(case, None)
        zero = _fly(case, world)
        assert zero.rotor_speed_rad_s is not None
        assert zero.state == pytest.approx(ideal.state, rel=0.0, abs=1e-9)


def test_the_pose_is_held_between_pose_samples():
    log = _fly(load_case('case2'), _world(odometry={'pose_rate_hz': 100.0}))
    measured, truth = log.measured_state, log.state
    pose = [0, 1, 2, 3, 4, 5, 6, 7, 8]   # position, angles, velocity (not the rates)
    for k in range(2500, 2520):
        assert np.array_equal(measured[k, pose], measured[k - k % 5, pose])
    assert measured[2500:2600:5, pose] == pytest.approx(truth[2500:2600:5, pose], abs=1e-12)
    # The body rates are fresh every tick (no IMU: the truth's).
    assert np.all(measured[2501:2505, 9] != measured[2500:2504, 9])


def test_the_same_seed_gives_the_same_flight_and_another_seed_another():
    case = _hover_case()
    world = load_world('px4_sitl')
    a = _fly(case, world, entropy=(1,))
    assert a.equals(_fly(case, world, entropy=(1,)))
    b = _fly(case, world, entropy=(2,))
    assert not np.array_equal(a.measured_state[0], b.measured_state[0])   # first pose sample
    assert not np.array_equal(a.state, b.state)
    # The case's seed is the default entropy.
    seeded = case_from_mapping({**case.raw, 'seed': 1}, '<test>')
    assert _fly(seeded, world, entropy=None).equals(a)


@pytest.mark.parametrize('world_name', ['px4_sitl', 'harsh'])
@pytest.mark.parametrize('case_name, law', [('case2', 'masmc'), ('case3', 'nasmc')])
def test_the_compiled_kernel_flies_a_world_as_the_loop_does(world_name, case_name, law):
    world = load_world(world_name)
    case = load_case(case_name)
    loop = _fly(case, world, entropy=(3,), law=law, compiled=False)
    kernel, _ = fly(case, load_controller(law), load_flight(), load_vehicle(), world, (3,))
    assert kernel.equals(loop)   # to the bit, world columns included


def test_the_rigid_body_and_active_ftc_fly_a_world():
    case = load_case('case5')
    loop = ClosedLoop(case, load_controller('active_ftc'), load_flight(), load_vehicle(),
                      load_world('px4_sitl'), (1,))
    for k in range(1000):
        assert loop.step(k) is None
    log = loop.log.build()
    assert log.measured_state.shape == (1000, 12) and log.detector_alarm is not None
    speeds = log.rotor_speed_rad_s
    assert np.all((speeds > 150.0) & (speeds < 300.0))   # hover ~226 rad/s, noisy control


def test_a_steady_wind_drifts_a_vehicle_with_no_position_loop_by_the_drag_model():
    # Cases 1-2 hold altitude only. Drag acts at the centre of mass, so the wind never tilts
    # the vehicle (attitude stays exactly 0) and y obeys m y'' = -K_y (y' - W):
    # y(t) = W (t - tau (1 - exp(-t / tau))), tau = m / K_y.
    vehicle = load_vehicle()
    wind_m_s = 4.0
    log = _fly(_hover_case(30.0), _world(wind={'steady_m_s': [0.0, wind_m_s, 0.0]}))
    tau_s = vehicle.mass_kg / vehicle.translational_drag_n_s_m[1]
    t = log.t_s
    expected = wind_m_s * (t - tau_s * (1.0 - np.exp(-t / tau_s)))
    assert log.state[:, 1] == pytest.approx(expected, rel=0.0, abs=1e-6)
    assert log.state[-1, 1] == pytest.approx(1.52, abs=0.01)   # m: docs/design 2.5
    assert np.all(log.state[:, 3:6] == 0.0)
    assert np.all(log.wind_m_s == (0.0, wind_m_s, 0.0))


def test_the_scorecard_scores_the_truth_and_adds_what_the_controllers_saw():
    from quad_ftc.core.score.metrics import scorecard
    vehicle = load_vehicle()
    log = _fly(_hover_case(), load_world('px4_sitl'))
    card = scorecard(log, vehicle, 'hover', 'masmc')
    world = load_world('px4_sitl').odometry
    sigma_m = world['position_noise_density_m_rthz'] * math.sqrt(100.0 / 2)   # 3.54 mm
    # |3-D error| of a sample: chi(3) sigma, rms sqrt(3) sigma; held and delayed samples add
    # the vehicle's motion over 18 ms (< 1 mm at hover).
    assert card['measured_position_error_rms_m'] == pytest.approx(math.sqrt(3) * sigma_m,
                                                                  rel=0.15)
    assert card['measured_attitude_error_max_deg'] < 1.0
    ideal_card = scorecard(_fly(_hover_case(), None), vehicle, 'hover', 'masmc')
    assert not any(key.startswith('measured_') for key in ideal_card)


def test_a_recorded_hovers_imu_noise_has_the_configured_density():
    # 200 s of hover (1e5 ticks) in a world of IMU white noise only: the controllers read
    # the truth, the vehicle hovers exactly (attitude and rates 0, thrust m g), so the log's
    # IMU columns minus (0, 0, 0, 0, 0, g) are the noise. Its boxcar Welch PSD (97 segments
    # of 1024, 5-250 Hz: 501 bins) has the level 2 N^2 within 5 / sqrt(K B) = 2.3 % (one
    # bin's relative std is 1 / sqrt(K)), each bin inside chi2_2K / 2K at alpha 1e-6 / B.
    from noise_statistics import chi2_ratio_bounds, welch_psd
    px4 = load_world('px4_sitl').imu
    densities = (px4['gyro_noise_density_rad_s_rthz'], px4['accel_noise_density_m_s2_rthz'])
    world = _world(imu={'gyro_noise_density_rad_s_rthz': densities[0],
                        'accel_noise_density_m_s2_rthz': densities[1]})
    log = _fly(_hover_case(200.0), world, entropy=(22,))
    assert np.all(log.state[:, 3:12] == 0.0)
    noise = log.imu - (0.0, 0.0, 0.0, 0.0, 0.0, load_vehicle().gravity_m_s2)
    for axis in range(6):
        f, psd, segments = welch_psd(noise[:, axis], 1.0 / 500.0, 1024)
        band = (f >= 5.0) & (f < 250.0)
        ratio = psd[band] / (2.0 * densities[axis // 3] ** 2)
        assert segments == 97 and ratio.size == 501
        assert abs(ratio.mean() - 1.0) < 5.0 / math.sqrt(segments * ratio.size)
        lo, hi = chi2_ratio_bounds(2 * segments, 1e-6 / ratio.size)
        assert lo < ratio.min() and ratio.max() < hi
