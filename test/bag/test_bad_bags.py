"""Damaged bags never crash the tools and never score wrong: a sweep of corruptions.

Every damaged copy of a real flight bag is scored: the tool either refuses it with one line
naming the problem (exit 2, no traceback) or scores it to exactly the original numbers.
A corruption that changes the numbers without an error would be the worst outcome.
"""

import json
import shutil

from conftest import fly_short_case, short_case
import pytest
from quad_ftc.cli import main
import yaml

CASE = short_case('tiny', duration_s=1.0, fault_onset_s=0.5, roll_step_s=0.2)


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    """Record a real one-second flight (MASMC) through the graph, in one process."""
    return fly_short_case(tmp_path_factory.mktemp('tiny'), CASE)['masmc']


def _score(path, capfd):
    """(exit status, scorecard or None, stderr) of `quad-ftc score PATH --json`."""
    rc = main(['score', str(path), '--json'])
    captured = capfd.readouterr()
    return rc, (json.loads(captured.out) if rc == 0 else None), captured.err


def _assert_refused_or_exact(path, original, capfd, what):
    rc, card, err = _score(path, capfd)
    assert rc in (0, 2), (what, rc, err)
    assert 'Traceback' not in err, (what, err)
    if rc == 2:
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith('quad-ftc: error: '), (what, err)
        assert str(path) in lines[0] or path.name in lines[0], (what, err)   # names the bag
        return 'refused'
    card.pop('bag')
    assert card == original, what
    return 'exact'


def test_flipped_bytes_anywhere_are_refused_or_harmless(bag, tmp_path, capfd):
    rc, original, _ = _score(bag, capfd)
    assert rc == 0
    original.pop('bag')
    mcap = next(bag.glob('*.mcap'))
    data = mcap.read_bytes()
    outcomes = {}
    # 64 offsets spread over the whole file (header, chunks, indexes, summary, footer) and
    # the first and last 16 bytes, where the magic and the footer live.
    offsets = sorted(set(list(range(0, 16)) + list(range(len(data) - 16, len(data)))
                         + [len(data) * i // 64 for i in range(64)]))
    for offset in offsets:
        damaged = tmp_path / f'flip_{offset}'
        shutil.copytree(bag, damaged)
        corrupt = bytearray(data)
        corrupt[offset] ^= 0xFF
        (damaged / mcap.name).write_bytes(bytes(corrupt))
        outcome = _assert_refused_or_exact(damaged, original, capfd, f'byte {offset}')
        outcomes[outcome] = outcomes.get(outcome, 0) + 1
        shutil.rmtree(damaged)
    # Chunks are most of the file and CRC-checked: most flips must be caught.
    assert outcomes.get('refused', 0) > len(offsets) // 2, outcomes


def test_truncation_at_any_length_is_refused_with_a_repair_hint(bag, tmp_path, capfd):
    mcap = next(bag.glob('*.mcap'))
    data = mcap.read_bytes()
    for fraction in (0.0, 0.001, 0.05, 0.3, 0.5, 0.9, 0.999):
        damaged = tmp_path / f'cut_{fraction}'
        shutil.copytree(bag, damaged)
        (damaged / mcap.name).write_bytes(data[:int(len(data) * fraction)])
        rc, _, err = _score(damaged, capfd)
        assert rc == 2 and len(err.strip().splitlines()) == 1, (fraction, err)
        assert 'Traceback' not in err
        assert 'empty' in err or 'truncated' in err or 'not an MCAP' in err, (fraction, err)


def test_damaged_metadata_yaml_is_named(bag, tmp_path, capfd):
    cases = {
        'garbage': '{[: not yaml',
        'not_a_mapping': '- 1\n- 2\n',
        'no_information': 'something_else: {}\n',
        'other_storage': yaml.safe_dump({'rosbag2_bagfile_information': {
            'storage_identifier': 'sqlite3', 'relative_file_paths': ['x.db3']}}),
        'missing_file': yaml.safe_dump({'rosbag2_bagfile_information': {
            'storage_identifier': 'mcap', 'relative_file_paths': ['gone.mcap']}}),
    }
    for name, text in cases.items():
        damaged = tmp_path / name
        shutil.copytree(bag, damaged)
        (damaged / 'metadata.yaml').write_text(text)
        rc, _, err = _score(damaged, capfd)
        assert rc == 2 and len(err.strip().splitlines()) == 1, (name, err)
        assert 'metadata.yaml' in err and 'Traceback' not in err, (name, err)


def test_missing_metadata_yaml_scores_from_the_mcap_records(bag, tmp_path, capfd):
    # A complete MCAP carries rosbag2's own record and the custom data: nothing is lost.
    rc, original, _ = _score(bag, capfd)
    damaged = tmp_path / 'no_metadata'
    shutil.copytree(bag, damaged)
    (damaged / 'metadata.yaml').unlink()
    rc, card, err = _score(damaged, capfd)
    assert rc == 0, err
    for key in ('bag',):
        card.pop(key), original.pop(key)
    assert card == original
    assert card['case'] == 'tiny' and card['controller'] == 'masmc'   # provenance kept


def test_validate_and_repair_never_crash_on_a_damaged_header_or_footer(bag, tmp_path, capfd):
    from quad_ftc.bag import BagError, validate_bag
    mcap = next(bag.glob('*.mcap'))
    data = mcap.read_bytes()
    # The header record (its opcode, length and strings) and the footer: a flipped length
    # there once asked for exabytes or read past the buffer.
    for offset in list(range(8, 48)) + list(range(len(data) - 40, len(data))):
        damaged = tmp_path / f'flip_{offset}'
        shutil.copytree(bag, damaged)
        corrupt = bytearray(data)
        corrupt[offset] ^= 0xFF
        (damaged / mcap.name).write_bytes(bytes(corrupt))
        with pytest.raises(BagError):
            validate_bag(damaged)
        rc = main(['bag', 'repair', str(damaged), '--out', str(tmp_path / f'fixed_{offset}')])
        err = capfd.readouterr().err
        assert rc in (0, 2) and 'Traceback' not in err, (offset, err)
        shutil.rmtree(damaged)
