"""quad_ftc: fault-tolerant quadrotor control research on ROS 2 (Nguyen & Hong 2019)."""

from pathlib import Path
import subprocess

__version__ = '0.1.0'


def git_revision():
    """Return the package checkout's git revision (with -dirty), or 'unknown'."""
    here = Path(__file__).resolve().parent   # a checkout: its git revision
    try:
        rev = subprocess.run(['git', '-C', str(here), 'rev-parse', 'HEAD'], capture_output=True,
                             text=True, timeout=5)
        if rev.returncode:
            return 'unknown'
        dirty = subprocess.run(['git', '-C', str(here), 'status', '--porcelain',
                                '--untracked-files=no'], capture_output=True, text=True,
                               timeout=5).stdout.strip()
        return rev.stdout.strip() + ('-dirty' if dirty else '')
    except (OSError, subprocess.SubprocessError):
        return 'unknown'
