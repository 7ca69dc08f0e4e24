"""Optional numba compilation of the few hot numeric kernels.

The plant's RK4 step is the one place plain Python is too slow (about 40x real time at
1 kHz). ``jit`` compiles it with numba when available; ``QUAD_FTC_NO_JIT=1`` runs the same
source as plain Python (slower, same equations) for debugging.
"""

import os

try:
    if os.environ.get('QUAD_FTC_NO_JIT') == '1':
        raise ImportError('disabled by QUAD_FTC_NO_JIT')
    import numba
except ImportError:  # pragma: no cover - numba is a pinned dependency
    numba = None

JIT_ENABLED = numba is not None


def jit(function):
    """Compile ``function`` in nopython mode, cached on disk; identity without numba."""
    if numba is None:
        return function
    # fastmath stays off: IEEE semantics keep runs bit-identical across processes.
    return numba.njit(cache=True, fastmath=False)(function)
