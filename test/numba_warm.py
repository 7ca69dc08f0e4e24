"""numba's disk cache, filled once: the kernels the nodes and the CLI's offline flight call.

conftest runs ``warm_numba_cache`` in the test process before the first graph flight; the
colcon test runs this file as a script in its built workspace, whose installed copy has a
cache of its own (numba keys its cache by the source file's path, so the checkout's cache
does not serve the installed modules). Everything is imported inside the functions, so that
the script's imports resolve to the environment it runs in (the installed copy there).
"""

import contextlib
import fcntl
import hashlib
from pathlib import Path
import tempfile


@contextlib.contextmanager
def cache_lock():
    """Hold a lock of this package copy's numba cache while the block runs.

    pytest-xdist's workers each warm the cache at their start: the first compiles and
    writes it, the others wait here and then load what it wrote (instead of compiling the
    same kernels at once on two cores).
    """
    import quad_ftc
    package = str(Path(quad_ftc.__file__).resolve().parent)
    tag = hashlib.sha256(package.encode()).hexdigest()[:16]
    with open(Path(tempfile.gettempdir()) / f'quad_ftc_numba_warm_{tag}.lock', 'w') as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        yield


def warm_numba_cache(worlds=True, offline_laws=()):
    """Compile (or load) every kernel a graph node compiles; then each offline law's flight.

    The nodes' kernels: the paper's laws and active_ftc (runner's warm-ups, which every node
    runs before "ready"), and with ``worlds`` one world tick on each plant (plant_sim's
    world). With ``offline_laws``: the one-call flight kernel (what ``quad-ftc sim`` flies)
    for each law, on a two-tick hover.
    """
    from quad_ftc.core.jit import JIT_ENABLED
    if not JIT_ENABLED:
        return
    from quad_ftc.core.model.vehicle import load_vehicle
    from quad_ftc.core.sim.runner import (ClosedLoop, run_case, warm_up_active_ftc_kernels,
                                          warm_up_kernels)
    from quad_ftc.core.sim.scenario import (case_from_mapping, load_case, load_controller,
                                            load_flight)
    from quad_ftc.core.sim.world import load_world
    with cache_lock():
        warm_up_kernels()
        warm_up_active_ftc_kernels()
        world = load_world('px4_sitl')   # plant_sim's world tick, on either plant
        for case, law in (('case2', 'masmc'), ('case5', 'active_ftc')) if worlds else ():
            loop = ClosedLoop(load_case(case), load_controller(law), load_flight(),
                              load_vehicle(), world, (0,))
            loop.step(0)
            loop.step(1)
        flight = load_flight()
        hover = case_from_mapping({
            'name': 'warm-up', 'duration_s': 2.0 / flight.attitude_rate_hz,
            'reference': {'kind': 'roll_profile', 'position_m': [0.0, 0.0, 1.0],
                          'roll_steps_deg': [[0.0, 0.0]]},
            'initial_state': {'position_m': [0.0, 0.0, 1.0]}, 'faults': []}, '<warm-up>')
        for law in offline_laws:
            run_case(hover, load_controller(law), flight, load_vehicle())


if __name__ == '__main__':
    import sys
    # The colcon test's nodes fly no world: only the nodes' kernels and the laws named.
    warm_numba_cache(worlds=False, offline_laws=sys.argv[1:])
