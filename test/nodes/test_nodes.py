"""Nodes in one process: parameters, validation, and a composed flight (real rclpy/DDS)."""

from conftest import ros_args
import pytest
from quad_ftc.core.config.parse import ConfigError
from quad_ftc.core.config.paths import config_dir
from quad_ftc.launcher import default_flight_file, FlightPlan
from quad_ftc.nodes.attitude_controller import AttitudeControllerNode
from quad_ftc.nodes.fault_injector import FaultInjector
from quad_ftc.nodes.plant_sim import PlantSim
from quad_ftc.ros.composed import fly_composed
import rclpy
from rclpy.exceptions import InvalidParameterValueException
from rclpy.parameter import Parameter

CONFIG = config_dir()


def test_the_parameter_file_alone_chooses_the_law(context):
    for name in ('nasmc', 'masmc'):
        node = AttitudeControllerNode(cli_args=ros_args(CONFIG / 'flight.yaml',
                                                        CONFIG / f'{name}.yaml'), context=context)
        try:
            assert node.controller.smc.name == name
            assert list(node.get_parameter('reaching_gain_beta').value) == [50.0] * 3
            assert node.get_parameter('use_sim_time').value is False   # not set here
        finally:
            node.destroy_node()


def test_a_bad_parameter_file_is_refused_naming_the_parameter(context, tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text((CONFIG / 'masmc.yaml').read_text().replace(
        'reaching_gain_beta: [50.0, 50.0, 50.0]', 'reaching_gain_beta: [50.0, -1.0, 50.0]'))
    with pytest.raises(ConfigError, match=r'attitude_controller: reaching_gain_beta\[1\]: '
                                          r'must be >= 0, got -1'):
        AttitudeControllerNode(cli_args=ros_args(bad), context=context)
    with pytest.raises(InvalidParameterValueException, match='rotor_2_loss'):
        FaultInjector(cli_args=ros_args(rotor_2_loss=1.5), context=context)


def test_a_bad_runtime_set_is_refused_and_the_node_keeps_its_values(context):
    node = AttitudeControllerNode(cli_args=ros_args(CONFIG / 'masmc.yaml'), context=context)
    try:
        law = node.controller.smc
        result = node.set_parameters([Parameter('surface_slope_c', Parameter.Type.DOUBLE_ARRAY,
                                                [5.0, 5.0, -5.0])])[0]
        assert not result.successful
        assert 'surface_slope_c[2]' in result.reason and '> 0' in result.reason
        assert list(node.get_parameter('surface_slope_c').value) == [5.0, 5.0, 5.0]
        assert node.controller.smc is law   # untouched
    finally:
        node.destroy_node()


def test_the_law_cannot_be_switched_at_run_time(context):
    # The parameter file chooses the law for the whole flight: a switch would fly NASMC
    # while the bag's provenance (and its score) said MASMC.
    node = AttitudeControllerNode(cli_args=ros_args(CONFIG / 'masmc.yaml'), context=context)
    try:
        law = node.controller.smc
        result = node.set_parameters([Parameter('controller', value='nasmc')])[0]
        assert not result.successful and 'read-only' in result.reason
        assert node.controller.smc is law and law.name == 'masmc'
        assert node.get_parameter('controller').value == 'masmc'
    finally:
        node.destroy_node()


class _Remote:
    """Parameter services of ``node`` called the way `ros2 param` calls them (a client node)."""

    def __init__(self, context, node):
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter_client import AsyncParameterClient
        self.client_node = rclpy.create_node('test_param_client', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(node)
        self.executor.add_node(self.client_node)
        self.client = AsyncParameterClient(self.client_node, node.get_fully_qualified_name())
        assert self.client.wait_for_services(timeout_sec=10.0), \
            f'{node.get_fully_qualified_name()} parameter services not up in 10 s'

    def call(self, future, what):
        self.executor.spin_until_future_complete(future, timeout_sec=10.0)
        assert future.done(), f'{what}: no answer in 10 s'
        return future.result()

    def set_value(self, name, value):
        return self.call(self.client.set_parameters([Parameter(name, value=value)]),
                         f'set {name}').results[0]

    def describe(self, name):
        return self.call(self.client.describe_parameters([name]),
                         f'describe {name}').descriptors[0]

    def close(self):
        self.executor.shutdown()
        self.client_node.destroy_node()


def test_parameter_ranges_come_from_the_fields_and_every_set_is_checked_like_a_file(context):
    node = PlantSim(cli_args=ros_args(case='case1'), context=context)
    remote = _Remote(context, node)
    try:
        # An integer field's minimum is a ROS range; a float's exclusive minimum is declared
        # inclusive (ROS has no other kind) and refused by the Field's own check.
        ticks = remote.describe('clock_every_ticks').integer_range[0]
        assert (ticks.from_value, ticks.to_value, ticks.step) == (1, 2**63 - 1, 1)
        rtf = remote.describe('real_time_factor').floating_point_range[0]
        assert rtf.from_value == 0.0 and rtf.to_value == float('inf')
        assert remote.describe('real_time_factor').additional_constraints == \
            'greater than 0 (not equal)'
        refused = remote.set_value('clock_every_ticks', 0)   # it used to kill plant_sim
        assert not refused.successful and 'clock_every_ticks' in refused.reason
        refused = remote.set_value('real_time_factor', 0.0)
        assert not refused.successful
        assert refused.reason == 'plant_sim: real_time_factor: must be > 0, got 0'
        assert node.get_parameter('clock_every_ticks').value == 5
        assert node.get_parameter('real_time_factor').value == 1.0
        assert remote.set_value('clock_every_ticks', 1).successful
        assert node.config['clock_every_ticks'] == 1
    finally:
        remote.close()
        node.destroy_node()
    # Start-up values (-p, --params-file) go through the same checks.
    with pytest.raises(ConfigError, match='^plant_sim: real_time_factor: must be > 0, got 0$'):
        PlantSim(cli_args=ros_args(case='case1', real_time_factor=0.0), context=context)
    with pytest.raises(InvalidParameterValueException, match='clock_every_ticks'):
        PlantSim(cli_args=ros_args(case='case1', clock_every_ticks=0), context=context)


def test_read_only_parameters_cannot_change_in_flight(context):
    node = PlantSim(cli_args=ros_args(case='case1'), context=context)
    try:
        result = node.set_parameters([Parameter('case', value='case2')])[0]
        assert not result.successful and 'read-only' in result.reason
        ok = node.set_parameters([Parameter('real_time_factor', value=2.0)])[0]
        assert ok.successful
        bad = node.set_parameters([Parameter('real_time_factor', value=-1.0)])[0]
        assert not bad.successful and node.get_parameter('real_time_factor').value == 2.0
    finally:
        node.destroy_node()


# A composed lockstep flight equals the offline runner to the bit: test/analysis/test_report.py
# (its bags, case 2 with NASMC among them, are composed flights; one flight of that case
# here too was 15 000 more ticks of the suite for the same check).


def test_a_free_running_composed_flight_keeps_wall_time_and_accounts_for_every_tick(
        tmp_path, domain_id):
    # Every node in this one process, free-running at 1x: 1 s of flight takes 1 s of wall
    # time whatever the machine does, and each tick is either on time or in the bag's late
    # runs; the states the plant passed over catching up are the only ones missing.
    import time
    import yaml
    from quad_ftc.bag import open_bag
    case = tmp_path / 'hover.yaml'
    case.write_text(yaml.safe_dump({
        'name': 'hover', 'duration_s': 1.0,
        'reference': {'kind': 'roll_profile', 'position_m': [0.0, 0.0, 1.0],
                      'roll_steps_deg': [[0.0, 0.0]]},
        'initial_state': {'position_m': [0.0, 0.0, 1.0]}, 'faults': []}))
    plan = FlightPlan(case, CONFIG / 'masmc.yaml', default_flight_file(), tmp_path / 'bag',
                      lockstep=False, real_time_factor=1.0)
    start = time.monotonic()
    fly_composed(plan, domain_id=domain_id, timeout_s=120, discovery_range='OFF')
    assert time.monotonic() - start >= 1.0
    with open_bag(tmp_path / 'bag') as bag:
        statuses = [{kv.key: kv.value for kv in msg.status[0].values}
                    for _, _, msg in bag.decoded(topics=['/quad/plant_sim/status'])]
        states = bag.topics['/quad/state'].count
    from quad_ftc.graph.schedule import parse_runs
    late = [k for s in statuses for first, last in parse_runs(s.get('late_runs_ended', ''))
            for k in range(first, last + 1)]
    final = statuses[-1]
    assert statuses[0]['mode'] == 'free-running' and final['ticks'] == '500'
    assert len(late) == len(set(late)) == int(final['late_ticks'])
    assert states == 500 - int(final['unpublished_ticks'])


def _provenance_of(context, node, timeout_s=10.0):
    """Return the provenance ``node`` published (latched), read by a node of this process."""
    import time
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String
    import yaml
    reader = rclpy.create_node('test_provenance_reader', context=context)
    got = []
    reader.create_subscription(String, '/quad/provenance', lambda msg: got.append(msg.data),
                               QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                                          durability=DurabilityPolicy.TRANSIENT_LOCAL))
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(reader)
    executor.add_node(node)
    try:
        deadline = time.monotonic() + timeout_s
        while not got and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert got, f'no provenance from {node.get_name()} in {timeout_s:g} s'
        return yaml.safe_load(got[0])
    finally:
        executor.shutdown()
        reader.destroy_node()


WORLD_TOPICS = ('/quad/state/truth', '/quad/imu', '/quad/wind', '/quad/rotor_speed')


def _published(node):
    return {name for name, _ in node.get_publisher_names_and_types_by_node(
        node.get_name(), node.get_namespace())}


def test_plant_sim_publishes_no_world_topic_nor_parameter_in_the_ideal_world(context):
    # The ideal world (the default) flies today's code: no truth, IMU, wind or rotor speed
    # topic, and a provenance without the world's parameters (so its bags keep their bytes).
    node = PlantSim(cli_args=ros_args(case='case1'), context=context)
    try:
        assert node.world is None and node.in_world is None
        published = _published(node)
        assert '/quad/state' in published and not published & set(WORLD_TOPICS)
        provenance = _provenance_of(context, node)
        assert 'world' not in provenance['parameters']
        assert 'world_entropy' not in provenance['parameters']
        assert not {'world_yaml', 'world_entropy', 'numpy_version'} & set(provenance)
    finally:
        node.destroy_node()


def test_plant_sim_in_a_world_publishes_its_sensors_and_records_its_provenance(context):
    import numpy as np
    from quad_ftc.core.model.sensors import ACCEL, GYRO, WHITE_SIGMA
    from quad_ftc.core.model.vehicle import load_vehicle
    from quad_ftc.core.sim.runner import run_case
    from quad_ftc.core.sim.scenario import load_case, load_controller, load_flight
    from quad_ftc.core.sim.world import load_world
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import Imu
    node = PlantSim(cli_args=ros_args(case='case1', world='px4_sitl', world_entropy='[3]'),
                    context=context)
    try:
        assert node.world.name == 'px4_sitl' and node.entropy == (3,)
        assert set(WORLD_TOPICS) <= _published(node)
        provenance = _provenance_of(context, node)
        assert provenance['parameters']['world'] == 'px4_sitl'
        assert provenance['parameters']['world_entropy'] == [3]
        assert provenance['world_yaml'] == load_world('px4_sitl').text
        assert provenance['world_entropy'] == [3]
        assert provenance['numpy_version'] == np.__version__
        # Tick 0's IMU message: the sample ClosedLoop logs for the same seed, in base_link,
        # no orientation, the white noise's per-sample variance on each diagonal.
        imu = deserialize_message(node.sensed[1][1], Imu)
        offline, _ = run_case(load_case('case1'), load_controller('masmc'), load_flight(),
                              load_vehicle(), compiled=False, world=load_world('px4_sitl'),
                              entropy=(3,))
        w, a = imu.angular_velocity, imu.linear_acceleration
        assert (w.x, w.y, w.z, a.x, a.y, a.z) == tuple(offline.imu[0])
        assert imu.header.frame_id == 'base_link'
        assert (imu.header.stamp.sec, imu.header.stamp.nanosec) == (0, 0)
        assert imu.orientation_covariance[0] == -1.0
        constants = node.in_world.arrays.imu
        dt_s = 1.0 / load_flight().attitude_rate_hz   # sigma_d = N / sqrt(dt), PX4's plugin
        assert np.isclose(np.sqrt(imu.angular_velocity_covariance[0]), 1.8665e-4 / np.sqrt(dt_s))
        for covariance, row in ((imu.angular_velocity_covariance, GYRO),
                                (imu.linear_acceleration_covariance, ACCEL)):
            variance = float(constants[row, WHITE_SIGMA]) ** 2
            assert list(covariance) == [variance if i in (0, 4, 8) else 0.0 for i in range(9)]
    finally:
        node.destroy_node()


def test_a_bad_world_or_entropy_is_refused_in_one_line(context, tmp_path):
    with pytest.raises(ConfigError, match=r'^plant_sim: world_entropy\[1\]: must be >= 0, '
                                          r'got -1$'):
        PlantSim(cli_args=ros_args(case='case1', world='px4_sitl', world_entropy='[1, -1]'),
                 context=context)
    with pytest.raises(ConfigError, match="^plant_sim: .*'no_such_world'"):
        PlantSim(cli_args=ros_args(case='case1', world='no_such_world'), context=context)
    odd = tmp_path / 'odd.yaml'   # a delay that is no whole number of 2 ms ticks
    odd.write_text('name: odd\nodometry: {delay_s: 0.003}\n')
    with pytest.raises(ConfigError, match=r'^plant_sim: .*odometry.delay_s: 0.003 s is not a '
                                          r'whole number of attitude ticks'):
        PlantSim(cli_args=ros_args(case='case1', world=str(odd)), context=context)
