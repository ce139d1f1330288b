"""
A run's reports on the way back are strict JSON: every node's final report and `run --json`.

A real-time run whose torques go missing (each is older than the plant takes) is the case
that wrote ``"latency_p99_ms": Infinity``: its files are parsed with a parser that refuses
NaN and infinity, and read as the records of their schema (`ros/final_report.py`, the run's
`core.run_report.RunReport`), every field of its type.
"""

from dataclasses import fields
import json

from helpers.processes import finish, pendulum3d
from pendulum3d_ros.core import jsonfile
from pendulum3d_ros.core.run_report import RunReport
from pendulum3d_ros.ros import final_report
from pendulum3d_ros.ros.environment import ros_environment


def _refuse(word):
    raise ValueError(f'{word} is not JSON')


def test_a_real_time_run_with_missing_torques_reports_strict_json(domain_id, tmp_path):
    summary, logs = tmp_path / 'run.json', tmp_path / 'logs'
    code, out, err = finish(pendulum3d(
        'run', '--mode', 'realtime', '--duration', '1', '--json', str(summary),
        '--logs', str(logs), '--record', str(tmp_path / 'bag'),
        '--set', 'torque_max_age=1e-6', env=ros_environment(domain_id)), timeout=300)
    assert code in (0, 1), err
    document = json.loads(summary.read_text(), parse_constant=_refuse)
    assert document['realtime']['missing'] > 0, document['realtime']
    run = jsonfile.record_of(RunReport, document, 'run --json')
    assert run.realtime.missing == document['realtime']['missing'] and run.steps > 0
    files = sorted((logs / 'reports').glob('*.json'))
    assert {f.stem for f in files} == set(final_report.SCHEMAS), files
    for path in files:
        report = json.loads(path.read_text(), parse_constant=_refuse)
        schema = final_report.SCHEMAS[path.stem]
        assert set(report) == {f.name for f in fields(schema)}, path.stem
        assert type(final_report.check(path.stem, report)) is schema
