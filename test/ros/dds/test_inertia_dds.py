"""The centroid reading of the plant inertia over DDS equals the offline run."""


from core.test_inertia import CENTROID
from helpers.runs import run_keeping_samples
import numpy as np
from pendulum3d_ros.core.config import load_scenario
from pendulum3d_ros.core.simulation import dt_nanoseconds, simulate


def test_a_centroid_lockstep_run_equals_the_centroid_offline_run(domain_id, tmp_path):
    duration = 1.0
    outcome = run_keeping_samples('upright', duration=duration, domain=domain_id,
                                  logs=str(tmp_path), viz=False,
                                  parameters={**CENTROID, 'torque_timeout': 120.0})
    assert outcome.exit_codes == {'plant': 0, 'controller': 0, 'reference': 0}
    series = simulate(load_scenario('upright', duration=duration, parameters=CENTROID)).series
    pivot = simulate(load_scenario('upright', duration=duration)).series
    dt_ns = dt_nanoseconds(0.001)
    for topic, name in (('torque', 'u'), ('attitude_mrp', 'p'), ('x1', 'x1')):
        got = outcome.samples[topic]
        assert len(got) > 10, topic
        worst = max(np.abs(np.subtract(v, getattr(series, name)[ns // dt_ns])).max()
                    for ns, v in got.items())
        assert worst < 1e-9, (topic, worst)
    last = max(outcome.samples['attitude_mrp'])
    assert np.abs(np.subtract(outcome.samples['attitude_mrp'][last],
                              pivot.p[last // dt_ns])).max() > 1e-6
