"""A tuned params file over DDS from the study's first start gives the study's numbers."""

from dataclasses import replace
import json

from analysis.test_tune import STUDY
from helpers.runs import run_keeping_samples
import numpy as np
from pendulum3d_ros.core.config import initial_state_from_values, load_scenario
from pendulum3d_ros.core.simulation import dt_nanoseconds, simulate
import pytest
from scipy.spatial.transform import Rotation


def test_the_tuned_file_over_dds_from_the_studys_first_start_gives_its_numbers(
        tuned, domain_id, tmp_path):
    check_over_dds(*tuned, domain_id, tmp_path)


@pytest.mark.parametrize('name', ['upright-u60', 'tracking-2s'])
def test_each_committed_tuned_file_over_dds_gives_the_studys_numbers(name, domain_id,
                                                                     tmp_path):
    path = STUDY / 'tune' / f'{name}.yaml'
    check_over_dds(path, json.loads((STUDY / f'tune-{name}.json').read_text()), domain_id,
                   tmp_path)


def check_over_dds(path, report, domain_id, tmp_path):
    """Run `path` over DDS from the study's first start: the offline run, the study's numbers."""
    first = report['controllers'][f'{report["spec"]["controller"]} tuned']['first_start']
    # The plant node starts from Euler 1-2-3 angles: scipy's intrinsic 'XYZ' (attitude.py).
    angles = Rotation.from_mrp(first['p0']).as_euler('XYZ', degrees=True)
    start = {'initial.euler123_deg': [float(a) for a in angles],
             'initial.rate': [float(w) for w in first['w0']], 'torque_timeout': 120.0}
    duration = report['duration']
    outcome = run_keeping_samples(str(path), duration=duration, domain=domain_id,
                                  logs=str(tmp_path), viz=False, parameters=start)
    assert outcome.exit_codes == {'plant': 0, 'controller': 0, 'reference': 0}
    scenario = load_scenario(str(path), duration=duration)
    scenario = replace(scenario, initial_state=initial_state_from_values(start))
    series = simulate(scenario).series
    dt_ns = dt_nanoseconds(scenario.dt)
    for topic, name in (('torque', 'u'), ('attitude_mrp', 'p')):
        got = outcome.samples[topic]
        assert len(got) > 10, topic
        worst = max(np.abs(np.subtract(v, getattr(series, name)[ns // dt_ns])).max()
                    for ns, v in got.items())
        assert worst < 1e-9, (topic, worst)
    if first['settling_time_s'] is None:
        assert outcome.summary['settling_time_s'] is None
    else:
        assert outcome.summary['settling_time_s'] == pytest.approx(first['settling_time_s'],
                                                                   abs=1e-9)
    if report['spec']['saturation'] > 0.0:
        # The controller's run summary counts the law's torque; the plant applies it clipped.
        applied = outcome.samples['applied_torque'].values()
        assert max(np.linalg.norm(u) for u in applied) <= first['peak_torque_norm']
    else:
        assert outcome.summary['peak_torque_norm'] == pytest.approx(
            first['peak_torque_norm'], rel=1e-9)
