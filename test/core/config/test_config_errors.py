"""Bad input: one clear line naming the file and the field, exit status 2, no traceback."""

import os
from pathlib import Path
import subprocess
import sys
import textwrap

import pytest

from quad_ftc.cli import main
from quad_ftc.core.config.parse import ConfigError
from quad_ftc.core.config.paths import config_dir
from quad_ftc.core.sim.scenario import load_case

CASE2 = (config_dir() / 'cases' / 'case2.yaml').read_text()
MASMC = (config_dir() / 'masmc.yaml').read_text()
MASMC_ROBUST = (config_dir() / 'masmc_robust.yaml').read_text()
FLIGHT = (config_dir() / 'flight.yaml').read_text()
VEHICLE = (config_dir() / 'vehicle.yaml').read_text()


def _write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


# (which option, file text, the words the one-line message must contain)
BAD_INPUTS = [
    ('case', CASE2.replace('loss: 0.5', 'loss: 1.5'), ['faults[0].loss', '<= 1', '1.5']),
    ('case', CASE2.replace('rotor: 2', 'rotor: 5'), ['faults[0].rotor', '1, 2, 3, 4']),
    ('case', CASE2.replace('duration_s: 30.0', 'duration_s: -30.0'),
     ['duration_s', '> 0']),
    ('case', CASE2.replace('duration_s:', 'duraton_s:'),
     ['duraton_s', 'unknown key', "did you mean 'duration_s'"]),
    ('case', CASE2.replace('onset_s: 14.0', 'onset: 14.0'), ['faults[0].onset', 'unknown']),
    ('case', CASE2.replace('- [10.0, 0.0]', '- [1.0, 0.0]'),
     ['reference.roll_steps_deg[2]', 'must not decrease', '1 after 5']),
    ('case', CASE2 + '\n  - {rotor: 1, loss: 0.2, onset_s: 5.0, end_s: 2.0}\n',
     ['faults[1].end_s', 'after onset_s']),
    ('case', 'name: [unclosed\n', ['malformed YAML', 'line']),
    ('case', '- just\n- a list\n', ['expected a mapping']),
    ('case', CASE2.replace('inertia_scale: 1.2', "inertia_scale: 'big'"),
     ['inertia_scale', 'expected a number']),
    ('controller', MASMC.replace('[50.0, 50.0, 50.0]          # beta_i',
                                 '[50.0, -50.0, 50.0]          # beta_i'),
     ['reaching_gain_beta[1]', '>= 0', '-50']),
    ('controller', MASMC.replace('controller: masmc', 'controller: pid'),
     ['controller', 'nasmc, masmc', 'pid']),
    ('controller', MASMC.replace('surface_slope_c:', 'surface_slope:'),
     ['surface_slope', "did you mean 'surface_slope_c'"]),
    ('controller', MASMC.replace('rbf_widths: [2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0]',
                                 'rbf_widths: [1.0, 1.0]'),
     ['rbf_widths', 'one width per centre']),
    ('controller', 'controller: masmc\n', ['ros__parameters']),
    # The paper's law flies unmodified: a bounded-adaptation term is refused, not ignored.
    ('controller', MASMC + '    switching_leakage_sigma: [0.01, 0.01, 0.01]\n',
     ['switching_leakage_sigma', 'only for', 'masmc_robust', "paper's law"]),
    # dt alpha2 sigma = 0.002 s * 150 * 5 s = 1.5: the Euler step overshoots the fixed point.
    ('controller', MASMC_ROBUST.replace('switching_leakage_sigma: [0.004, 0.004, 0.004]',
                                        'switching_leakage_sigma: [5.0, 0.004, 0.004]'),
     ['switching_leakage_sigma', 'dt alpha sigma', '1.5']),
    ('controller', MASMC_ROBUST.replace('boundary_layer_rad_s: [1.0, 1.0, 1.0]',
                                        'boundary_layer_rad_s: [1.0, 0.0, 1.0]'),
     ['boundary_layer_rad_s[1]', '> 0']),
    ('controller', MASMC_ROBUST.replace('network_weight_max: [20.0, 20.0, 20.0]',
                                        'network_weight_max: [20.0, 20.0, -20.0]'),
     ['network_weight_max[2]', '>= 0']),
    ('flight', FLIGHT.replace('physics_rate_hz: 1000.0', 'physics_rate_hz: -1000.0'),
     ['physics_rate_hz', '>= 0.001']),
    ('flight', FLIGHT.replace('attitude_rate_hz: 500.0', 'attitude_rate_hz: 300.0'),
     ['attitude_rate_hz', 'whole multiple']),
    ('flight', FLIGHT.replace('position_kp: [6.0, 6.0, 6.0]', 'position_kp: [6.0, 6.0]'),
     ['position_kp', 'expected 3 numbers']),
    ('vehicle', VEHICLE.replace('mass_kg: 0.65', 'mass_kg: -0.65'), ['mass_kg', '>= 0.001']),
    ('vehicle', VEHICLE.replace('rotor_thrust_max_n: 6.0', 'rotor_thrust_max_n: 1.0'),
     ['rotor_thrust_max_n', 'cannot lift']),
]


