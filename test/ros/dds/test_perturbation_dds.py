"""
One perturbed lockstep run over DDS equals the same perturbed offline run.

Saturation below the peak torque, sensor noise, a one-step delay and a model error, as the
plant node's ``perturbation.*`` parameters: the law's torque, x1 and s, the true attitude
(attitude_mrp), the disturbance and the applied torque equal the offline simulator's series to
1e-9, the plant node's applied torque and true attitude bit for bit, and the state the plant
sends is the offline run's measurement of its true state.
"""

from helpers.runs import run_keeping_samples
import numpy as np
from pendulum3d_ros.core.attitude import quat_to_mrp, via_quaternion
from pendulum3d_ros.core.config import load_scenario
from pendulum3d_ros.core.perturbation import Sensor
from pendulum3d_ros.core.simulation import dt_nanoseconds, simulate


DURATION = 1.5
PERTURBATION = {'perturbation.saturation': 40.0, 'perturbation.attitude_noise': 1e-3,
                'perturbation.rate_noise': 2e-3, 'perturbation.noise_seed': 7,
                'perturbation.delay_steps': 1, 'perturbation.mass_scale': 1.1}


def test_a_perturbed_lockstep_run_equals_the_perturbed_offline_run(domain_id, tmp_path):
    outcome = run_keeping_samples('upright', duration=DURATION, domain=domain_id,
                                  logs=str(tmp_path), progress=False,
                                  parameters={**PERTURBATION,           # as run --set gives
                                              'torque_timeout': 120.0}, viz=False)
    assert outcome.exit_codes == {'plant': 0, 'controller': 0, 'reference': 0}
    scenario = load_scenario('upright', duration=DURATION, parameters=PERTURBATION)
    series = simulate(scenario).series
    dt_ns = dt_nanoseconds(scenario.dt)
    samples = outcome.samples
    assert len(samples['torque']) == len(series.u)
    for topic, name in (('torque', 'u'), ('x1', 'x1'), ('s', 's'), ('attitude_mrp', 'p'),
                        ('applied_torque', 'u_applied'), ('disturbance', 'd')):
        got = samples[topic]
        assert got, topic
        worst = max(np.abs(np.subtract(v, getattr(series, name)[ns // dt_ns])).max()
                    for ns, v in got.items())
        assert worst < 1e-9, (topic, worst)
    # The plant node's loop applies the perturbation as the offline simulator, bit for bit (at
    # every step these topics carry; an earlier difference would reach the later attitudes).
    for topic, name in (('applied_torque', 'u_applied'), ('attitude_mrp', 'p')):
        got = samples[topic]
        assert all(tuple(v) == tuple(getattr(series, name)[ns // dt_ns])
                   for ns, v in got.items()), topic
    # The saturation acted, and the delay: the applied torque is the law's of the step before.
    assert max(np.linalg.norm(u) for u in samples['applied_torque'].values()) <= 40.0
    assert max(np.linalg.norm(u) for u in samples['torque'].values()) > 40.0
    sensor = Sensor(scenario.perturbation, [7])
    for k, (p, w) in enumerate(zip(series.p, series.w)):
        q, w_seen = sensor.measure(k, p, w, scalar=True)
        sent = samples['state'][k * dt_ns]
        assert np.abs(np.subtract(sent[0], via_quaternion(quat_to_mrp(q)))).max() < 1e-12
        assert np.abs(np.subtract(sent[1], w_seen)).max() < 1e-12
