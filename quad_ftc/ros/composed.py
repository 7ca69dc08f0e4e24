"""The whole graph in one process: the same node classes, topics and QoS, one executor.

Like a ROS 2 component container: no process boundary, so a tick costs far less. Used by
``quad-ftc fly --composed`` and by the single-process node tests. Each node gets exactly the
``--ros-args`` that ``quad-ftc fly`` gives its process.
"""

import os
import signal
import time

from quad_ftc.core.paths import config_dir
from quad_ftc.launcher import claim_domain_id
from quad_ftc.recording import RecordingFailed
from quad_ftc.ros.common import node_class
import rclpy
from rclpy.experimental import EventsExecutor


def fly_composed(plan, domain_id=None, timeout_s=None, discovery_range=None, stats=None,
                 progress=None):
    """Fly ``plan`` with every node in this process; return the wall time [s].

    ``stats``, a dict, receives plant_sim's per-tick wall-time summary under 'latency';
    ``progress`` (an analysis.progress.Progress of total 1) follows the flight.
    """
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if not os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE'):
        os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(config_dir() / 'fastdds_localhost.xml')
    if discovery_range:
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = discovery_range
    lock = None
    if domain_id is None and 'ROS_DOMAIN_ID' not in os.environ:
        domain_id, lock = claim_domain_id()
    if domain_id is not None:
        os.environ['ROS_DOMAIN_ID'] = str(domain_id)
    context = rclpy.Context()
    rclpy.init(args=[], context=context,
               signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    stop = []
    previous = {s: signal.signal(s, lambda signum, _f: stop.append(signum))
                for s in (signal.SIGINT, signal.SIGTERM)}
    nodes = {}
    executor = EventsExecutor(context=context)
    start = time.monotonic()
    try:
        for name in plan.nodes():
            nodes[name] = node_class(name)(cli_args=plan.arguments(name), context=context)
            executor.add_node(nodes[name])
        plant, recorder = nodes['plant_sim'], nodes.get('recorder')
        show = progress is not None and progress.enabled
        while not stop and not plant.done:
            executor.spin_once(timeout_sec=0.05)
            if recorder is not None and recorder.write_error:
                plant.done = True   # the flight stops as a finished one does; raised below
            if show:
                progress.update(plant.k / plant.n_ticks)
            if timeout_s and time.monotonic() - start > timeout_s:
                raise TimeoutError(f'the flight did not finish in {timeout_s:g} s')
        if stop:
            raise KeyboardInterrupt
        if plant.exit_code:
            raise RuntimeError('plant_sim ended the flight with an error (see its log)')
        if stats is not None:
            stats['latency'] = plant.latency_summary()
        return time.monotonic() - start
    finally:
        spin = (lambda timeout_s: executor.spin_once(timeout_sec=timeout_s))
        for name in reversed(list(nodes)):   # the recorder last: it drains the rest
            nodes[name].drain(spin)
            nodes[name].on_shutdown()
        # Destroyed only once nothing spins: a flight stopped mid-way (a full disk) still has
        # messages queued for every node, and a callback on a destroyed node raises.
        for node in nodes.values():
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if lock:
            lock.close()
        if not stop:
            _raise_if_recording_failed(nodes)   # closing the bag can fail too


def _raise_if_recording_failed(nodes):
    """Raise RecordingFailed with the recorder's one line if it could not write the bag."""
    recorder = nodes.get('recorder')
    if recorder is not None and recorder.write_error:
        raise RecordingFailed(recorder.write_error)
