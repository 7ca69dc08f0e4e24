"""``python -m quad_ftc.cli``: the ``quad-ftc`` command."""

import sys

from quad_ftc.cli import main

sys.exit(main())
