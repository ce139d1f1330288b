"""
The node set's processes: started, watched for an early end, ended in order.

Each is started with the run's params files and logs to a file of its own, in a process group
of its own: a Ctrl-C in the terminal reaches only the supervisor, which ends the set in
STOP_ORDER, each node with SIGTERM (killed if it hangs). SIGTERM rather than SIGINT: a node
still starting Python, before it has handlers, then ends at once (-15, an interruption),
where SIGINT raised a KeyboardInterrupt inside the interpreter's start-up (exit 1).

Each ends with the supervisor, whatever ends it (node_process.signals.end_with_launcher; the
supervisor's pid is in LAUNCHER_ENV). Every process is told the run's reports folder
(`final_report.REPORTS_ENV`), where each node writes its final report as it ends; `pendulum3d run`
reads them from there, whatever the log format (`RCUTILS_CONSOLE_OUTPUT_FORMAT`) makes of the log
lines.
"""

import os
from pathlib import Path
import signal
import subprocess
import time
from typing import Dict, List, Optional

from pendulum3d_ros.ros import environment, final_report
from pendulum3d_ros.ros.node_process.scheduling import normal_scheduling
from pendulum3d_ros.ros.node_process.signals import LAUNCHER_ENV
from pendulum3d_ros.ros.node_process.stack_dumps import DUMP_SIGNAL
from pendulum3d_ros.ros.node_set import OVERRIDES, STOP_TIMEOUT

#: Nodes whose process runs on idle CPU time (node_process.scheduling.run_in_background): lifted to
#: normal scheduling to stop, and one that still does not stop in time is killed without failing
#: the run (it holds nothing the run needs).
BACKGROUND = ('viz',)
#: The order the set is ended in: the loop first, the recorder last (it takes what is still
#: arriving before it closes the bag).
STOP_ORDER = ('plant', 'composed', 'controller', 'reference', 'viz', 'recorder')
#: The folder of the final reports, in the run's log folder.
REPORTS = 'reports'
#: SIGINT and SIGTERM the supervisor received during a run (launch._interruptible).
stop_signals: List[int] = []


def node_command(node: str, params_files: List[str]) -> List[str]:
    """Return the command line of the installed `node` executable with these params files."""
    command = [str(environment.executable(node)), '--ros-args']
    for path in params_files:
        command += ['--params-file', path]
    return command


def reports(log_dir: os.PathLike) -> Dict[str, object]:
    """Return {node: final report record} of the run whose logs are in `log_dir`."""
    return final_report.read(Path(log_dir) / REPORTS)


class Processes:
    """The set's processes, each with the run's params files and a log file of its own."""

    def __init__(self, logs: Path, env: dict, params_files: List[str], driver: str):
        self.logs = logs
        self.reports = final_report.clear(logs / REPORTS)     # none left from a previous run
        self.env = {**env, final_report.REPORTS_ENV: str(self.reports),
                    LAUNCHER_ENV: str(os.getpid())}
        self.params_files = params_files
        self.driver = driver                 # the process whose end (0) ends the run
        self.running: Dict[str, subprocess.Popen] = {}
        self._log_files = []

    def log(self, node: str) -> Path:
        """Return the log file of `node`."""
        return self.logs / f'{node}.log'

    def start(self, node: str) -> None:
        """Start `node`'s executable, its output into its log."""
        command = node_command(node, self.params_files)
        log = open(self.log(node), 'w')
        log.write('$ ' + ' '.join(command) + '\n')
        log.flush()
        self._log_files.append(log)
        self.running[node] = subprocess.Popen(command, env=self.env, stdout=log,
                                              stderr=subprocess.STDOUT, process_group=0)

    def problem(self) -> Optional[str]:
        """Describe the first process that has ended early (with its log's tail), if any."""
        if stop_signals:
            # A Ctrl-C whose KeyboardInterrupt Python swallowed (raised in an at-fork handler
            # of `logging` while a node was being started): still an interruption, and the
            # nodes it ended are not errors.
            raise KeyboardInterrupt
        for node, proc in self.running.items():
            if proc.poll() is not None and not (node == self.driver and proc.returncode == 0):
                return (f'{node} exited with {proc.returncode}; see {self.log(node)}:'
                        f'\n{tail(self.log(node))}')
        return None

    def stop(self):
        """End every process in STOP_ORDER (see `stop_all`); return (exit codes, killed)."""
        try:
            return stop_all(self.running, STOP_ORDER)
        finally:
            for log in self._log_files:
                log.close()

    def final_reports(self) -> Dict[str, object]:
        """Return {node: final report record} of the nodes that wrote one."""
        return final_report.read(self.reports)


def stop_all(processes: Dict[str, subprocess.Popen], order):
    """Send SIGTERM in `order`, wait for each, kill what hangs; return (exit codes, killed)."""
    codes, killed = {}, []
    for node in order:
        proc = processes.get(node)
        if proc is None:
            continue
        if proc.poll() is None:
            if node in BACKGROUND:
                normal_scheduling(proc.pid)     # or it may get no CPU time to stop
            proc.send_signal(signal.SIGTERM)
        try:
            codes[node] = proc.wait(timeout=STOP_TIMEOUT)
        except subprocess.TimeoutExpired:
            proc.send_signal(DUMP_SIGNAL)       # its stacks into its log, to say where it hung
            time.sleep(1.0)
            proc.kill()
            codes[node] = proc.wait()
            killed.append(node)
    return codes, killed


def node_pids(log_dir) -> Dict[str, int]:
    """
    Return {node: pid} of the live nodes a run with its logs in `log_dir` started.

    Read from /proc: a node's command line names the run's OVERRIDES file, and its executable
    (``lib/pendulum3d_ros/NODE``) is the interpreter's first argument.
    """
    overrides = str(Path(log_dir) / OVERRIDES).encode()
    found = {}
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            argv = (entry / 'cmdline').read_bytes().split(b'\0')
        except OSError:
            continue
        if overrides in argv:
            found[argv[1].decode().rsplit('/', 1)[-1]] = int(entry.name)
    return found


def tail(path: Path, lines: int = 15) -> str:
    """Return the last `lines` lines of the file at `path` ('' if unreadable)."""
    try:
        return '\n'.join(path.read_text().splitlines()[-lines:])
    except OSError:
        return ''
