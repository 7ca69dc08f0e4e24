"""The campaign report's statistics: the survival band and the detector's ROC points."""

import math

import pytest
from quad_ftc.campaign.report import detector_points, wilson_interval, write_campaign_report
from quad_ftc.campaign.run import run_campaign
from quad_ftc.campaign.spec import campaign_from_mapping


@pytest.mark.parametrize('kept, flights, low, high', [
    # Wilson (1927), z = 1.96: the textbook values (Newcombe 1998, table I: 0/10, 10/10)
    (0, 10, 0.0, 0.2775),
    (10, 10, 0.7225, 1.0),
    (5, 5, 0.5655, 1.0),
    (50, 100, 0.4038, 0.5962),
])
def test_the_wilson_interval_is_the_textbook_one(kept, flights, low, high):
    band = wilson_interval(kept, flights)
    assert band == pytest.approx((low, high), abs=5e-5)


def test_the_wilson_interval_narrows_as_one_over_root_n():
    # Its half-width tends to z sqrt(p (1 - p) / n): 4x the flights, half the width.
    widths = [wilson_interval(n // 2, n) for n in (400, 1600)]
    ratio = (widths[0][1] - widths[0][0]) / (widths[1][1] - widths[1][0])
    assert ratio == pytest.approx(2.0, rel=1e-2)
    assert all(math.isnan(v) for v in wilson_interval(0, 0))


def _row(controller, threshold, false_alarms, faults, delay):
    return {'controller': controller, 'threshold': threshold, 'false_alarms': false_alarms,
            'fault_events': faults, 'detection_delay_s': delay}


def test_detector_points_are_the_false_alarm_share_and_the_delays_of_each_setting():
    rows = [_row('active_ftc', 5.0, 2, 0, None), _row('active_ftc', 5.0, 0, 0, None),
            _row('active_ftc', 5.0, 0, 1, 0.010), _row('active_ftc', 5.0, 1, 1, 0.030),
            _row('active_ftc', 8.0, 0, 0, None), _row('active_ftc', 8.0, 0, 1, 0.040),
            _row('active_ftc', 8.0, 0, 1, None),
            _row('masmc', 5.0, None, 1, None)]   # a law without the detector: no point
    points = {p['setting']: p for p in detector_points(rows, ['threshold'])}
    assert set(points) == {(5.0,), (8.0,)}
    low, high = points[(5.0,)], points[(8.0,)]
    assert (low['flights'], low['false_alarm_rate'], low['missed']) == (4, 0.5, 0.0)
    assert low['delay_median_s'] == pytest.approx(0.020)
    assert low['delay_p95_s'] == pytest.approx(0.010 + 0.95 * 0.020)
    assert (high['false_alarm_rate'], high['missed']) == (0.0, 0.5)
    assert high['delay_median_s'] == 0.040


def test_a_detector_threshold_sweep_draws_the_detector_figure(tmp_path):
    # Two thresholds of the detector on a total loss at 1 s (ideal world, 1.3 s flights):
    # each setting a point, both detect the loss within the 150 ms the issue asks.
    campaign = campaign_from_mapping({
        'name': 'roc', 'base': {'case': 'case5'}, 'controllers': ['active_ftc'],
        'grid': {'case.duration_s': {'values': [1.3]},
                 'case.faults[0].onset_s': {'values': [1.0]},
                 'controller.detector_alarm_loss': {'values': [0.05, 0.2]}}}, '<roc>')
    table = run_campaign(campaign, tmp_path / 'out', workers=1)
    rows = table.to_pylist()
    points = detector_points(rows, [campaign.columns['controller.detector_alarm_loss']])
    assert len(points) == 2
    assert all(0.0 < p['delay_median_s'] < 0.150 and p['missed'] == 0.0 for p in points)
    page, _ = write_campaign_report(campaign, table, tmp_path / 'report')
    assert (tmp_path / 'report' / 'roc_detector.png').stat().st_size > 10_000
    assert 'id="detector"' in page.read_text(encoding='utf-8')
