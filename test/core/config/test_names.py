"""Names from files and the command line stay names: no path written leaves its folder.

A campaign's ``name`` becomes campaigns/NAME/, a case's ``name`` bags/CASE_LAW_TIME/, a
bag's recorded case name a figure's file name, and every path reaches the nodes as a ROS 2
parameter (``-p out:=PATH``, read as YAML). Each is either accepted, and the path it makes
stays inside its folder and reaches the node unchanged, or refused in one line that names
the field and says the rule.
"""

import os
from pathlib import Path
import subprocess
import sys
import time

from hypothesis import event, given, HealthCheck, settings, strategies as st
import pytest
from quad_ftc.analysis.report import _slug
from quad_ftc.campaign.run import campaign_from_resolved, default_out_dir, load_resolved
from quad_ftc.campaign.spec import load_campaign
from quad_ftc.core.config.names import MAX_NAME_BYTES, name_problem, safe_name
from quad_ftc.core.config.parse import ConfigError, parse_yaml
from quad_ftc.core.sim.scenario import case_from_mapping, load_case
from quad_ftc.launcher import _ros_text, default_out
import yaml

VENV_BIN = Path(sys.executable).parent
MAX_LINE = 400
CASE = {'name': 'hover', 'duration_s': 1.0,
        'reference': {'kind': 'roll_profile', 'position_m': [0.0, 0.0, 1.0],
                      'roll_steps_deg': [[0.0, 0.0]]},
        'initial_state': {'position_m': [0.0, 0.0, 1.0]}, 'faults': []}

GOOD = ['case2', 'rotor_loss', 'my case (v2)', 'ünïcode-π', '.hidden', 'a.b', 'x' * 100,
        'v1.2+rc', '~home', '-dash', "it's"]
BAD = {'': 'empty', '.': "is '.'", '..': "holds '..'", '../../etc/evil': 'separator',
       '/etc/evil': 'absolute', '\\\\server\\share': 'absolute', 'C:evil': 'absolute',
       'a/b': "separator '/'", 'a\\b': 'separator', 'a..b': "holds '..'",
       'line\nbreak': 'U+000A', 'nul\x00': 'U+0000', 'tab\t': 'U+0009', 'esc\x1b[2J': 'U+001B',
       'rtl\u202eexe.txt': 'U+202E', 'para\u2029': 'U+2029', 'bad\udcff': 'U+DCFF',
       'x' * 101: '101 UTF-8 bytes', 'é' * 51: '102 UTF-8 bytes'}


def _one_line(exc):
    text = str(exc)
    assert '\n' not in text and len(text) <= MAX_LINE, text
    return text


@pytest.mark.parametrize('name', GOOD)
def test_a_name_is_accepted_and_stays_one_path_component(name):
    assert safe_name(name, 'f: name') == name
    assert Path('campaigns', name).parent == Path('campaigns')
    assert os.path.normpath(os.path.join('campaigns', name)) == os.path.join('campaigns', name)


@pytest.mark.parametrize('name, problem', BAD.items())
def test_a_path_or_a_control_character_is_refused_in_one_line_with_the_rule(name, problem):
    with pytest.raises(ConfigError) as refused:
        safe_name(name, 'evil.yaml: name')
    text = _one_line(refused.value)
    assert text.startswith('evil.yaml: name: '), text
    assert problem in text, text
    # The rule, and what is allowed.
    for part in ("no '/' or '\\'", "no '..'", 'no control characters', 'not empty',
                 'letters, digits, spaces'):
        assert part in text, (part, text)


def _campaign_file(tmp_path, name):
    case = tmp_path / 'hover.yaml'
    case.write_text(yaml.safe_dump(CASE))
    path = tmp_path / 'evil.yaml'
    path.write_text(yaml.safe_dump({'name': name, 'base': {'case': str(case)},
                                    'controllers': ['masmc']}))
    return path


def test_a_campaign_named_like_a_path_is_refused_naming_the_field(tmp_path):
    path = _campaign_file(tmp_path, '../../etc/evil')
    with pytest.raises(ConfigError) as refused:
        load_campaign(path)
    assert _one_line(refused.value).startswith(
        f"{path}: name: '../../etc/evil': holds the path separator '/'; a name is not a path"
    ), refused.value


def test_a_recorded_campaign_named_like_a_path_is_refused_too(tmp_path):
    # campaign.yaml of a results directory is a file too: `campaign report` writes
    # DIR/report/NAME_FIGURE.png from its name.
    record = tmp_path / 'results' / 'campaign.yaml'
    record.parent.mkdir()
    record.write_text(yaml.safe_dump({'name': '../x', 'source': 'x.yaml', 'campaign': {
        'name': '../x', 'base': {'case': 'case1'}}, 'bases': [], 'controllers': []}))
    with pytest.raises(ConfigError) as refused:
        load_resolved(record.parent)
    assert f'{record}: campaign: name: ' in _one_line(refused.value), refused.value
    with pytest.raises(ConfigError):
        campaign_from_resolved({'campaign': {'name': '/abs', 'base': {}}}, 'c.yaml')


