"""Runs to compare: over DDS with every sample kept, and the offline loop's states."""


from pendulum3d_ros.core.simulation import dt_nanoseconds
from pendulum3d_ros.core.simulation import simulate
from pendulum3d_ros.core.summary import RunSummary, SETTLE_TOL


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


#: The metric keys of a run's summary, in order (`simulate --json`'s last columns).
METRIC_KEYS = ('settling_time_s', 'attitude_error_at_tc', 'final_attitude_error',
               'max_sliding_norm', 'peak_torque_norm', 'overshoot_pct', 'torque_tv_after_settle')
#: The keys of a run's whole summary, in order (`simulate --json`, `run --json`, `bag metrics`).
SUMMARY_KEYS = ('scenario', 'controller', 'integrator', 'dt', 'duration', 'laws', 'steps',
                'unjoined', 'wall_time_s') + METRIC_KEYS


def summarize_series(t, x1, s, u, T_c: float, settle_tol: float = SETTLE_TOL) -> dict:
    """Return the metrics of whole series: a `RunSummary` fed every sample."""
    summary = RunSummary(T_c, settle_tol)
    for sample in zip(t, x1, s, u):
        summary.add(*sample)
    return summary.metrics()
