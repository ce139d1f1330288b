"""The nodes' report files and the verdict a run draws from them, without DDS."""

from dataclasses import fields, replace
import json
import math
import os
import signal
import time

from pendulum3d_ros.core import jsonfile
from pendulum3d_ros.core.run_report import AnswerReport, Figures, Metrics, Paced
from pendulum3d_ros.ros import final_report
from pendulum3d_ros.ros.run_outcome import judge_exits, laws
import pytest


def test_a_report_is_written_whole_and_read_back(tmp_path):
    env = {final_report.REPORTS_ENV: str(tmp_path)}
    # A node without a report schema (final_report.SCHEMAS): the file's mechanics alone.
    figures = {'messages': 12, 'lost': {'/x1': 3}}
    path = final_report.write('probe', figures, env)
    assert path == tmp_path / 'probe.json'
    assert json.loads(path.read_text()) == figures
    assert sorted(p.name for p in tmp_path.iterdir()) == ['probe.json']   # no temp file
    final_report.write('probe', {'messages': 13}, env)      # replaced, not appended
    assert final_report.read(tmp_path) == {'probe': {'messages': 13}}


def test_without_a_folder_nothing_is_written(tmp_path):
    assert final_report.write('plant', {'steps': 1}, {}) is None
    assert final_report.read(tmp_path / 'absent') == {}


def test_a_figure_that_is_no_json_leaves_no_report_and_no_temp_file(tmp_path):
    env = {final_report.REPORTS_ENV: str(tmp_path)}
    with pytest.raises(TypeError):
        final_report.write('plant', {'steps': object()}, env)
    assert list(tmp_path.iterdir()) == []


def test_clearing_removes_a_previous_runs_reports(tmp_path):
    (tmp_path / 'plant.json').write_text('{}')
    (tmp_path / 'notes.txt').write_text('kept')
    assert final_report.clear(tmp_path) == tmp_path
    assert final_report.read(tmp_path) == {} and (tmp_path / 'notes.txt').exists()


class _Closing:
    def close(self):
        self.closed = getattr(self, 'closed', 0) + 1


class _Node(final_report.FinalReportFile, _Closing):
    NODE_NAME = 'reference'

    def final_report(self):
        return final_report.ReferenceReport(batches=7, process=final_report.Process.now())


def test_a_node_writes_its_report_once_and_closes_as_before(tmp_path, monkeypatch):
    monkeypatch.setenv(final_report.REPORTS_ENV, str(tmp_path))
    node = _Node()
    node.close()
    node.close()
    report = final_report.read(tmp_path)['reference']
    assert isinstance(report, final_report.ReferenceReport) and report.batches == 7
    # With what the process cost: its id and CPU time so far (the benchmark's accounting).
    assert report.process.pid == os.getpid()
    assert 0 < report.process.cpu_s <= time.process_time()
    assert node.closed == 2


PROCESS = final_report.Process(pid=12, cpu_s=0.5)
ANSWERS = AnswerReport(newest_ns=3_000_000, wall_time_s=0.01, figures=Figures(4, Metrics(
    settling_time_s=None, attitude_error_at_tc=math.nan, final_attitude_error=0.1,
    max_sliding_norm=math.inf, peak_torque_norm=2.0, overshoot_pct=0.0,
    torque_tv_after_settle=None)))
#: One report of each node that has a schema, with a non-finite number where it may hold one.
REPORTS = {
    'plant': final_report.PlantReport(
        t=1.0, steps=1000, timeouts=0, stale=0, bad=0, on_time=990, late=5, missing=5, held=5,
        held_s=0.005, rejected={'stale': 2}, state_finite=True, max_torque=30.0,
        last_state_ns=999_000_000, scheduling='normal', process=PROCESS,
        paced=Paced(rate=1.0, fell_behind=1, lost_s=0.25), latency_p50_ms=0.2,
        latency_p99_ms=math.inf, steps_per_s_wall=1000.0),
    'controller': final_report.ControllerReport(
        rejected={'stale': 0}, lost_commands=0, dropped_states=0, dropped_commands=0,
        waiting_states=0, max_torque=30.0, laws=[[0, 'gptsmc']], summary=ANSWERS,
        process=PROCESS),
    'reference': final_report.ReferenceReport(batches=100, process=PROCESS),
    'recorder': final_report.RecorderReport(
        messages=90, finished=True, unparsable_stamps=0, resubscribed=1, stalls=0,
        stalled_s=0.0, lost={'/x1': 4, '/s': 6}, process=PROCESS),
    'viz': final_report.VizReport(frames_drawn=50, frames_dropped=2, every_frame=False,
                                  process=PROCESS),
}


