"""The nodes' report files and the verdict a run draws from them, without DDS."""

import json
import os
import signal
import time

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
    NODE_NAME = 'probe'

    def final_report(self):
        return {'laws': [[0, 'gptsmc']]}


def test_a_node_writes_its_report_once_and_closes_as_before(tmp_path, monkeypatch):
    monkeypatch.setenv(final_report.REPORTS_ENV, str(tmp_path))
    node = _Node()
    node.close()
    node.close()
    report = final_report.read(tmp_path)['probe']
    # With what the process cost: its id and CPU time so far (the benchmark's accounting).
    process = report.pop('process')
    assert process['pid'] == os.getpid() and 0 < process['cpu_s'] <= time.process_time()
    assert report == {'laws': [[0, 'gptsmc']]}
    assert node.closed == 2


def test_an_unwritable_folder_is_said_and_the_node_still_closes(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv(final_report.REPORTS_ENV, str(tmp_path / 'gone'))
    node = _Node()
    node.close()
    assert node.closed == 1
    assert '[probe] error: the final report was not written' in capsys.readouterr().err


def test_what_the_recorder_lost_fails_the_run(tmp_path):
    messages = []
    notes = judge_exits({'plant': 0, 'recorder': 0}, [], False, messages, tmp_path,
                        {'recorder': {'messages': 90, 'lost': {'/x1': 4, '/s': 6}}})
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
    assert laws({'laws': [[0, 'gptsmc'], [1_500_000_000, 'gsmc']]}, ['gptsmc']) == [
        {'controller': 'gptsmc', 'from_s': 0.0}, {'controller': 'gsmc', 'from_s': 1.5}]
    assert laws(None, ['gptsmc', 'gsmc']) == [
        {'controller': 'gptsmc', 'from_s': 0.0}, {'controller': 'gsmc', 'from_s': None}]
