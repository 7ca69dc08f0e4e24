"""active_ftc through the node graph: the fault_detector node, the switch, the bag, the report.

Case 5 flies once in the composed graph (every node in this process) and is shared by the
tests that read its bag; the executables are flown once, one process per node, on a short
total loss.
"""

from pathlib import Path

from conftest import fly_composed_bags, offline_flight, ros_args
import numpy as np
import pytest
from quad_ftc.analysis.bag_log import read_flight, score_bag
from quad_ftc.analysis.report import (figures_for, group_by_case, load_flights, spinning_flight,
                                      write_report)
from quad_ftc.bag import open_bag, validate_bag
from quad_ftc.core.config.paths import config_dir
from quad_ftc.core.model.vehicle import load_vehicle
from quad_ftc.core.score.metrics import scorecard
from quad_ftc.core.sim.runner import run_case
from quad_ftc.core.sim.scenario import load_case, load_controller, load_flight
from quad_ftc.core.sim.world import load_world
from quad_ftc.graph.topics import recorded_in
from quad_ftc.launcher import default_flight_file, FlightPlan, fly
import yaml

pytestmark = pytest.mark.graph

CASE5 = config_dir() / 'cases' / 'case5.yaml'
SHORT_LOSS = """
name: short_loss
duration_s: 2.5
plant_model: rigid_body
reference:
  kind: waypoints
  waypoints: [[0.0, 0.0, 0.0, 1.0]]
initial_state: {position_m: [0.0, 0.0, 1.0]}
faults: [{rotor: 3, loss: 1.0, onset_s: 1.0}]
"""


@pytest.fixture(scope='module')
def case5_bags(tmp_path_factory):
    """Case 5 through the composed graph with active_ftc, and with MASMC alone."""
    out = tmp_path_factory.mktemp('case5')
    return fly_composed_bags(out, [('active_ftc', CASE5, 'active_ftc'),
                                   ('masmc', CASE5, 'masmc')])


def test_case5_through_the_graph_is_quad_ftc_sim_to_the_bit(case5_bags):
    for law in ('active_ftc', 'masmc'):
        flight, vehicle, card = score_bag(case5_bags[law])
        log, offline = offline_flight('case5', law)
        assert flight.log.equals(log), law   # every column, active_ftc's included
        assert {k: v for k, v in card.items() if k not in ('wall_time_s', 'bag')} == \
            {k: v for k, v in offline.items() if k != 'wall_time_s'}
    assert flight.log.effectiveness_estimate is None   # MASMC alone: no detector


def test_the_bag_records_the_estimate_the_diagnostics_and_the_active_law(case5_bags):
    summary = validate_bag(case5_bags['active_ftc'])
    ticks = 15000
    assert set(summary['topics']) == {t.name for t in recorded_in('active_ftc')}
    assert summary['topics']['/quad/rotor_effectiveness_estimate'] == ticks
    # The law at start, and once at the switch, 28 ms after the loss at 5 s (the IMU
    # detector's filter, fit and persistence: docs/model.md §12).
    with open_bag(case5_bags['active_ftc']) as bag:
        laws = [(t, list(m.position)) for topic, t, m in bag.decoded()
                if topic == '/quad/attitude_controller/active_law']
        statuses = [m for topic, _, m in bag.decoded()
                    if topic == '/quad/fault_detector/status']
    assert laws == [(0, [0.0, 0.0]), (5_028_000_000, [1.0, 2.0])]
    # A status each simulated second and on each change; the last: rotor 2 at total loss.
    assert 31 <= len(statuses) <= 40
    levels = [int.from_bytes(s.level, 'little') if isinstance(s.level, bytes) else int(s.level)
              for s in statuses[-1].status]
    assert levels == [0, 2, 0, 0]   # OK, ERROR (rotor 2), OK, OK
    # MASMC's bag has none of active_ftc's topics.
    assert set(validate_bag(case5_bags['masmc'])['topics']) == \
        {t.name for t in recorded_in('masmc')}


