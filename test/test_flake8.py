"""Style: ament_flake8's own settings (99 columns, single quotes, Google import order)."""

from pathlib import Path

from ament_flake8.main import main_with_errors

ROOT = Path(__file__).resolve().parents[1]
SOURCES = ['quad_ftc', 'test', 'bench', 'launch', 'setup.py']


def test_flake8():
    paths = [str(ROOT / p) for p in SOURCES if (ROOT / p).exists()]
    rc, errors = main_with_errors(argv=paths)
    assert rc == 0, f'{len(errors)} flake8 errors:\n' + '\n'.join(errors)
