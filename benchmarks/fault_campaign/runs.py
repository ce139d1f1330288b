"""
Running the node set under fault: starting and ending `pendulum3d run`, what its bag lost.

What a family of faults produced (`Family`), and the checks every family shares.
"""

from collections import Counter
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time

from pendulum3d_ros.bag import read_messages, summarize
from pendulum3d_ros.core.jsonfile import document_of
from pendulum3d_ros.ros import processes
from pendulum3d_ros.ros.environment import executable, ros_environment


END_TIMEOUT = 120.0         # [s] for a stopped run to end before it counts as hung
DT_NS = 1_000_000


class Family:
    """What one family of faults produced: trials, outcome counts, crashes, hangs, lost."""

    def __init__(self, name: str):
        self.name, self.trials, self.crashes, self.hangs, self.lost = name, 0, 0, 0, 0
        self.outcomes = Counter()
        self.problems = []           # what was unexpected, one line each
        self.figures = {}

    def problem(self, text: str) -> None:
        self.problems.append(text)
        print(f'  {self.name}: {text}', file=sys.stderr)

    def as_dict(self) -> dict:
        return {'name': self.name, 'trials': self.trials, 'crashes': self.crashes,
                'hangs': self.hangs, 'lost': self.lost, 'outcomes': dict(self.outcomes),
                'problems': self.problems, **({'figures': self.figures} if self.figures else {})}


def tracebacks(logs: Path) -> list:
    """Return the names of the node logs in `logs` that hold a Python traceback."""
    return sorted(p.stem for p in logs.glob('*.log')
                  if 'Traceback (most recent call last)' in p.read_text(errors='replace'))


def pendulum3d_run(domain: int, *args) -> subprocess.Popen:
    """
    Start `pendulum3d run`; its output goes to a file (`run.output`), read by `end_run`.

    A file, not a pipe read only at the end: a full pipe would block the run's writes
    (doc/decisions/0014-progress-line-thread.md).
    """
    output = tempfile.TemporaryFile('w+')
    run = subprocess.Popen([str(executable('pendulum3d')), 'run', *args],
                           env=ros_environment(domain), stdout=output,
                           stderr=subprocess.STDOUT, text=True)
    run.output = output
    return run


def end_run(run: subprocess.Popen, family: Family, send=signal.SIGINT):
    """Stop `run` (SIGINT) and return (exit code, output); a run that does not end hangs."""
    if send is not None and run.poll() is None:
        run.send_signal(send)
    try:
        run.wait(timeout=END_TIMEOUT)
    except subprocess.TimeoutExpired:
        family.hangs += 1
        family.problem(f'pendulum3d run did not end within {END_TIMEOUT:g} s: killed')
        run.kill()
        run.wait()
    run.output.seek(0)
    text = run.output.read()
    run.output.close()
    return run.returncode, text


def topic_count(bag: Path, topic: str) -> int:
    return next((t.message_count for t in summarize(bag).topics if t.name == topic), 0)


def final_reports(logs: Path) -> dict:
    """Return {node: its final report's JSON object} of the run logged in `logs`."""
    return {node: report if isinstance(report, dict) else document_of(report)
            for node, report in processes.reports(logs).items()}


def missing_states(family: Family, bag: Path, expected=None, recorder=None) -> int:
    """
    Count the states missing from the bag: silently lost beyond those the recorder counted.

    `expected` states, else every stamp up to the newest recorded one (a bag cut off by a kill
    holds everything up to its last complete chunk). The recorder's final report counts what
    DDS told it it lost (`lost`, per topic). Return the number missing.
    """
    stamps = {m.publish_time for m in read_messages(bag, topics=['/state'])
              if m.publish_time % DT_NS == 0}
    if expected is None:
        expected = max(stamps, default=-DT_NS) // DT_NS + 1
    missing = expected - sum(1 for ns in stamps if ns < expected * DT_NS)
    counted = min(missing, ((recorder or {}).get('lost') or {}).get('/state', 0))
    if counted:
        family.outcomes['states lost, counted by the recorder'] += counted
    if missing > counted:
        family.lost += missing - counted
        family.problem(f'{missing - counted} states missing from the bag, not counted by the '
                       f'recorder: {missing_ranges(stamps, expected)}')
    return missing


def missing_ranges(stamps, expected: int, most: int = 5) -> str:
    """Describe the steps below `expected` missing from `stamps` as runs of sim time."""
    runs = []
    for k in range(expected):
        if k * DT_NS not in stamps:
            if runs and runs[-1][1] == k - 1:
                runs[-1][1] = k
            else:
                runs.append([k, k])
    text = ', '.join(f't = {a * DT_NS * 1e-9:.3f}' + (f'-{b * DT_NS * 1e-9:.3f}' if b > a else '')
                     + ' s' for a, b in runs[:most])
    return text + (f' and {len(runs) - most} more runs' if len(runs) > most else '')


def wait_for(path: Path, text: str, timeout: float = 120.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text(errors='replace'):
            return True
        time.sleep(0.1)
    return False


def gone(pids, timeout: float = 60.0) -> bool:
    """Tell whether every process of `pids` has ended within `timeout` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not any(Path(f'/proc/{pid}').exists() and 'zombie' not in
                   Path(f'/proc/{pid}/status').read_text(errors='replace') for pid in pids):
            return True
        time.sleep(0.2)
    return False
