"""quad-ftc report: every figure of cases 1-4 from real bags, overlays, the HTML page.

The page is rendered in headless Chromium, which must say every figure loaded.
"""

import html
import io
import json
from pathlib import Path
import re
import shutil
import subprocess

from conftest import CHROMIUM, CHROMIUM_FLAGS, fly_composed_bags, offline_flight
import numpy as np
import pytest
from quad_ftc.analysis.bag_log import read_flight
from quad_ftc.analysis.progress import Progress
from quad_ftc.analysis.report import (fault_estimate, FIGURES, group_by_case, load_flights,
                                      positions, roll_tracking, sliding_surfaces)
from quad_ftc.cli import main
from quad_ftc.core.config.paths import config_dir
from quad_ftc.core.model.dynamics import ROLL, Z

# Both kinds of reference (a roll profile: cases 1-2; waypoints: case 3, whose figures are
# case 4's kinds too: case 4 is case 3's flight with other faults, 100 s more of the suite).
FLIGHTS = [(f'case{n}_masmc', config_dir() / 'cases' / f'case{n}.yaml', 'masmc')
           for n in (1, 2, 3)] + [('case2_nasmc', config_dir() / 'cases' / 'case2.yaml',
                                   'nasmc')]
CASES_IN_REPORT = 3   # its figures are per case


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    """Graph flights of cases 1-3 with MASMC, and case 2 with NASMC too."""
    return fly_composed_bags(tmp_path_factory.mktemp('bags'), FLIGHTS)


@pytest.fixture(scope='module')
def report(bags, tmp_path_factory):
    """One report of all five bags (the CLI, as a user runs it)."""
    out = tmp_path_factory.mktemp('report')
    order = ['case1_masmc', 'case2_nasmc', 'case2_masmc', 'case3_masmc']
    assert main(['report', *(str(bags[name]) for name in order), '--out', str(out)]) == 0
    return out


def _png_pixels(path):
    from matplotlib import image
    return image.imread(path)


def test_every_figure_of_every_case_is_written_and_drawn(report):
    for case in ('case1', 'case2', 'case3'):
        for name in FIGURES:
            path = report / f'{case}_{name}.png'
            assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n', path
            pixels = _png_pixels(path)
            assert pixels.shape[0] > 500 and pixels.shape[1] > 700, path
            # Drawn, not blank: a plotted figure has thousands of non-white pixels.
            ink = np.count_nonzero(np.min(pixels[:, :, :3], axis=2) < 0.9)
            assert ink > 5000, (path, ink)


def test_every_composed_flight_is_the_offline_flight_to_the_bit(bags):
    # Every node in one process, lockstep: the same core in the same step order as the
    # offline runner, so the same log, every column (also what the report draws from).
    for name, case_file, law in FLIGHTS:
        flight = read_flight(bags[name])
        log, _ = offline_flight(case_file.stem, law)
        assert flight.log.equals(log), name
        assert (flight.case_name, flight.controller_name) == (case_file.stem, law)


def test_report_scorecards_equal_the_offline_flights(report):
    cards = json.loads((report / 'scorecards.json').read_text())
    assert [(c['case'], c['controller']) for c in cards] == [
        ('case1', 'masmc'), ('case2', 'nasmc'), ('case2', 'masmc'), ('case3', 'masmc')]
    for card in cards:
        _, offline = offline_flight(card['case'], card['controller'])
        for key, value in offline.items():
            if key != 'wall_time_s':
                assert card[key] == value, (card['case'], card['controller'], key)
    text = (report / 'scorecards.txt').read_text()
    assert 'case2 nasmc' in text and 'case2 masmc' in text