def test_every_node_report_is_strict_json_of_its_schema_and_reads_back(tmp_path):
    env = {final_report.REPORTS_ENV: str(tmp_path)}
    assert set(REPORTS) == set(final_report.SCHEMAS)
    for node, report in REPORTS.items():
        final_report.write(node, report, env)
    read = final_report.read(tmp_path)
    for node, report in REPORTS.items():
        document = jsonfile.loads((tmp_path / f'{node}.json').read_text())   # NaN refused
        # Every field of the schema, and only those, in the file; each of its type.
        assert set(document) == {f.name for f in fields(final_report.SCHEMAS[node])}, node
        assert type(read[node]) is final_report.SCHEMAS[node]
    assert read['plant'].latency_p99_ms is None and read['plant'].paced == Paced(1.0, 1, 0.25)
    assert read['controller'].summary.figures.metrics.max_sliding_norm is None
    assert read['controller'].summary.figures.metrics.final_attitude_error == 0.1
    assert read['recorder'] == REPORTS['recorder']


@pytest.mark.parametrize('node, change, refusal', [
    ('plant', {'steps': 'DROP'}, r'plant report: no steps'),
    ('plant', {'steps': 1.5}, r'plant report: steps = 1.5 is not an int'),
    ('plant', {'state_finite': 1}, r'plant report: state_finite = 1 is not a bool'),
    ('controller', {'summary': {'newest_ns': 1}}, r'controller report.summary: no wall_time_s'),
    ('plant', {'scheduling': 3}, r'plant report: scheduling = 3 is not a str'),
    ('recorder', {'lost': None}, r'recorder report: lost = None is not a dict'),
    ('reference', {'process': {'pid': 1}}, r'reference report.process: no cpu_s'),
])
def test_a_report_not_of_its_schema_is_refused_naming_the_field(tmp_path, node, change, refusal):
    document = {**jsonfile.document_of(REPORTS[node]), **change}
    document = {k: v for k, v in document.items() if v != 'DROP'}
    (tmp_path / f'{node}.json').write_text(jsonfile.compact(document))
    with pytest.raises(final_report.ReportError, match=refusal):
        final_report.read(tmp_path)


def test_a_report_holding_infinity_is_refused(tmp_path):
    (tmp_path / 'reference.json').write_text('{"batches": 1, "process": {"pid": 1, '
                                             '"cpu_s": Infinity}}')
    with pytest.raises(final_report.ReportError, match='Infinity is not JSON'):
        final_report.read(tmp_path)


def test_an_unwritable_folder_is_said_and_the_node_still_closes(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv(final_report.REPORTS_ENV, str(tmp_path / 'gone'))
    node = _Node()
    node.close()
    assert node.closed == 1
    assert '[reference] error: the final report was not written' in capsys.readouterr().err


def test_what_the_recorder_lost_fails_the_run(tmp_path):
    messages = []
    notes = judge_exits({'plant': 0, 'recorder': 0}, [], False, messages, tmp_path,
                        {'recorder': REPORTS['recorder']})
    assert notes == []
    assert messages == [f'the recorder lost 10 messages (/s 6, /x1 4): the bag is not '
                        f'complete; see {tmp_path / "recorder.log"}']


def test_a_recorder_without_a_report_fails_the_run(tmp_path):
    messages = []
    judge_exits({'recorder': 0}, [], False, messages, tmp_path, {})
    assert messages and messages[0].startswith('the recorder wrote no final report')


def test_exits_a_run_fails_on_and_those_it_only_notes(tmp_path):
    messages = ['controller exited with -9; see its log']
    notes = judge_exits({'controller': -9, 'reference': 3, 'viz': -9, 'plant': 0},
                        ['viz'], False, messages, tmp_path, {})
    assert messages[1:] == [f'reference exited with 3; see {tmp_path / "reference.log"}']
    assert len(notes) == 1 and notes[0].startswith('viz did not stop')
    messages = []
    judge_exits({'plant': -signal.SIGINT, 'controller': 0}, [], True, messages, tmp_path, {})
    assert messages == []                  # ended by the interruption itself


def test_the_laws_come_from_the_controllers_report_else_from_the_names_seen():
    controller = replace(REPORTS['controller'], laws=[[0, 'gptsmc'], [1_500_000_000, 'gsmc']])
    assert laws(controller, ['gptsmc']) == [
        {'controller': 'gptsmc', 'from_s': 0.0}, {'controller': 'gsmc', 'from_s': 1.5}]
    assert laws(None, ['gptsmc', 'gsmc']) == [
        {'controller': 'gptsmc', 'from_s': 0.0}, {'controller': 'gsmc', 'from_s': None}]
