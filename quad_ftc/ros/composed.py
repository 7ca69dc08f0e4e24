"""The whole graph in one process: the same node classes, topics and QoS, one executor.

Like a ROS 2 component container: no process boundary, so a tick costs far less. Used by
``quad-ftc fly --composed`` and by the single-process node tests. Each node gets exactly the
``--ros-args`` that ``quad-ftc fly`` gives its process.
"""

import time

from quad_ftc.graph.environment import flight_domain, use_ros_environment
from quad_ftc.recording import RecordingFailed
from quad_ftc.ros.common import node_class, RosSession


def fly_composed(plan, domain_id=None, timeout_s=None, discovery_range=None, stats=None,
                 progress=None):
    """Fly ``plan`` with every node in this process; return the wall time [s].

    ``stats``, a dict, receives plant_sim's per-tick wall-time summary under 'latency';
    ``progress`` (an analysis.progress.Progress of total 1) follows the flight. This
    process's ROS 2 environment is set as the launcher sets each node's (and stays so).
    """
    with flight_domain(domain_id) as domain:
        use_ros_environment(domain, discovery_range)
        with RosSession() as session:
            start = time.monotonic()
            nodes = {name: session.add(node_class(name)(cli_args=plan.arguments(name),
                                                        context=session.context))
                     for name in plan.nodes()}   # the recorder first: it drains last
            plant = nodes['plant_sim']
            show = progress is not None and progress.enabled
            recorder = nodes.get('recorder')

            def each():
                if recorder is not None and recorder.write_error:
                    plant.done = True   # the flight stops as a finished one does; raised below
                if show:
                    progress.update(plant.k / plant.n_ticks)

            session.spin_until(lambda: plant.done, timeout_s, 'the flight', each)
            wall_s = time.monotonic() - start
            if stats is not None:
                stats['latency'] = plant.latency_summary()
        # Leaving the session closed the bag, which can fail too.
        if session.stop:
            raise KeyboardInterrupt
        if recorder is not None and recorder.write_error:
            raise RecordingFailed(recorder.write_error)
        if plant.exit_code:
            raise RuntimeError('plant_sim ended the flight with an error (see its log)')
        return wall_s