def test_overlay_draws_each_bag_with_its_controller_and_the_logged_numbers(bags):
    from quad_ftc.analysis.report import load_pyplot
    plt = load_pyplot()
    groups = group_by_case(load_flights([bags['case2_nasmc'], bags['case2_masmc']]))
    assert list(groups) == ['case2']
    group = groups['case2']
    fig = roll_tracking(plt, 'case2', group)
    labels = [t.get_text() for t in fig.legends[0].texts]
    # Every labelled line of every panel once: the fault line and the band have a name too.
    assert labels == ['setpoint', 'nasmc', 'masmc', 'fault onset', '±0.1° recovery band']
    top = fig.axes[0]
    for f in group:   # the curve is the bag's roll, in degrees, not a resampled copy
        line = next(line for line in top.lines if line.get_label() == f.label)
        np.testing.assert_array_equal(line.get_xdata(), f.flight.log.t_s)
        np.testing.assert_array_equal(line.get_ydata(),
                                      np.degrees(f.flight.log.state[:, ROLL]))
    plt.close(fig)
    # Only MASMC has a network: its estimate is drawn, NASMC shows the true term alone.
    fig = fault_estimate(plt, 'case2', group)
    labels = [t.get_text() for t in fig.legends[0].texts]
    assert labels == ['nasmc: true f', 'masmc: estimate W^T V', 'masmc: true f',
                      'fault onset']
    estimate = next(line for line in fig.axes[0].lines
                    if line.get_label() == 'masmc: estimate W^T V')
    np.testing.assert_array_equal(estimate.get_ydata(), group[1].flight.log.fault_estimate[:, 0])
    plt.close(fig)
    # Case 2 regulates altitude only: x and y say so and have no reference to drift from.
    fig = positions(plt, 'case2', group)
    grid = np.array(fig.axes).reshape(3, 2)
    assert [ax.get_ylabel() for ax in grid[:, 0]] == ['x [m], not regulated',
                                                      'y [m], not regulated', 'z [m]']
    assert [[line.get_label() for line in ax.lines if line.get_label() == 'reference']
            for ax in grid[:, 0]] == [[], [], ['reference']]
    assert fig.get_suptitle().endswith('(x, y not regulated: altitude and roll only)')
    plt.close(fig)
    fig = sliding_surfaces(plt, 'case2', group)
    assert [ax.get_ylabel() for ax in np.array(fig.axes).reshape(3, 2)[:, 1]] == [
        'Γ̂_roll [rad/s²]', 'Γ̂_pitch [rad/s²]', 'Γ̂_yaw [rad/s²]']   # eq. 17: it adds to e''
    plt.close(fig)


def test_position_figure_zooms_at_each_fault(bags):
    from quad_ftc.analysis.report import load_pyplot, ZOOM_AFTER_S, ZOOM_BEFORE_S
    plt = load_pyplot()
    group = group_by_case(load_flights([bags['case3_masmc']]))['case3']
    fig = positions(plt, 'case3', group)
    # Case 3: faults at 50 s and 70 s, so a full-flight column and two zoom columns.
    grid = np.array(fig.axes).reshape(3, 3)
    assert [ax.get_title() for ax in grid[0, 1:]] == ['fault at 50 s', 'fault at 70 s']
    for col, onset in ((1, 50.0), (2, 70.0)):
        assert grid[2, col].get_xlim() == pytest.approx((onset - ZOOM_BEFORE_S,
                                                         onset + ZOOM_AFTER_S))
        # The z zoom holds the whole dip: the lowest altitude in the window is in view.
        log = group[0].flight.log
        window = (log.t_s >= onset - ZOOM_BEFORE_S) & (log.t_s <= onset + ZOOM_AFTER_S)
        low, high = grid[2, col].get_ylim()
        assert low < np.min(log.state[window, Z]) and high > np.max(log.state[window, Z])
    plt.close(fig)


def test_html_page_is_self_contained_and_holds_scorecard_and_provenance(report, bags):
    page = (report / 'report.html').read_text()
    sources = re.findall(r'src="([^"]*)"', page)
    assert len(sources) == CASES_IN_REPORT * len(FIGURES)
    assert all(s.startswith('data:image/png;base64,') for s in sources)
    # Nothing to fetch: no links, no remote scripts or styles, no URLs at all.
    assert not re.search(r'https?://|<link|@import|<script src', page)
    # Each bag's provenance, verbatim: the case file it flew (case 3: faults at 50 and 70 s).
    case_yaml = (config_dir() / 'cases' / 'case3.yaml').read_text()
    assert 'quad_ftc/case_yaml' in page and html.escape(case_yaml) in page
    _, card = offline_flight('case2', 'nasmc')
    assert f'<td>{card["roll_rmse_post_fault_deg"]:.4f}</td>' in page