@pytest.mark.parametrize('option, text, words', BAD_INPUTS,
                         ids=[f'{i:02d}-{b[0]}' for i, b in enumerate(BAD_INPUTS)])
def test_bad_configuration_is_one_clear_line(tmp_path, capsys, option, text, words):
    bad = _write(tmp_path, f'bad_{option}.yaml', text)
    argv = ['sim', '--case', str(bad) if option == 'case' else 'case1']
    if option != 'case':
        argv += [f'--{option}', str(bad)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert str(bad) in err, f'the message must name the file: {err}'
    for word in words:
        assert word in err, f'{word!r} missing from: {err}'


def test_unknown_case_and_controller_names_list_the_known_ones(capsys):
    assert main(['sim', '--case', 'case9']) == 2
    assert 'case1, case2, case3, case4' in capsys.readouterr().err
    assert main(['sim', '--case', 'case1', '--controller', 'smc']) == 2
    err = capsys.readouterr().err
    assert "unknown controller 'smc'" in err and 'masmc' in err


def test_a_missing_file_is_named(capsys, tmp_path):
    missing = tmp_path / 'nope.yaml'
    assert main(['sim', '--case', str(missing)]) == 2
    assert str(missing) in capsys.readouterr().err


def test_the_library_raises_config_error_too(tmp_path):
    bad = _write(tmp_path, 'c.yaml', CASE2.replace('loss: 0.5', 'loss: -0.1'))
    with pytest.raises(ConfigError, match=r'faults\[0\]\.loss: must be >= 0'):
        load_case(bad)


@pytest.mark.slow
def test_the_real_command_prints_no_traceback(tmp_path):
    bad = _write(tmp_path, 'bad.yaml', CASE2.replace('rotor: 2', 'rotor: 0'))
    done = subprocess.run([sys.executable, '-m', 'quad_ftc.cli', 'sim', '--case', str(bad)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert 'Traceback' not in done.stderr
    assert done.stderr.strip() == (f'quad-ftc: error: {bad}: faults[0].rotor: expected one '
                                   f'of 1, 2, 3, 4, got 0')
    assert done.stdout == ''


@pytest.mark.slow
def test_json_scorecard_has_the_documented_keys():
    out = subprocess.run([sys.executable, '-m', 'quad_ftc.cli', 'sim', '--case', 'case1',
                          '--controller', 'nasmc', '--json'], capture_output=True, text=True,
                         timeout=120, check=True, cwd=Path(__file__).parents[3])
    import json
    card = json.loads(out.stdout)
    for key in ('case', 'controller', 'sim_time_s', 'wall_time_s', 'roll_rmse_pre_fault_deg',
                'roll_rmse_post_fault_deg', 'roll_peak_error_post_fault_deg',
                'recovery_time_s', 'altitude_drop_m', 'position_rmse_m'):
        assert key in card
    assert card['case'] == 'case1' and card['controller'] == 'nasmc'
    assert card['sim_time_s'] == 30.0


# -- hostile and odd files: still one line, never a traceback, bounded time and memory ------

ODD_INPUTS = [
    ('case', CASE2.replace('duration_s: 30.0', 'duration_s: 1.0e6'),
     ['duration_s', 'attitude ticks', 'at most 2000000', 'MB']),
    ('case', CASE2.replace('duration_s: 30.0', 'duration_s: 0.001').split('faults:')[0],
     ['duration_s', 'shorter than one attitude tick', '2 ms']),
    ('flight', FLIGHT.replace('physics_rate_hz: 1000.0', 'physics_rate_hz: 1.0e9'),
     ['physics_rate_hz', '<= 1e+06']),
    ('case', CASE2.replace('position_m: [0.0, 0.0, 1.0]', 'position_m: [0.0, 0.0, 1.0e300]', 1),
     ['reference.position_m[2]', '<= 10000']),
    ('case', CASE2.replace('inertia_scale: 1.2', 'inertia_scale: 1.0e-320'),
     ['inertia_scale', '>= 0.001']),
    ('controller', MASMC.replace('rbf_widths: [2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0]',
                                 'rbf_widths: [1.0e-200, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0]'),
     ['rbf_widths[0]', '>= 0.001']),
    ('case', CASE2.replace('duration_s: 30.0\n', 'duration_s: 30.0\nduration_s: 31.0\n'),
     ['duplicate key', 'duration_s', 'lines']),
    ('case', CASE2.replace('kind: roll_profile', 'kind: roll_profil'),
     ['reference.kind', 'roll_profile, waypoints', 'roll_profil']),
    ('controller', MASMC.replace('[50.0, 50.0, 50.0]          # beta_i',
                                 '[50, 50, 50]          # beta_i'),
     ['reaching_gain_beta[0]', 'integer', 'write 50.0']),
    ('case', CASE2.replace('position_m: [0.0, 0.0, 1.0]', 'position_m: [0.0, 0.0, -1.0]', 1),
     ['reference.position_m', 'below the ground plane']),
    ('case', '[' * 100000, ['nested deeper than 64 levels']),
    ('case', 'a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1]\n' + ''.join(
        f'a{i}: &a{i} [{", ".join([f"*a{i - 1}"] * 9)}]\n' for i in range(1, 10)),
     ['aliases expand to more than 100000 values']),
    ('case', 'name: &x [*x]\n', ['recursive alias']),
]


@pytest.mark.parametrize('option, text, words', ODD_INPUTS,
                         ids=[f'{i:02d}-{b[0]}' for i, b in enumerate(ODD_INPUTS)])
def test_odd_and_hostile_files_are_one_short_line(tmp_path, capsys, option, text, words):
    import resource
    import time
    bad = tmp_path / f'odd_{option}.yaml'
    bad.write_text(text)
    argv = ['sim', '--case', str(bad) if option == 'case' else 'case1']
    if option != 'case':
        argv += [f'--{option}', str(bad)]
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    start = time.monotonic()
    assert main(argv) == 2
    assert time.monotonic() - start < 5.0
    # ru_maxrss is in KiB on Linux: an alias bomb must not blow memory up.
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 200 * 1024
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and len(err) <= 300, err
    assert str(bad) in err
    for word in words:
        assert word in err, f'{word!r} missing from: {err}'


def test_files_that_are_not_text_say_what_they_are(tmp_path, capsys):
    import os
    binary = tmp_path / 'binary.yaml'
    binary.write_bytes(b'name: x\x00\x01\x02')
    latin = tmp_path / 'latin1.yaml'
    latin.write_bytes('name: caf\u00e9\n'.encode('latin-1'))
    empty = tmp_path / 'empty.yaml'
    empty.write_text('\n  \n')
    fifo = tmp_path / 'pipe.yaml'
    os.mkfifo(fifo)
    folder = tmp_path / 'folder.yaml'
    folder.mkdir()
    for path, words in ((binary, ['binary file', 'NUL byte at offset 7']),
                        (latin, ['not UTF-8 text', '0xe9']),
                        (empty, ['empty file']),
                        (fifo, ['FIFO']),
                        (folder, ['directory']),
                        (Path('/dev/null'), ['device'])):
        assert main(['sim', '--case', str(path)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and str(path) in err, err
        for word in words:
            assert word in err, f'{word!r} missing from: {err}'


def test_unknown_controller_lists_only_controllers(capsys):
    assert main(['sim', '--case', 'case1', '--controller', 'pid']) == 2
    err = capsys.readouterr().err
    assert 'known: active_ftc, masmc, masmc_robust, nasmc, nasmc_robust;' in err
    for not_a_controller in ('flight', 'vehicle'):
        assert not_a_controller not in err


@pytest.mark.slow
def test_ros_number_forms_are_numbers(tmp_path, capsys):
    case = tmp_path / 'sci.yaml'
    case.write_text(CASE2.replace('duration_s: 30.0', 'duration_s: 3e0')
                    .replace('onset_s: 14.0', 'onset_s: 1e0'))
    controller = tmp_path / 'sci_masmc.yaml'
    controller.write_text(MASMC.replace('[50.0, 50.0, 50.0]          # beta_i',
                                        '[5e1, 5.0e1, 50.0]          # beta_i'))
    assert main(['sim', '--case', str(case), '--controller', str(controller), '--json']) == 0
    import json
    card = json.loads(capsys.readouterr().out)
    assert card['sim_time_s'] == 3.0 and card['faults'][0]['onset_s'] == 1.0


@pytest.mark.slow
def test_a_bad_domain_id_is_one_short_line(tmp_path, monkeypatch):
    # Not the 102 numbers argparse's choices would list; the environment's checked alike.
    done = subprocess.run([sys.executable, '-m', 'quad_ftc.cli', 'fly', '--case', 'case1',
                           '--domain-id', '200'], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and done.stderr.splitlines()[-1] == \
        "quad-ftc fly: error: argument --domain-id: expected an integer 0..101, got '200'"
    assert len(done.stderr) < 1000
    env = {**os.environ, 'ROS_DOMAIN_ID': 'abc'}
    done = subprocess.run([sys.executable, '-m', 'quad_ftc.cli', 'fly', '--case', 'case1',
                           '--out', str(tmp_path / 'bag')], capture_output=True, text=True,
                          timeout=60, env=env)
    assert done.returncode == 2 and done.stderr == (
        'quad-ftc: error: ROS_DOMAIN_ID (from the environment): expected an integer 0..101, '
        "got 'abc'\n")
    assert not (tmp_path / 'bag').exists()


@pytest.mark.slow
def test_a_real_time_factor_of_zero_is_refused_before_the_flight(tmp_path):
    # It used to fly, and plant_sim died 6 s in (ZeroDivisionError).
    done = subprocess.run([sys.executable, '-m', 'quad_ftc.cli', 'fly', '--case', 'case1',
                           '--free-running', '--real-time-factor', '0', '--out',
                           str(tmp_path / 'bag')], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr == 'quad-ftc: error: --real-time-factor: must be > 0, got 0\n'
    assert not (tmp_path / 'bag').exists() and not (tmp_path / 'bag.logs').exists()