def test_the_report_draws_the_spinning_flight(case5_bags, tmp_path):
    page, figures, cards = write_report([case5_bags['active_ftc'], case5_bags['masmc']],
                                        tmp_path / 'report')
    group = group_by_case(load_flights([case5_bags['active_ftc']]))['case5']
    assert tuple(figures['case5']) == figures_for(group)   # the paper's six and this one
    assert figures['case5']['spinning_flight'].is_file()
    assert 'spinning_flight' in Path(page).read_text()
    assert [c['reduced_attitude_from_s'] for c in cards] == [5.028, None]
    # The curves are the bag's numbers: rotor 2's estimate and its applied effectiveness.
    from quad_ftc.analysis.report import load_pyplot
    plt = load_pyplot()
    fig = spinning_flight(plt, 'case5', group)
    log = group[0].flight.log
    estimate_axis = fig.axes[4]
    drawn = [line.get_ydata() for line in estimate_axis.get_lines()]
    assert any(np.array_equal(d, log.effectiveness_estimate[:, 1]) for d in drawn)
    assert any(np.array_equal(d, log.effectiveness[:, 1]) for d in drawn)
    # A colour per rotor, named in the legend; the law's span and the band named too.
    from quad_ftc.analysis.report import ROTOR_COLOURS
    assert [line.get_color() for line in estimate_axis.get_lines()][:8] == [
        c for c in ROTOR_COLOURS for _ in range(2)]   # estimate, applied; then the fault
    labels = [t.get_text() for t in fig.legends[0].texts]
    assert [f'rotor {i} (estimate solid, applied dashed)' for i in (1, 2, 3, 4)] == \
        [label for label in labels if label.startswith('rotor ')]
    assert {'0.3 m recovery band', 'fault onset',
            'active_ftc: reduced-attitude law flying'} <= set(labels)
    plt.close(fig)


def test_the_executables_fly_active_ftc_one_process_per_node(tmp_path, domain_id):
    # A total loss of rotor 3 at 1 s, through the real executables (fault_detector among
    # them) in px4_sitl: the detector node reads /quad/imu and models the world's rotor
    # lag and delay, and the flight is quad-ftc sim's, to the bit.
    case = tmp_path / 'short_loss.yaml'
    case.write_text(SHORT_LOSS)
    plan = FlightPlan(case, config_dir() / 'active_ftc.yaml', default_flight_file(),
                      tmp_path / 'bag', world='px4_sitl', entropy=(1,))
    assert plan.nodes() == ('recorder', 'fault_injector', 'fault_detector',
                            'attitude_controller', 'position_controller', 'plant_sim')
    fly(plan, domain_id=domain_id, timeout_s=300)
    flight = read_flight(tmp_path / 'bag')
    vehicle = load_vehicle()
    log, _ = run_case(load_case(case), load_controller('active_ftc'), load_flight(), vehicle,
                      world=load_world('px4_sitl'), entropy=(1,))
    assert flight.log.equals(log)
    card = scorecard(flight.log, vehicle, 'short_loss', 'active_ftc', has_network=True)
    assert card['faults'][0]['isolated_rotor'] == 3
    assert 1.0 < card['reduced_attitude_from_s'] <= 1.05
    assert card['false_alarms'] == 0
    with open_bag(tmp_path / 'bag') as bag:
        detector = yaml.safe_load(bag.custom_data['quad_ftc/parameters/fault_detector'])
    assert detector['parameters']['world'] == 'px4_sitl'


def test_the_detector_node_reads_the_active_ftc_file_and_the_case_plant(context):
    from quad_ftc.core.control.detection import DetectorParams
    from quad_ftc.nodes.fault_detector import FaultDetectorNode
    from rclpy.exceptions import InvalidParameterValueException
    config = config_dir()
    node = FaultDetectorNode(cli_args=ros_args(config / 'flight.yaml', config / 'active_ftc.yaml',
                                               case='case5'), context=context)
    try:
        assert node.plant_model == 'rigid_body'   # case 5 names it; flight.yaml says paper
        assert node.detector.params == DetectorParams()
    finally:
        node.destroy_node()
    with pytest.raises(InvalidParameterValueException, match='detector_alarm_loss'):
        FaultDetectorNode(cli_args=ros_args(detector_alarm_loss=1.5), context=context)


def test_the_attitude_controller_does_not_switch_to_or_from_active_ftc_in_flight(context):
    from quad_ftc.nodes.attitude_controller import AttitudeControllerNode
    from rclpy.parameter import Parameter
    node = AttitudeControllerNode(cli_args=ros_args(config_dir() / 'masmc.yaml'), context=context)
    try:
        result = node.set_parameters([Parameter('controller', value='active_ftc')])[0]
        assert not result.successful and 'read-only' in result.reason   # no law switches
        assert node.controller.smc.name == 'masmc'
    finally:
        node.destroy_node()
    node = AttitudeControllerNode(cli_args=ros_args(config_dir() / 'active_ftc.yaml'),
                                  context=context)
    try:
        assert node.controller.uses_detector and node.controller.name == 'active_ftc'
    finally:
        node.destroy_node()
