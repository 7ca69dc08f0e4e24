"""Where the package's data files (config/) are, in a checkout and once installed."""

import os
from pathlib import Path
import sys

_PACKAGE_DIR = Path(__file__).resolve().parents[2]   # quad_ftc/


def config_dir():
    """Find ``config/``: $QUAD_FTC_CONFIG_DIR, the checkout's, or share/quad_ftc/'s.

    A checkout (or ``pip install -e``) uses the repository's own files; a colcon or pip
    install puts them under ``<prefix>/share/quad_ftc/config`` (setup.py data_files).
    """
    override = os.environ.get('QUAD_FTC_CONFIG_DIR')
    candidates = [Path(override)] if override else []
    candidates.append(_PACKAGE_DIR.parent / 'config')
    # <prefix>/lib/python3.X/site-packages/quad_ftc -> <prefix>
    if len(_PACKAGE_DIR.parents) > 3:
        candidates.append(_PACKAGE_DIR.parents[3] / 'share' / 'quad_ftc' / 'config')
    candidates.append(Path(sys.prefix) / 'share' / 'quad_ftc' / 'config')
    for candidate in candidates:
        if (candidate / 'vehicle.yaml').is_file():
            return candidate
    raise FileNotFoundError('quad_ftc: cannot find its config/ directory (looked in '
                            + ', '.join(str(c) for c in candidates) + ')')
