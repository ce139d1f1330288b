"""Runs to compare: over DDS with every sample kept, and the offline loop's states."""


from pendulum3d_ros.core.simulation import dt_nanoseconds
from pendulum3d_ros.core.simulation import simulate


def run_keeping_samples(scenario: str = 'upright', *, progress=False, during=None, **fields):
    """Run RunSpec(scenario, **fields) over DDS with a monitor that keeps every sample."""
    from pendulum3d_ros.ros.launch import run_node_set
    from pendulum3d_ros.ros.node_set import NodeSet
    nodes = NodeSet.load(scenario, monitor=True, monitor_samples=True, **fields)
    return run_node_set(nodes, progress=progress, during=during)


def offline_states(scenario, switches=None):
    result = simulate(scenario, switches=switches)
    dt_ns = dt_nanoseconds(scenario.dt)
    return {k * dt_ns: (p, w) for k, (p, w) in enumerate(zip(result.series.p, result.series.w))}