def test_html_page_renders_every_figure_in_headless_chromium(report, tmp_path):
    assert Path(CHROMIUM).is_file(), (
        f'{CHROMIUM} is missing: `make test` installs Debian chromium before the tests')
    # A copy elsewhere proves no figure is read from the PNG files beside the page.
    page = tmp_path / 'alone.html'
    shutil.copy(report / 'report.html', page)
    try:
        result = subprocess.run(
            [CHROMIUM, *CHROMIUM_FLAGS, f'--user-data-dir={tmp_path / "profile"}',
             '--virtual-time-budget=10000', '--dump-dom', page.as_uri()],
            capture_output=True, text=True, timeout=180)
    except subprocess.TimeoutExpired as exc:
        raise AssertionError(f'headless Chromium did not print the page in 180 s; its '
                             f'stderr ends: {(exc.stderr or b"")[-2000:]!r}') from None
    assert result.returncode == 0, result.stderr[-2000:]
    dom = result.stdout
    total = CASES_IN_REPORT * len(FIGURES)
    assert f'data-figures-loaded="{total}/{total}"' in dom, dom[-500:]
    assert dom.count('data-loaded="yes"') == total
    assert 'class="figure-failed"' not in dom


def test_same_bags_give_the_same_figures(bags, report, tmp_path, capfd):
    capfd.readouterr()
    assert main(['report', str(bags['case1_masmc']), '--out', str(tmp_path)]) == 0
    # The CLI under a test runner (stderr is a pipe): no progress bar, only the one summary
    # line, on stdout (checked on this report rather than on a third one of the same bag).
    captured = capfd.readouterr()
    assert captured.err == '' and captured.out.startswith('report: ')
    for name in FIGURES:
        assert (tmp_path / f'case1_{name}.png').read_bytes() == \
            (report / f'case1_{name}.png').read_bytes(), name


def test_report_of_a_bad_bag_is_one_line_and_writes_nothing(tmp_path, capfd):
    (tmp_path / 'empty').mkdir()
    assert main(['report', str(tmp_path / 'empty'), '--out', str(tmp_path / 'out')]) == 2
    err = capfd.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'not a bag' in err, err
    assert not (tmp_path / 'out' / 'report.html').exists()


def test_progress_bar_draws_on_a_terminal_and_is_silent_otherwise():
    class Terminal(io.StringIO):
        def isatty(self):
            return True

    screen = Terminal()
    with Progress(4, 'drawing', stream=screen, min_interval_s=0.0) as bar:
        for _ in range(4):
            bar.advance()
    frames = screen.getvalue().split('\r')
    assert frames[-1].startswith('drawing [') and '100%' in frames[-1]
    assert any(' 50% ' in f for f in frames)
    piped = io.StringIO()
    with Progress(4, 'drawing', stream=piped) as bar:
        bar.advance(4)
    assert piped.getvalue() == ''   # the CLI's report on a pipe: test_same_bags_give_...


def test_fly_with_report_draws_the_flights_it_just_flew(tmp_path, domain_id, monkeypatch,
                                                        capfd):
    import yaml
    case = {'name': 'short', 'duration_s': 2.0,
            'reference': {'kind': 'roll_profile', 'position_m': [0.0, 0.0, 1.0],
                          'roll_steps_deg': [[0.0, 0.0], [0.5, 5.0]]},
            'initial_state': {'position_m': [0.0, 0.0, 1.0]},
            'faults': [{'rotor': 2, 'loss': 0.4, 'onset_s': 1.0}]}
    (tmp_path / 'short.yaml').write_text(yaml.safe_dump(case))
    monkeypatch.chdir(tmp_path)   # default bags/ go under the test's own directory
    assert main(['fly', '--case', 'short.yaml', '--controller', 'nasmc', '--controller',
                 'masmc', '--composed', '--json', '--report', 'rep']) == 0
    printed = json.loads(capfd.readouterr().out)
    written = json.loads((tmp_path / 'rep' / 'scorecards.json').read_text())
    assert [c['controller'] for c in written] == ['nasmc', 'masmc']
    for flown, drawn in zip(printed, written):
        for key, value in flown.items():
            if key not in ('wall_time_s', 'bag_messages'):
                assert drawn[key] == value, key
    assert sorted(p.name for p in (tmp_path / 'rep').glob('*.png')) == sorted(
        f'short_{name}.png' for name in FIGURES)