def test_a_case_named_like_a_path_is_refused_and_bag_names_stay_in_bags(tmp_path):
    with pytest.raises(ConfigError) as refused:
        case_from_mapping({**CASE, 'name': '../../outside'}, 'c.yaml')
    assert _one_line(refused.value).startswith('c.yaml: name: '), refused.value
    path = tmp_path / 'c.yaml'
    path.write_text(yaml.safe_dump({**CASE, 'name': 'a\x1bb'}))
    with pytest.raises(ConfigError, match='U[+]001B'):
        load_case(path)   # `quad-ftc fly`, `rerun` (the bag's case file) both load so
    # The composition checks again: a name that did not come through a file.
    assert default_out('case2', 'masmc').parent == Path('bags')
    for case, law in (('../x', 'masmc'), ('case2', 'a/b'), ('', 'masmc')):
        with pytest.raises(ConfigError, match='bags/CASE_LAW_TIME'):
            default_out(case, law)


def test_a_bags_recorded_case_name_makes_one_short_file_name():
    # The report's figures are named from whatever case name a bag records.
    for text in ('../../etc/evil', '/abs', 'a\nb', 'x' * 300, 'ü' * 300, 42, None):
        slug = _slug(text)
        assert Path(slug).name == slug and '/' not in slug and len(slug) <= 50, slug
        assert len(f'{slug}_attitude_tracking.png'.encode()) <= 255
    assert _slug('case2') == 'case2'


# -- properties --------------------------------------------------------------------------

hostile = st.one_of(
    st.text(max_size=120),
    st.lists(st.sampled_from(['..', '.', '/', '\\', 'a', 'é', '\n', '\x00', ' ', 'C:', '~',
                              '\u202e', 'x' * 40, ':', '#', "'", '"', '*', '[', '\udcff']),
             max_size=8).map(''.join))


@settings(max_examples=400, deadline=None)
@given(hostile)
def test_any_string_is_a_name_inside_its_folder_or_refused_in_one_line(text):
    try:
        name = safe_name(text, 'f.yaml: name')
    except ConfigError as exc:
        event('refused')
        _one_line(exc)
        assert name_problem(text) is not None
        return
    event('accepted')
    for folder in ('campaigns', 'bags', '/results'):
        joined = os.path.join(folder, name)
        assert os.path.dirname(os.path.normpath(joined)) == folder, joined
        assert os.path.basename(os.path.normpath(joined)) == name, joined
    assert len(name.encode('utf-8')) <= MAX_NAME_BYTES
    out = default_out(name, 'active_ftc')
    assert out.parent == Path('bags') and len(f'{out.name}.report'.encode()) <= 255


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(hostile)
def test_any_campaign_name_is_loaded_inside_campaigns_or_refused_in_one_line(tmp_path, text):
    try:
        campaign = load_campaign(_campaign_file(tmp_path, text))
    except ConfigError as exc:
        event('refused')
        _one_line(exc)
        return
    event('accepted')
    out = default_out_dir(campaign)
    assert out.parent == Path('campaigns') and out.name == campaign.name == text


@settings(max_examples=300, deadline=None)
@given(st.one_of(st.text(max_size=60), hostile))
def test_a_path_reaches_a_node_as_the_same_string_or_is_refused(text):
    # `-p out:=PATH` is YAML to rcl: `bags/run #2` would be read as `bags/run`.
    try:
        written = _ros_text(Path(text) if text and '\x00' not in text else text)
    except ConfigError as exc:
        event('refused')
        _one_line(exc)
        return
    event('quoted' if written != str(Path(text) if text else text) else 'plain')
    expected = str(Path(text)) if text and '\x00' not in text else text
    try:
        assert parse_yaml(written, 'p') == expected, written
    except ConfigError:
        pytest.fail(f'{written!r}: not readable as YAML')


def test_paths_that_yaml_reads_otherwise_are_quoted_and_plain_ones_are_not():
    assert _ros_text(Path('/bags/case2_masmc_20260101_000000')) == \
        '/bags/case2_masmc_20260101_000000'
    assert _ros_text('masmc') == 'masmc'
    assert _ros_text(Path('bags/run #2')) == "'bags/run #2'"
    assert _ros_text('123') == "'123'"
    assert _ros_text(Path("it's: here")) == "'it''s: here'"
    assert _ros_text(2.5) == '2.5' and _ros_text(False) == 'false'


# -- the command line --------------------------------------------------------------------

def _tree(root):
    return sorted(str(p.relative_to(root)) for p in Path(root).rglob('*'))


def test_campaign_run_of_a_hostile_name_exits_with_one_line_and_writes_nothing(tmp_path):
    work = tmp_path / 'a' / 'b'     # ../../etc/evil would be tmp_path/etc/evil
    work.mkdir(parents=True)
    _campaign_file(work, '../../etc/evil')
    before = _tree(tmp_path)
    start = time.monotonic()
    result = subprocess.run([str(VENV_BIN / 'quad-ftc'), 'campaign', 'run', 'evil.yaml'],
                            cwd=work, capture_output=True, text=True, timeout=120,
                            env={**os.environ, 'PYTHONDONTWRITEBYTECODE': '1'})
    assert result.returncode == 2, result.stdout + result.stderr
    assert result.stdout == ''
    assert result.stderr.count('\n') == 1, result.stderr
    assert result.stderr.startswith(
        "quad-ftc: error: evil.yaml: name: '../../etc/evil': holds the path separator '/'; "
        "a name is not a path: not empty, no '/' or '\\', no '..'"), result.stderr
    assert _tree(tmp_path) == before, 'a refused campaign wrote files'
    assert not (tmp_path / 'etc').exists()
    assert time.monotonic() - start < 120
